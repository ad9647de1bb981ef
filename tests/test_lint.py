"""The tree passes the project's ruff config (pyproject: line length 120, pyflakes, pycodestyle, isort,
bugbear, pyupgrade) and its formatter, so style problems fail here, not in review."""

import importlib.util
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _ruff() -> list[str]:
    exe = shutil.which("ruff") or str(Path(sys.executable).with_name("ruff"))
    if not Path(exe).exists():
        pytest.skip("ruff is not installed (it is in the test extra)")
    return [exe]


@pytest.mark.parametrize("args", [["check", "."], ["format", "--check", "."]], ids=["check", "format"])
def test_the_tree_passes_ruff(args):
    r = subprocess.run(_ruff() + args, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]


def test_the_pre_commit_config_runs_both_ruff_hooks():
    exe = shutil.which("pre-commit") or str(Path(sys.executable).with_name("pre-commit"))
    if not Path(exe).exists():
        pytest.skip("pre-commit is not installed (it is in the test extra)")
    r = subprocess.run([exe, "validate-config", ".pre-commit-config.yaml"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    config = (ROOT / ".pre-commit-config.yaml").read_text()
    assert "id: ruff-check" in config and "id: ruff-format" in config


def test_no_references_to_issue_numbers_or_to_files_outside_the_repository():
    """Code, comments and docs say what the code does: no tracker numbers ("issue" and a number: a
    tracker the reader may not have), no paths into the workspace around the repository."""
    patterns = {
        "an issue number": re.compile(r"\b[Ii]ssues? (?:#\s*)?\d+"),
        "a path outside the repository": re.compile(r"(?<![\w.-])(?:/?shared/|/work/)"),
    }
    files = [ROOT / name for name in ("README.md", "CHANGELOG.md", "mkdocs.yml", "pyproject.toml", ".ci/run")]
    for folder in ("shapeball_env", "baselines", "agents", "benchmarks", "tests", "docs"):
        files += [p for p in (ROOT / folder).rglob("*") if p.suffix in {".py", ".md", ".yml", ".yaml", ".txt"}]
    found = []
    for path in files:
        if not path.is_file() or path == Path(__file__):
            continue
        for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            found += [f"{path.relative_to(ROOT)}:{n}: {what}" for what, rx in patterns.items() if rx.search(line)]
    assert not found, "\n".join(found)


@pytest.mark.slow
def test_the_package_passes_mypy():
    """``mypy`` with the config in pyproject.toml (the package, untyped bodies checked too; libraries
    without type information ignored)."""
    if importlib.util.find_spec("mypy") is None:
        pytest.skip("mypy is not installed (it is in the test extra)")
    r = subprocess.run([sys.executable, "-m", "mypy"], cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout[-6000:] + r.stderr[-2000:]
