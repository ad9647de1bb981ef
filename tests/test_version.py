"""One version number: pyproject.toml's, which the package reports as ``shapeball_env.__version__``."""

import re
import tomllib
from pathlib import Path

import shapeball_env

ROOT = Path(__file__).resolve().parents[1]


def test_the_package_reports_pyprojects_version():
    assert shapeball_env.__version__ == tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]


def test_no_other_file_holds_a_version_number():
    """The number is written once: no module assigns ``__version__`` a release number such as "0.1.0"."""
    literal = re.compile(r"""^\s*__version__\s*=\s*["']\d+\.\d+""", re.M)
    offenders = [
        p.relative_to(ROOT).as_posix()
        for folder in ("shapeball_env", "baselines", "agents")
        for p in (ROOT / folder).rglob("*.py")
        if literal.search(p.read_text())
    ]
    assert not offenders, offenders
