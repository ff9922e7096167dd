"""The dataset-independent, immutable model of a recording: tracks, road map and metadata.

All positions are box centres in the recording's local right-handed frame (m): x east / along the road, y north.
highD's image frame (y down, top-left box corners) is converted on reading and back on writing.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, fields, replace
from types import MappingProxyType

import numpy as np

from .errors import ConfigError, SceneError
from .roadmap import RoadMap

#: Datasets whose formats SimCARS reads and writes.
DATASETS = ("highd", "ind", "round", "exid", "unid")


def _frozen(values, dtype) -> np.ndarray:
    array = np.array(values, dtype=dtype)
    array.setflags(write=False)
    return array


def unwrap_heading(heading: np.ndarray) -> np.ndarray:
    """Remove jumps of more than π between consecutive headings (rad), so differences are true yaw changes."""
    return np.unwrap(np.asarray(heading, dtype=np.float64))


@dataclass(frozen=True, eq=False)
class Track:
    """One recorded object over its lifetime, one entry per frame.

    Attributes:
        id: track id of the recording.
        frames: (T,) int64 frame numbers, contiguous and ascending.
        position: (T, 2) box centre (m).
        heading: (T,) yaw (rad), counter-clockwise from +x, unwrapped (no jumps of 2π).
        velocity: (T, 2) m/s; acceleration: (T, 2) m/s², as recorded.
        length, width: box size (m) along / across the heading (0 for VRUs in inD-family data).
        vehicle_class: lower-case class name of the dataset (``car``, ``truck``, ``truck_bus``, ``bicycle``, ...).
        driving_direction: highD's 1 (towards −x) or 2 (towards +x); 0 where the dataset has none.
        lane_ids: (T,) the dataset's lane per frame (highD ``laneId``, exiD first ``laneletId``); 0 = none.
    """

    id: int
    frames: np.ndarray
    position: np.ndarray
    heading: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    length: float
    width: float
    vehicle_class: str
    driving_direction: int = 0
    lane_ids: np.ndarray | None = None

    def __post_init__(self) -> None:
        count = len(self.frames)
        set_ = object.__setattr__
        set_(self, "frames", _frozen(self.frames, np.int64))
        set_(self, "position", _frozen(self.position, np.float64).reshape(count, 2))
        set_(self, "heading", _frozen(self.heading, np.float64).reshape(count))
        set_(self, "velocity", _frozen(self.velocity, np.float64).reshape(count, 2))
        set_(self, "acceleration", _frozen(self.acceleration, np.float64).reshape(count, 2))
        lanes = np.zeros(count, dtype=np.int64) if self.lane_ids is None else self.lane_ids
        set_(self, "lane_ids", _frozen(lanes, np.int64).reshape(count))
        set_(self, "length", float(self.length))
        set_(self, "width", float(self.width))
        set_(self, "id", int(self.id))
        set_(self, "driving_direction", int(self.driving_direction))
        if count == 0:
            raise ConfigError(f"track {self.id} has no frames")
        if np.any(np.diff(self.frames) != 1):
            raise ConfigError(f"track {self.id}: frames must be contiguous and ascending")

    @property
    def first_frame(self) -> int:
        return int(self.frames[0])

    @property
    def last_frame(self) -> int:
        return int(self.frames[-1])

    def __len__(self) -> int:
        return len(self.frames)

    def index(self, frame: int) -> int:
        """Row of ``frame`` in this track's arrays; SceneError if the track was not recorded at that frame."""
        row = int(frame) - self.first_frame
        if not 0 <= row < len(self.frames):
            raise SceneError(f"track {self.id} has no frame {frame}; it lives in frames "
                             f"{self.first_frame}..{self.last_frame}")
        return row

    def speed(self) -> np.ndarray:
        """(T,) speed magnitude (m/s)."""
        return np.hypot(self.velocity[:, 0], self.velocity[:, 1])

    def between(self, first: int, last: int) -> Track | None:
        """The part of the track inside frames ``first..last`` (inclusive), or None if it does not overlap."""
        lo = max(first, self.first_frame) - self.first_frame
        hi = min(last, self.last_frame) - self.first_frame + 1
        if hi <= lo:
            return None
        if lo == 0 and hi == len(self.frames):
            return self
        assert self.lane_ids is not None  # __post_init__ fills it
        return replace(
            self,
            frames=self.frames[lo:hi],
            position=self.position[lo:hi],
            heading=self.heading[lo:hi],
            velocity=self.velocity[lo:hi],
            acceleration=self.acceleration[lo:hi],
            lane_ids=self.lane_ids[lo:hi],
        )


