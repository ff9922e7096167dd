"""Recordings of drone traffic (highD, inD, rounD, exiD, uniD): the Recording model, readers, writers, road maps,
synthetic recordings and the two-vehicle convoy scene extraction."""

from .errors import ConfigError, MapFormatError, RecordingFormatError, SceneError, SimCARSError
from .highd import HighDTables, read_highd, read_highd_tables, write_highd
from .files import RecordingFiles, find_recording, recording_ids
from .recording import DATASETS, Recording, RecordingMeta, Track, unwrap_heading
from .roadmap import Lane, LanePoint, RoadMap

__all__ = [
    "ConfigError", "MapFormatError", "RecordingFormatError", "SceneError", "SimCARSError",
    "HighDTables", "read_highd", "read_highd_tables", "write_highd",
    "RecordingFiles", "find_recording", "recording_ids",
    "DATASETS", "Recording", "RecordingMeta", "Track", "unwrap_heading",
    "Lane", "LanePoint", "RoadMap",
]
