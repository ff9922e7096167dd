"""Benchmark of highD file I/O: write and read a highD-sized recording, beside plain ``pandas.read_csv``.

The recording is built directly with numpy (no traffic model): 3 + 3 lanes, vehicles entering at a fixed
interval per lane and driving at a lane speed with a small sinusoidal variation, so boxes never overlap and every
track is lane-consistent. Reading is measured in fresh subprocesses so that each measurement starts clean:
``read_highd`` (validation + conversion to a Recording) in one, ``pandas.read_csv`` of the three files (default
C engine, no validation) in another. Peak memory is the process's peak resident set size after the
read, also given minus the same figure measured after the imports (the interpreter + library baseline). On
Linux the figure is ``VmHWM`` of ``/proc/self/status`` instead: ``ru_maxrss`` survives ``exec``, so a child of
this (large) process would report the parent's peak; elsewhere ``ru_maxrss`` is used.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from simcars.replay import Recording, RecordingMeta, Track, highd_road_map, write_highd

FRAME_RATE = 25.0
#: Image-y lane markings (m): 3 upper lanes (ids 2-4, towards -x) and 3 lower lanes (ids 6-8, towards +x).
UPPER_MARKINGS = (8.0, 11.8, 15.6, 19.4)
LOWER_MARKINGS = (25.0, 28.8, 32.6, 36.4)
#: Recorded section along x (m), as in highD (~420 m).
SECTION = (0.0, 420.0)
#: Vehicles per minute and lane; with 6 lanes, 17 min give ~1,500 tracks, as an average highD recording.
VEHICLES_PER_MINUTE_AND_LANE = 14.7
#: Mean lane speeds (m/s), slow (outer) lane first; ~32 s to cross the section, ~800 rows per track.
LANE_SPEEDS = (11.5, 13.0, 14.5)
#: Speed variation: amplitude (m/s) and period (s) of the sinusoid added to the lane speed.
SPEED_AMPLITUDE, SPEED_PERIOD = 0.3, 20.0
TRUCK_SHARE = 0.2

_READ_SCRIPT = """
import json, resource, sys, time

def peak_kib():
    # VmHWM is this process image's own peak RSS; ru_maxrss survives exec, so on Linux it would include the
    # peak of the (large) benchmark process that forked us.
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss

mode, directory, stem = sys.argv[1:4]
if mode == "simcars":
    from simcars.replay import read_highd as read
else:
    import pandas
    from simcars.replay import find_recording

    def read(directory, stem):
        return [pandas.read_csv(path) for path in find_recording(directory, stem).paths()]
