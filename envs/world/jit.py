"""``kernel``: the decorator of the World's compiled kernels (``kernels``, ``fused``).

A kernel is ``numba.njit(cache=True, error_model="numpy")``: compiled on first use and cached beside its file
(a cold cache costs seconds once, a warm one well under a second per process), with IEEE division (x/0 = ±∞,
0/0 = NaN, no exception) and no fast-math.

Numba validates a cached kernel against its own source file only, so a kernel calling a kernel of another file,
or reading a constant of another module, could run stale machine code after that other file changed (after an
upgrade, too: the cache outlives the package's files). Every kernel here is therefore validated against the
sources of the whole ``simcars.envs.world`` package: a change to any of its files recompiles them all.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from numba import njit


def _package_digest() -> bytes:
    """sha256 over the names and contents of this package's source files."""
    digest = hashlib.sha256()
    for path in sorted(Path(__file__).parent.glob("*.py")):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.digest()


_DIGEST = _package_digest()


def kernel(function):
    """The compiled, cached kernel of ``function`` (module docstring)."""
    dispatcher = njit(cache=True, error_model="numpy")(function)
    index = getattr(getattr(dispatcher, "_cache", None), "_cache_file", None)
    if index is not None and hasattr(index, "_source_stamp"):
        index._source_stamp = (index._source_stamp, _DIGEST)
    else:                           # a numba whose cache internals differ: compile per process, never stale
        dispatcher = njit(error_model="numpy")(function)
    return dispatcher
