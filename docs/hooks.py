"""MkDocs hook: put files that live outside docs/ into the site at build time.

- ``benchmarks/results/**`` (figures and result tables) under ``results/``: pages link
  ``results/reproduction_default/fig5a_position.png`` and the benchmarks stay the one copy;
- ``CHANGELOG.md`` as ``changelog.md`` and ``agents/README.md`` as ``agents.md``.
"""

from __future__ import annotations

from pathlib import Path

from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
RESULT_SUFFIXES = {".md", ".png"}  # the tables and figures; the JSON and model files stay in the repository
SINGLE_FILES = {"CHANGELOG.md": "changelog.md", "agents/README.md": "agents.md"}


def on_files(files: Files, config) -> Files:
    for path in sorted(RESULTS.rglob("*")):
        if path.is_file() and path.suffix in RESULT_SUFFIXES:
            uri = "results/" + path.relative_to(RESULTS).as_posix()
            files.append(File.generated(config, uri, abs_src_path=str(path)))
    for src, uri in SINGLE_FILES.items():
        files.append(File.generated(config, uri, abs_src_path=str(ROOT / src)))
    return files


def on_page_markdown(markdown: str, page, config, files) -> str:
    """Links in the repository-root files point into docs/ (``docs/versioning.md``); on the site those
    pages sit beside them."""
    if page.file.src_uri in SINGLE_FILES.values():
        markdown = markdown.replace("](docs/", "](")
    return markdown
