"""``profile_analysis``: where the causal analysis of convoy scenes spends its time (``simcars bench analysis
--profile``).

Every scene (default: the built-in ones) is analysed once to warm the compiled kernels, then once under ``cProfile``.
numba reports a call from Python into a compiled kernel to the profiler as a call of the kernel's Python function
(its source file and line), so a kernel's own time is that of its function; a kernel called from another kernel
counts in its caller's. The own times then fall into three parts: compiled kernels (per kernel of the package: the
World's ``kernels`` and ``fused``, the analysis's ``forking``), numpy (its functions and array methods), and Python
(the interpreter running our code, per module; builtins such as ``len`` included). Profile rows are told apart by
file, line and name (function names repeat across modules). The analysis's own split of its wall
time (extraction, learning: world 0's candidates and the fits; twin worlds) comes with it. cProfile adds a cost to
every Python call, so the Python part is inflated; the unprofiled wall time of the same scenes is reported beside it.
"""

from __future__ import annotations

import cProfile
import pstats
import sys
import time
from collections import defaultdict
from collections.abc import Iterable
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
    kernels = _kernel_sources()
    functions: list[list] = []
    for (filename, line, name), (_, calls, own, _, _) in stats.stats.items():     # type: ignore[attr-defined]
        if (filename, line) in kernels:
            parts["kernels"][name] += own
        elif filename == "~" and ("numpy" in name or name.startswith("<method '") and "ndarray" in name):
            parts["numpy"][name.strip("<>{}")] += own
        elif filename == "~":
            parts["python"]["builtins"] += own
        else:
            module = _module_of(filename)
            (parts["numpy"] if module.startswith("numpy") else parts["python"])[module] += own
            if not module.startswith("numpy"):
                functions.append([f"{module}.{name}:{line}", own, calls])
    functions.sort(key=lambda item: -float(item[1]))
    return {part: dict(times) for part, times in parts.items()}, functions[:TOP]


def _kernel_sources() -> set[tuple[str, int]]:
    """(source file, first line) of every compiled kernel of the package (a numba dispatcher in a ``simcars``
    module)."""
    from numba.core.registry import CPUDispatcher

    modules = [m for key, m in list(sys.modules.items()) if key.startswith("simcars.") and m is not None]
    return {(value.py_func.__code__.co_filename, value.py_func.__code__.co_firstlineno)
            for module in modules for value in list(vars(module).values())
            if isinstance(value, CPUDispatcher) and value.py_func.__module__.startswith("simcars.")}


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
