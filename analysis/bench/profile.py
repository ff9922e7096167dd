"""``profile_analysis``: where the causal analysis of convoy scenes spends its time (``simcars bench analysis
--profile``).

Every scene (default: the built-in ones) is analysed once to warm the compiled kernels, then once under ``cProfile``
with every compiled kernel of the package (the World's ``kernels``, the analysis's ``forking``) called through a thin
Python function of its own name, so that the profile's own time of that function is the kernel's time. The own times
then fall into three parts: compiled kernels (per kernel), numpy (its functions and array methods), and Python (the
interpreter running our code, per module; builtins such as ``len`` included). The analysis's own split of its wall
time (extraction, learning: world 0's candidates and the fits; twin worlds) comes with it. cProfile adds a cost to
every Python call, so the Python part is inflated; the unprofiled wall time of the same scenes is reported beside it.
"""

from __future__ import annotations

import contextlib
import cProfile
import pstats
import sys
import time
import types
from collections import defaultdict
from collections.abc import Iterable, Iterator
from pathlib import Path

from simcars.analysis import AnalysisConfig, analyse_scene
from simcars.replay import load_scene

__all__ = ["format_profile", "profile_analysis"]

#: Functions shown per part.
TOP = 12


def profile_analysis(scene_paths: Iterable[str | Path] | None = None,
                     config: AnalysisConfig = AnalysisConfig()) -> dict:
    """Profile the analysis of ``scene_paths`` (meta JSON paths; default the built-in scenes) as the module docstring
    says. Returns {"scenes", "wall_s" (unprofiled), "profiled_s", "phases_s" {extraction, learning, twin_worlds},
    "parts_s" {kernels, numpy, python}, "kernels_s", "numpy_s", "python_s" (name → own seconds, largest first),
    "top_python" [[function, own s, calls]...]}."""
    if scene_paths is None:
        from simcars.replay import builtin_scenes_dir
        scene_paths = sorted(builtin_scenes_dir().glob("scene-*.json"))
    scenes = [load_scene(path) for path in scene_paths]
    tic = time.perf_counter()
    for meta, recording in scenes:
        analyse_scene(recording, meta.agent_ids, config, meta=meta)
    wall = time.perf_counter() - tic
    phases: dict[str, float] = defaultdict(float)
    profiler = cProfile.Profile()
    with _named_kernels():
        tic = time.perf_counter()
        for meta, recording in scenes:
            profiler.enable()
            analysis = analyse_scene(recording, meta.agent_ids, config, meta=meta)
            profiler.disable()
            for name in ("extraction", "learning", "twin_worlds"):
                phases[name] += analysis.timing[name]
        profiled = time.perf_counter() - tic
    parts, top = _own_times(pstats.Stats(profiler))
    return {"scenes": len(scenes), "wall_s": wall, "profiled_s": profiled, "phases_s": dict(phases),
            "parts_s": {part: sum(times.values()) for part, times in parts.items()},
            **{f"{part}_s": dict(sorted(times.items(), key=lambda kv: -kv[1])) for part, times in parts.items()},
            "top_python": top}


def _own_times(stats: pstats.Stats) -> tuple[dict[str, dict[str, float]], list[list]]:
    """Own seconds per kernel, per numpy function and per Python module; the largest Python functions."""
    parts: dict[str, dict[str, float]] = {"kernels": defaultdict(float), "numpy": defaultdict(float),
                                          "python": defaultdict(float)}
    functions: list[list] = []
    for name, row in stats.get_stats_profile().func_profiles.items():
        own, filename = row.tottime, row.file_name
        if filename == _KERNEL_FILE:
            parts["kernels"][name] += own
        elif filename == "~" and ("numpy" in name or name.startswith("<method '") and "ndarray" in name):
            parts["numpy"][name.strip("<>{}")] += own
        elif filename == "~":
            parts["python"]["builtins"] += own
        else:
            module = _module_of(filename)
            (parts["numpy"] if module.startswith("numpy") else parts["python"])[module] += own
            if not module.startswith("numpy"):
                functions.append([f"{module}.{name}:{row.line_number}", own, row.ncalls])
    functions.sort(key=lambda item: -float(item[1]))
    return {part: dict(times) for part, times in parts.items()}, functions[:TOP]


def _module_of(filename: str) -> str:
    """The dotted module of a source file (its path from the package root), or the file name."""
    path = Path(filename)
    for package in ("simcars", "numpy", "numba", "pandas"):
        if package in path.parts:
            parts = path.with_suffix("").parts
            return ".".join(parts[len(parts) - parts[::-1].index(package) - 1:])
    for layer in ("envs", "analysis", "replay"):                     # the source tree of an editable install
        if layer in path.parts:
            parts = path.with_suffix("").parts
            return "simcars." + ".".join(parts[len(parts) - parts[::-1].index(layer) - 1:])
    return path.name


#: The file name cProfile records for the kernels' named callers.
_KERNEL_FILE = "<compiled kernel>"


@contextlib.contextmanager
def _named_kernels() -> Iterator[None]:
    """Call every compiled kernel of the package (a numba dispatcher defined in a ``simcars`` module) through a
    Python function of its own name (file ``_KERNEL_FILE``), in every module that holds it, for the block."""
    from numba.core.registry import CPUDispatcher

    modules = [m for key, m in list(sys.modules.items()) if key.startswith("simcars.") and m is not None]
    named: dict[int, object] = {}
    patched = []
    for module in modules:
        for name, value in list(vars(module).items()):
            if isinstance(value, CPUDispatcher) and value.py_func.__module__.startswith("simcars."):
                if id(value) not in named:
                    named[id(value)] = _named(value.py_func.__name__, value)
                patched.append((module, name, value))
                setattr(module, name, named[id(value)])
    try:
        yield
    finally:
        for module, name, value in patched:
            setattr(module, name, value)


def _named(name: str, kernel):
    def call(*args):
        return kernel(*args)

    code = call.__code__.replace(co_name=name, co_qualname=name, co_filename=_KERNEL_FILE)
    return types.FunctionType(code, {}, name, None, call.__closure__)


def format_profile(figures: dict) -> str:
    """Human-readable lines of ``profile_analysis``'s figures."""
    total = sum(figures["parts_s"].values()) or 1.0
    phases = figures["phases_s"]
    lines = [f"profile of {figures['scenes']} scenes on one core: {figures['wall_s']:.2f} s unprofiled, "
             f"{figures['profiled_s']:.2f} s under cProfile",
             "  phases: " + ", ".join(f"{name} {phases[name]:.2f} s" for name in ("extraction", "learning",
                                                                                  "twin_worlds"))]
    for part, title in (("kernels", "compiled kernels"), ("numpy", "numpy"), ("python", "Python")):
        seconds = figures["parts_s"][part]
        items = list(figures[f"{part}_s"].items())[:TOP]
        lines.append(f"  {title}: {seconds:.2f} s ({100 * seconds / total:.0f} %): "
                     + ", ".join(f"{name} {value:.2f}" for name, value in items))
    lines.append("  largest Python functions by own time: " + ", ".join(
        f"{name} {own:.2f} s ({calls} calls)" for name, own, calls in figures["top_python"]))
    return "\n".join(lines)
