"""What every synthetic scenario shares: entries that admit vehicles, driver sampling, default controls, and
the hooks the recorder needs (recorded area, lane ids, metadata)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from ..recording import RecordingMeta
from ..roadmap import RoadMap
from .drivers import DriverProfile, sample_drivers
from .fleet import HEAVY_CLASSES, sample_classes, sample_sizes
from .inflow import Inflow, entry_speed
from .network import Network
from .tracks import TrackDraft
from .traffic import Simulation
from .traffic_data import Arrivals, Controls, View

#: The default recording id of generated recordings: one no real recording uses (highD 1–60, inD 0–32, exiD 0–92),
#: so that generating into a copy of a real dataset never takes a real recording's file names.
SYNTHETIC_RECORDING_ID = 99


@dataclass
class Entry:
    """One place where vehicles enter: its inflow, the corridors (routes) a vehicle may take from it with their
    probabilities, the corridors whose rearmost vehicle must leave room, and the class mix.

    ``pending`` holds the next vehicle, drawn once and admitted as soon as it fits.
    """

    inflow: Inflow
    corridors: tuple[int, ...]
    weights: tuple[float, ...]
    blocking: tuple[int, ...]
    class_shares: dict[str, float]
    tag: int = 0
    pending: dict | None = field(default=None, repr=False)


class TrafficScenario(ABC):
    """Base of the three scenarios. Subclasses set the attributes below in ``__init__`` and implement
    ``desired_speed``, ``recorded`` and ``meta``; they may refine ``controls``, ``lane_ids`` and
    ``scripted_drafts``.

    Attributes:
        network: the corridors driven on; road_map: the dataset map written with the recording.
        profile: the driver population.
        entries: where vehicles enter.
        logged_from, logged_to: (C,) station interval (m) per corridor logged by the simulation (the recorded
            area plus a margin, so that finite differences at its edges are central).
        warmup: simulated time (s) before the first recorded frame.
        speed_ceiling: (heavy, other) upper bound (m/s) of desired-speed rises.
    """

    network: Network
    road_map: RoadMap
    profile: DriverProfile
    entries: list[Entry]
    logged_from: np.ndarray
    logged_to: np.ndarray
    warmup: float
    speed_ceiling: tuple[float, float] = (25.5, 45.0)

    def __init__(self, rng: np.random.Generator):
        self.rng = rng

    # -- arrivals -------------------------------------------------------------------------------------------
    @abstractmethod
    def desired_speed(self, vehicle_class: str, corridor: int) -> float:
        """Desired speed (m/s) of a new vehicle of ``vehicle_class`` entering ``corridor``."""

    def max_lane_rank(self, vehicle_class: str) -> int:
        """Highest lane rank (0 = rightmost) a vehicle of this class may use."""
        return 1 if vehicle_class in HEAVY_CLASSES else 99

    def _draw(self, entry: Entry, step: float) -> dict:
        rng = self.rng
        choice = int(rng.choice(len(entry.corridors), p=np.asarray(entry.weights) / np.sum(entry.weights)))
        corridor = entry.corridors[choice]
        vehicle_class = str(sample_classes(rng, 1, entry.class_shares)[0])
        length, width = sample_sizes(rng, np.array([vehicle_class], dtype=object))
        heavy = vehicle_class in HEAVY_CLASSES
        desired = self.desired_speed(vehicle_class, corridor)
        drivers = sample_drivers(rng, self.profile, np.array([desired]), np.array([heavy]), step)
        return {"corridor": corridor, "class": vehicle_class, "length": float(length[0]),
                "width": float(width[0]), "drivers": drivers, "heavy": heavy}

    def arrivals(self, simulation: Simulation) -> Arrivals | None:
        """Admit the pending vehicle of every due entry that has room."""
        admitted = []
        for entry in self.entries:
            if not entry.inflow.due(simulation.time):
                continue
            if entry.pending is None:
                entry.pending = self._draw(entry, simulation.dt)
            vehicle = entry.pending
            drivers = vehicle["drivers"]
            speed = entry_speed(simulation.first_on(entry.blocking), vehicle["length"],
                                float(drivers.desired_speed[0]), float(drivers.time_headway[0]),
                                float(drivers.min_gap[0]))
            if speed is None:
                continue
            entry.inflow.admitted(self.rng, simulation.time)
            entry.pending = None
            admitted.append((vehicle, speed, entry.tag))
        if not admitted:
            return None
        drivers = [v["drivers"] for v, _, _ in admitted]
        merged = type(drivers[0])(**{name: np.concatenate([getattr(d, name) for d in drivers])
                                     for name in drivers[0].field_names()})
        ceiling = np.array([self.speed_ceiling[0] if v["heavy"] else self.speed_ceiling[1] for v, _, _ in admitted])
        return Arrivals(
            corridor=np.array([v["corridor"] for v, _, _ in admitted], dtype=np.int64),
            station=np.zeros(len(admitted)),
            speed=np.array([s for _, s, _ in admitted]),
            vehicle_class=np.array([v["class"] for v, _, _ in admitted], dtype=object),
            length=np.array([v["length"] for v, _, _ in admitted]),
            width=np.array([v["width"] for v, _, _ in admitted]),
            drivers=merged,
            speed_ceiling=np.maximum(ceiling, merged.desired_speed),
            max_lane_rank=np.array([self.max_lane_rank(v["class"]) for v, _, _ in admitted], dtype=np.int64),
            tag=np.array([t for _, _, t in admitted], dtype=np.int64),
        )

    def controls(self, simulation: Simulation, view: View) -> Controls:
        """No obstacles or special rules (subclasses add theirs)."""
        return Controls.default(len(view))

    # -- recording ------------------------------------------------------------------------------------------
    @abstractmethod
    def recorded(self, position: np.ndarray, corridor: np.ndarray, station: np.ndarray) -> np.ndarray:
        """(R,) whether box centres ``position`` (R, 2) m are inside the recorded area."""

    def lane_ids(self, position: np.ndarray, corridor: np.ndarray, station: np.ndarray) -> np.ndarray:
        """(R,) the dataset's lane id of centres ``position`` (R, 2) m, on ``corridor`` at ``station`` (the
        corridor the centre is in: the target once a lane change is half done)."""
        return self.network.lanelet(corridor, station)

    @abstractmethod
    def meta(self, recording_id: int, duration: float) -> RecordingMeta:
        """The recording's metadata for a recording of ``duration`` s."""

    def scripted_drafts(self, first_step: int, frames: int, first_frame: int, step: float) -> list[TrackDraft]:
        """Tracks not driven by the simulation (inD's pedestrians and cyclists); none by default."""
        return []