baseline = peak_kib()
start = time.perf_counter()
result = read(directory, stem)
seconds = time.perf_counter() - start
json.dump({"seconds": seconds, "baseline_kb": baseline, "peak_kb": peak_kib()}, sys.stdout)
"""


def highd_sized_recording(minutes: float = 17.0, seed: int = 0) -> Recording:
    """A synthetic highD Recording of ``minutes`` (min) with ~88 tracks per minute (see the module docstring)."""
    rng = np.random.default_rng(seed)
    frames = max(1, round(minutes * 60 * FRAME_RATE))
    road_map = highd_road_map(UPPER_MARKINGS, LOWER_MARKINGS)
    lanes = [(lane, 1, lane - 2) for lane in (2, 3, 4)] + [(lane, 2, 8 - lane) for lane in (6, 7, 8)]
    tracks: list[Track] = []
    for lane, direction, slowness in lanes:
        tracks.extend(_lane_tracks(rng, frames, lane, direction, LANE_SPEEDS[slowness], start_id=len(tracks) + 1))
    meta = RecordingMeta(dataset="highd", recording_id=1, location_id=1, frame_rate=FRAME_RATE,
                         speed_limit=math.nan, first_frame=1)
    return Recording(meta, tracks, road_map, source="bench_io")


def _lane_tracks(rng: np.random.Generator, frames: int, lane: int, direction: int, speed: float,
                 start_id: int) -> list[Track]:
    """Tracks of one lane: entries at a fixed interval from before frame 1 (so the road starts full)."""
    # lane k lies between markings k-2 and k-1 (docs/datasets.md, highD "Lanes")
    markings = UPPER_MARKINGS + LOWER_MARKINGS
    centre_y = -(markings[lane - 2] + markings[lane - 1]) / 2
    crossing = (SECTION[1] - SECTION[0]) / speed * FRAME_RATE
    interval = FRAME_RATE * 60 / VEHICLES_PER_MINUTE_AND_LANE
    entries = np.arange(-crossing, frames, interval)
    sign = 1.0 if direction == 2 else -1.0
    tracks: list[Track] = []
    for entry in entries:
        first, last = max(1, math.ceil(entry)), min(frames, math.floor(entry + crossing))
        if last < first:
            continue
        t = (np.arange(first, last + 1) - entry) / FRAME_RATE
        phase = rng.uniform(0, 2 * math.pi)
        omega = 2 * math.pi / SPEED_PERIOD
        along = speed * t + SPEED_AMPLITUDE / omega * (np.cos(phase) - np.cos(omega * t + phase))
        velocity = speed + SPEED_AMPLITUDE * np.sin(omega * t + phase)
        accel = SPEED_AMPLITUDE * omega * np.cos(omega * t + phase)
        truck = rng.random() < TRUCK_SHARE
        length = rng.uniform(12.0, 18.0) if truck else rng.uniform(3.8, 5.2)
        width = rng.uniform(2.4, 2.6) if truck else rng.uniform(1.7, 2.1)
        x = SECTION[0] + along if direction == 2 else SECTION[1] - along
        zeros = np.zeros_like(t)
        tracks.append(Track(
            id=start_id + len(tracks), frames=np.arange(first, last + 1),
            position=np.column_stack([x, np.full_like(t, centre_y)]),
            heading=np.full_like(t, 0.0 if direction == 2 else math.pi),
            velocity=np.column_stack([sign * velocity, zeros]), acceleration=np.column_stack([sign * accel, zeros]),
            length=length, width=width, vehicle_class="truck" if truck else "car", driving_direction=direction,
        ))
    return tracks


def _measure_read(mode: str, directory: Path, stem: str) -> dict:
    """Run one read (``simcars`` or ``pandas``) in a fresh interpreter: seconds and peak RSS (KiB) figures."""
    output = subprocess.run([sys.executable, "-c", _READ_SCRIPT, mode, str(directory), stem],
                            capture_output=True, text=True, check=True)
    return json.loads(output.stdout)


def bench_io(minutes: float = 17.0, seed: int = 0, workdir: str | os.PathLike | None = None) -> dict:
    """Write and read back a highD-sized recording of ``minutes``; times in s, memory in MiB.

    Returns ``rows`` and ``tracks`` written, ``write_seconds``, ``read_seconds`` (read_highd to a Recording),
    ``peak_rss_mb`` (peak RSS of the read minus the post-import baseline), ``peak_rss_total_mb``,
    ``baseline_rss_mb``, ``tracks_csv_mb`` (file size), the same read figures for ``pandas.read_csv`` of the three
    files (``pandas_read_seconds``, ``pandas_peak_rss_mb``) and ``read_vs_pandas`` = read_seconds /
    pandas_read_seconds. Files go to ``workdir`` (kept) or a temporary directory (removed).
    """
    recording = highd_sized_recording(minutes, seed)
    context = contextlib.nullcontext(workdir) if workdir is not None else tempfile.TemporaryDirectory()
    with context as directory:
        directory = Path(directory)
        start = time.perf_counter()
        files = write_highd(recording, directory)
        write_seconds = time.perf_counter() - start
        stem = f"{recording.meta.recording_id:02d}"
        ours = _measure_read("simcars", directory, stem)
        theirs = _measure_read("pandas", directory, stem)
        tracks_csv_mb = files.tracks.stat().st_size / 2**20
    return {
        "rows": sum(len(t) for t in recording.tracks.values()),
        "tracks": len(recording.tracks),
        "write_seconds": write_seconds,
        "read_seconds": ours["seconds"],
        "peak_rss_mb": (ours["peak_kb"] - ours["baseline_kb"]) / 1024,
        "peak_rss_total_mb": ours["peak_kb"] / 1024,
        "baseline_rss_mb": ours["baseline_kb"] / 1024,
        "tracks_csv_mb": tracks_csv_mb,
        "pandas_read_seconds": theirs["seconds"],
        "pandas_peak_rss_mb": (theirs["peak_kb"] - theirs["baseline_kb"]) / 1024,
        "read_vs_pandas": ours["seconds"] / theirs["seconds"],
    }


if __name__ == "__main__":
    print(json.dumps(bench_io(float(sys.argv[1])) if len(sys.argv) > 1 else bench_io(), indent=2))
