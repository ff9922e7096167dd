"""``generate``: a synthetic recording of a dataset with its ground truth; ``write_generated``: its files."""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, fields
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from ..atomic import write_text_atomic
from ..errors import ConfigError
from ..recording import Recording
from .ground_truth import GroundTruth, build_ground_truth
from .highway import HighwayOptions, HighwayScenario
from .junction import JunctionOptions, JunctionScenario
from .onramp import OnRampOptions, OnRampScenario
from .tracks import number_tracks, vehicle_drafts
from .traffic import Simulation

#: Datasets the generator imitates: dataset → (options class, scenario class).
SCENARIOS = {
    "highd": (HighwayOptions, HighwayScenario),
    "exid": (OnRampOptions, OnRampScenario),
    "ind": (JunctionOptions, JunctionScenario),
}

#: Simulation step (s): the datasets' 25 Hz.
STEP = 0.04


@dataclass(frozen=True, eq=False)
class GeneratedRecording:
    """A synthetic recording, its ground truth, and how it was made (dataset, seed, resolved options)."""

    recording: Recording
    ground_truth: GroundTruth
    dataset: str
    seed: int
    options: Any


def resolve_options(dataset: str, options: dict[str, Any]):
    """The dataset's options dataclass with ``options`` applied; ConfigError for an unknown dataset or key or a
    value of the wrong type."""
    if dataset not in SCENARIOS:
        raise ConfigError(f"unknown dataset {dataset!r} for the generator; expected one of {sorted(SCENARIOS)}")
    cls = SCENARIOS[dataset][0]
    known = {f.name: f for f in fields(cls)}
    unknown = sorted(set(options) - set(known))
    if unknown:
        raise ConfigError(f"unknown option(s) {unknown} for dataset {dataset!r}; valid options are {sorted(known)}")
    defaults = cls()
    converted = {}
    for name, value in options.items():
        default = getattr(defaults, name)
        try:
            if isinstance(default, bool):
                ok = isinstance(value, bool)
            elif isinstance(default, int):
                ok = isinstance(value, (int, np.integer)) and not isinstance(value, bool)
                value = int(value)
            elif isinstance(default, float):
                ok = isinstance(value, (int, float, np.number)) and not isinstance(value, bool)
                value = float(value)
            else:
                value = tuple(float(v) for v in value)
                ok = len(value) == len(default) and all(math.isfinite(v) for v in value) and value[0] <= value[1]
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ConfigError(f"option {name!r} of dataset {dataset!r} must be like {default!r}, got {value!r}")
        converted[name] = value
    return dataclasses.replace(defaults, **converted)


def generate(dataset: str, seconds: float, seed: int, **options: Any) -> GeneratedRecording:
    """Simulate ``seconds`` s of ``dataset``-like traffic (``"highd"``, ``"exid"``, ``"ind"``) with RNG ``seed``.

    Options are the fields of HighwayOptions / OnRampOptions / JunctionOptions. The simulation warms up before
    the first frame, so the recording starts with traffic on the road. Deterministic given the arguments.
    """
    resolved = resolve_options(dataset, options)
    if not (isinstance(seconds, (int, float)) and math.isfinite(seconds) and seconds > 0):
        raise ConfigError(f"seconds must be a positive number of seconds, got {seconds!r}")
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool):
        raise ConfigError(f"seed must be an integer, got {seed!r}")
    rng = np.random.default_rng(int(seed))
    scenario = SCENARIOS[dataset][1](resolved, rng)
    simulation = Simulation(scenario, rng, STEP)
    first_step = int(round(scenario.warmup / STEP))
    frames = max(1, int(round(seconds / STEP)))
    simulation.run(first_step + frames + 2, log_from_step=first_step - 2)
    log = simulation.log()
    meta = scenario.meta(resolved.recording_id, frames * STEP)
    drafts = vehicle_drafts(log, scenario, first_step, first_step + frames - 1, meta.first_frame, STEP)
    drafts += scenario.scripted_drafts(first_step, frames, meta.first_frame, STEP)
    tracks, ids = number_tracks(drafts)
    recording = Recording(meta, tracks, scenario.road_map, source=f"synthetic {dataset}, seed {int(seed)}")
    truth = build_ground_truth(log, ids, recording.tracks, first_step, meta.first_frame, STEP)
    return GeneratedRecording(recording, truth, dataset, int(seed), MappingProxyType(dataclasses.asdict(resolved)))


def existing_outputs(dataset: str, out_dir: str | os.PathLike, recording_id: int | None = None) -> list[Path]:
    """The files in ``out_dir`` that ``write_generated`` of a ``dataset`` recording with ``recording_id``
    (default: the dataset options' ``recording_id``) would replace or stand beside under the same id: every
    ``NN_*`` / ``N_*`` file of that id, and for inD / exiD the map ``maps/location<id>.osm``."""
    options = resolve_options(dataset, {})
    number = options.recording_id if recording_id is None else recording_id
    out = Path(out_dir)
    found = {p for stem in {f"{number:02d}", str(number)} for p in out.glob(f"{stem}_*")}
    if dataset != "highd":
        found.add(out / "maps" / f"location{options.location_id}.osm")
    return sorted(p for p in found if p.exists())


def write_generated(generated: GeneratedRecording, out_dir: str | os.PathLike,
                    recording_id: int | None = None) -> list[Path]:
    """Write ``generated`` in its dataset's format into ``out_dir``: the three CSVs (highD also its placeholder
    image; inD/exiD their lanelet2 map at ``maps/location<id>.osm``) and ``<stem>_groundTruth.json``.

    ``recording_id`` overrides the recording's id (and so the file stem). Returns the paths written.
    """
    out = Path(out_dir)
    recording = generated.recording
    if recording_id is not None:
        if not isinstance(recording_id, int) or recording_id < 0:
            raise ConfigError(f"recording_id must be a non-negative integer, got {recording_id!r}")
        meta = dataclasses.replace(recording.meta, recording_id=recording_id)
        recording = Recording(meta, recording.tracks, recording.road_map, recording.source)
    stem = f"{recording.meta.recording_id:02d}"
    if generated.dataset == "highd":
        from ..highd import write_highd

        files = write_highd(recording, out, stem)
        written = list(files.paths())
    else:
        from ..levelx import write_levelx

        map_path = out / "maps" / f"location{recording.meta.location_id}.osm"
        files = write_levelx(recording, out, stem, map_path=map_path)
        written = [*files.paths(), map_path]
    truth_path = out / f"{stem}_groundTruth.json"
    write_text_atomic(truth_path, generated.ground_truth.to_json())
    return [*written, truth_path]
