# pre-commit install   (then every commit runs these on the staged files; pre-commit run --all-files for the tree)
# The same ruff checks as tests/test_lint.py, with the project's config from pyproject.toml.
# Local hooks install ruff from PyPI into pre-commit's own environment.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: ruff check --force-exclude --fix --exit-non-zero-on-fix
        language: python
        additional_dependencies: ["ruff==0.17.7"]
        types_or: [python, pyi]
        require_serial: true
      - id: ruff-format
        name: ruff format
        entry: ruff format --force-exclude
        language: python
        additional_dependencies: ["ruff==0.17.7"]
        types_or: [python, pyi]
        require_serial: true
