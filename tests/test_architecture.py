"""The house rules, checked by the test command: the layer contracts of pyproject.toml (import-linter), ruff's rules
and mypy's type check."""

import importlib
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ("replay", "envs", "analysis")


def _package_tree(tmp_path: Path) -> Path:
    """A folder holding ``simcars/`` with the installed subpackages linked in: the package maps its top-level folders
    to ``simcars.*`` (pyproject's package-dir), which import-linter cannot read from an editable install."""
    package = tmp_path / "simcars"
    package.mkdir()
    (package / "__init__.py").write_text("")
    for layer in LAYERS:
        (package / layer).symlink_to(Path(importlib.import_module(f"simcars.{layer}").__path__[0]), True)
    return tmp_path


def test_import_contracts_hold(tmp_path):
    """replay ← envs.world ← envs ← analysis ← analysis.cli / analysis.bench, faces only, no cycles."""
    lint_imports = shutil.which("lint-imports", path=str(Path(sys.executable).parent))
    if lint_imports is None:
        pytest.fail("lint-imports is not installed: pip install '.[test]'")
    result = subprocess.run([lint_imports, "--config", str(ROOT / "pyproject.toml"), "--no-cache"],
                            cwd=_package_tree(tmp_path), env={"PYTHONPATH": str(tmp_path), "PATH": ""},
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "0 broken" in result.stdout


def test_ruff_finds_nothing():
    result = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", str(ROOT)], cwd=ROOT,
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


def test_mypy_finds_nothing(tmp_path):
    """Every annotated function of the package type-checks (pyproject's ``[tool.mypy]``)."""
    result = subprocess.run([sys.executable, "-m", "mypy", "--config-file", str(ROOT / "pyproject.toml"),
                             "--cache-dir", str(tmp_path / "cache"), "-p", "simcars"],
                            cwd=_package_tree(tmp_path), env={"PYTHONPATH": str(tmp_path), "PATH": ""},
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


def test_every_package_folder_is_installed():
    """Each folder with an ``__init__.py`` under replay/, envs/ and analysis/ is in pyproject's package list, so a
    plain ``pip install .`` (not only an editable one) holds it."""
    import tomllib

    setup = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["setuptools"]
    folders = {str(path.parent.relative_to(ROOT)) for layer in LAYERS for path in (ROOT / layer).rglob("__init__.py")}
    listed = set()
    for package in setup["packages"]:
        for name, folder in setup["package-dir"].items():
            if package == name or package.startswith(name + "."):
                listed.add(folder + package[len(name):].replace(".", "/"))
    assert folders == listed
