"""MkDocs hook: let mkdocstrings find the ``simcars`` sources in any kind of install.

The package maps its top-level folders onto subpackages (``replay/`` → ``simcars.replay``, ``envs/`` →
``simcars.envs``, ``analysis/`` → ``simcars.analysis``: ``[tool.setuptools.package-dir]`` in pyproject.toml), so
in an editable install there is no ``simcars/`` directory on disk for griffe's static analysis to read. Before the
build starts this hook lays out a temporary ``simcars/`` namespace directory whose entries point at wherever the
installed subpackages really live (the repository folders for an editable install, site-packages otherwise), and
puts it first on ``sys.path``, where griffe looks for packages.
"""

from __future__ import annotations

import atexit
import importlib.util
import shutil
import sys
import tempfile
from pathlib import Path

SUBPACKAGES = ("replay", "envs", "analysis")


def on_startup(**_kwargs) -> None:
    root = Path(tempfile.mkdtemp(prefix="simcars-docs-"))
    atexit.register(shutil.rmtree, root, ignore_errors=True)
    package = root / "simcars"
    package.mkdir()
    for name in SUBPACKAGES:
        spec = importlib.util.find_spec(f"simcars.{name}")
        if spec is None or not spec.submodule_search_locations:
            raise RuntimeError(f"simcars.{name} is not installed: pip install -e . first")
        source = Path(list(spec.submodule_search_locations)[0]).resolve()
        try:
            (package / name).symlink_to(source, target_is_directory=True)
        except OSError:                                       # no symlinks (e.g. Windows without the privilege)
            shutil.copytree(source, package / name, ignore=shutil.ignore_patterns("data", "__pycache__"))
    sys.path.insert(0, str(root))
