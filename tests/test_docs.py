"""The docs: the MkDocs site builds with --strict (every link and reference resolves), the Python examples
in README.md and docs/*.md run as written, and the README's and changelog's relative links point at files
that exist.

A page's ```python blocks run in order in one fresh interpreter (so a later block may use an earlier one's
names), in a scratch folder that sees the repository's ``benchmarks/``; a block right after the line
``<!-- docs-test: skip -->`` is not run (for examples that need a physical display). Line numbers in a
failure are the page's own.
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
SKIP_MARK = "<!-- docs-test: skip -->"
FENCE = re.compile(r"^```(\w*)\s*$")


def python_blocks(text: str) -> list[tuple[int, str]]:
    """(first line number, code) of each ```python block not marked with SKIP_MARK."""
    blocks, lines, i = [], text.splitlines(), 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        end = next((j for j in range(i + 1, len(lines)) if lines[j].startswith("```")), None)
        if end is None:
            raise ValueError(f"line {i + 1}: a code block is never closed")
        previous = next((lines[j].strip() for j in range(i - 1, -1, -1) if lines[j].strip()), "")
        if m.group(1) == "python" and previous != SKIP_MARK:
            blocks.append((i + 2, "\n".join(lines[i + 1 : end])))
        i = end + 1
    return blocks


def page_script(blocks: list[tuple[int, str]]) -> str:
    """The blocks as one script whose line numbers are the page's (blank lines between them)."""
    out: list[str] = []
    for first, code in blocks:
        out += [""] * (first - 1 - len(out))
        out += code.splitlines()
    return "\n".join(out) + "\n"


def run_page(page: Path, workdir: Path, timeout_s: float = 300) -> subprocess.CompletedProcess:
    script = workdir / (page.stem + "_examples.py")
    script.write_text(page_script(python_blocks(page.read_text())))
    (workdir / "benchmarks").symlink_to(ROOT / "benchmarks")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    env["MPLBACKEND"] = "Agg"
    return subprocess.run(
        [sys.executable, str(script)], cwd=workdir, env=env, capture_output=True, text=True, timeout=timeout_s
    )


PAGES_WITH_CODE = [p for p in PAGES if python_blocks(p.read_text())]


def test_the_docs_have_python_examples():
    """The extraction finds the examples (a changed fence syntax would otherwise silently run nothing)."""
    names = {p.relative_to(ROOT).as_posix() for p in PAGES_WITH_CODE}
    assert {"README.md", "docs/quickstart.md", "docs/environments.md", "docs/evaluation.md"} <= names
    assert sum(len(python_blocks(p.read_text())) for p in PAGES_WITH_CODE) >= 15


def test_a_failing_example_fails_with_the_page_line(tmp_path):
    page = tmp_path / "page.md"
    page.write_text(
        "# t\n\n```python\nx = 1\n```\n\n"
        f"{SKIP_MARK}\n```python\nraise SystemExit('skipped block ran')\n```\n\n"
        "```python\nassert x == 2, 'x is 1'\n```\n"
    )
    work = tmp_path / "work"
    work.mkdir()
    r = run_page(page, work, timeout_s=60)
    assert r.returncode != 0
    assert "x is 1" in r.stderr and "line 13" in r.stderr and "skipped block ran" not in r.stderr


@pytest.mark.slow
@pytest.mark.parametrize("page", PAGES_WITH_CODE, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_python_examples_run(page, tmp_path):
    r = run_page(page, tmp_path)
    assert r.returncode == 0, f"{page.relative_to(ROOT)}:\n{r.stdout[-2000:]}\n{r.stderr[-4000:]}"


LINK = re.compile(r"\]\(([^)\s]+)\)")


@pytest.mark.parametrize("name", ["README.md", "CHANGELOG.md"])
def test_relative_links_resolve(name):
    """GitHub renders these files from the repository root; each relative link names a file there."""
    broken = []
    for target in LINK.findall((ROOT / name).read_text()):
        if "://" in target or target.startswith(("#", "mailto:")):
            continue
        path = (ROOT / target.split("#")[0]).resolve()
        if not path.exists():
            broken.append(target)
    assert not broken, f"{name}: links to missing files {broken}"


@pytest.mark.slow
def test_mkdocs_build_is_strict_clean(tmp_path):
    if importlib.util.find_spec("mkdocs") is None:
        pytest.skip("mkdocs is not installed (it is in the docs extra)")
    r = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-6000:]
    assert (tmp_path / "site" / "api" / "envs" / "index.html").exists()
    assert (tmp_path / "site" / "results" / "reproduction_default" / "fig5a_position.png").exists()