@dataclass(frozen=True, eq=False)
class RecordingMeta:
    """Recording-level facts.

    Attributes:
        dataset: one of DATASETS.
        recording_id, location_id: as in the recordingMeta file.
        frame_rate: Hz (25 in every LevelX dataset).
        speed_limit: m/s; NaN when the recording has none (highD's −1).
        first_frame: frame number of time 0 (1 in highD, 0 in the inD family).
        utm_origin: (x, y) UTM (m) of the local origin (inD family), or None.
        attributes: every other recordingMeta column, verbatim (weekday, start time, lane markings, ...).
    """

    dataset: str
    recording_id: int
    location_id: int = 0
    frame_rate: float = 25.0
    speed_limit: float = math.nan
    first_frame: int = 0
    utm_origin: tuple[float, float] | None = None
    attributes: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.dataset not in DATASETS:
            raise ConfigError(f"unknown dataset {self.dataset!r}; expected one of {DATASETS}")
        if not (self.frame_rate > 0 and math.isfinite(self.frame_rate)):
            raise ConfigError(f"frame rate must be a positive number of Hz, got {self.frame_rate}")
        object.__setattr__(self, "attributes", MappingProxyType(dict(self.attributes)))

    def __reduce__(self):
        """Pickled (and deep-copied) with its attributes as a plain dict; the read-only view cannot be."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        return (type(self), tuple({**values, "attributes": dict(self.attributes)}.values()))

    @property
    def frame_step(self) -> float:
        """Time between frames (s)."""
        return 1.0 / self.frame_rate


@dataclass(frozen=True, eq=False)
class Recording:
    """An immutable recording: metadata, tracks by ascending id, and the road map.

    Build one with a reader (``read_highd``, ``read_levelx``), the generator, or directly from Tracks.
    """

    meta: RecordingMeta
    tracks: Mapping[int, Track]
    road_map: RoadMap
    source: str | None = None

    def __init__(self, meta: RecordingMeta, tracks: Iterable[Track] | Mapping[int, Track], road_map: RoadMap,
                 source: str | None = None):
        items = tracks.values() if isinstance(tracks, Mapping) else tracks
        by_id: dict[int, Track] = {}
        for track in sorted(items, key=lambda t: t.id):
            if track.id in by_id:
                raise ConfigError(f"recording {meta.recording_id}: track id {track.id} appears twice")
            by_id[track.id] = track
        object.__setattr__(self, "meta", meta)
        object.__setattr__(self, "tracks", MappingProxyType(by_id))
        object.__setattr__(self, "road_map", road_map)
        object.__setattr__(self, "source", source)

    def __reduce__(self):
        """Pickled (and deep-copied) with its tracks as a plain dict; the read-only view cannot be."""
        return (type(self), (self.meta, dict(self.tracks), self.road_map, self.source))

    def __repr__(self) -> str:
        first, last = self.frame_range if self.tracks else (0, -1)
        return (f"Recording({self.meta.dataset} {self.meta.recording_id}, {len(self.tracks)} tracks, "
                f"frames {first}..{last}, {len(self.road_map)} lanes)")

    @property
    def track_ids(self) -> tuple[int, ...]:
        return tuple(self.tracks)

    def track(self, track_id: int) -> Track:
        """The track with ``track_id``; SceneError naming the recording if it has none."""
        try:
            return self.tracks[int(track_id)]
        except KeyError:
            ids = self.track_ids
            span = f"{ids[0]}..{ids[-1]}" if ids else "none"
            raise SceneError(f"recording {self.meta.recording_id} ({self.source or self.meta.dataset}) has no "
                             f"track {track_id}; its track ids span {span}") from None

    @property
    def frame_range(self) -> tuple[int, int]:
        """(first, last) frame with any track (inclusive)."""
        if not self.tracks:
            raise SceneError(f"recording {self.meta.recording_id} has no tracks")
        return (min(t.first_frame for t in self.tracks.values()), max(t.last_frame for t in self.tracks.values()))

    def time_of(self, frame: int | np.ndarray) -> float | np.ndarray:
        """Seconds since the recording's first frame number (``meta.first_frame``)."""
        return (frame - self.meta.first_frame) / self.meta.frame_rate

    def tracks_at(self, frame: int) -> tuple[int, ...]:
        """Ids of the tracks recorded at ``frame``."""
        return tuple(i for i, t in self.tracks.items() if t.first_frame <= frame <= t.last_frame)

    def window(self, first: int, last: int) -> Recording:
        """Tracks cut to frames ``first..last`` (inclusive); tracks outside the window are dropped."""
        if last < first:
            raise SceneError(f"empty window: last frame {last} is before first frame {first}")
        parts = (t.between(first, last) for t in self.tracks.values())
        return Recording(self.meta, [p for p in parts if p is not None], self.road_map, self.source)

    def select(self, track_ids: Iterable[int]) -> Recording:
        """Only the given tracks (SceneError for an id the recording lacks)."""
        return Recording(self.meta, [self.track(i) for i in track_ids], self.road_map, self.source)
