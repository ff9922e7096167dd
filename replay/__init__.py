"""Recordings of drone traffic (highD, inD, rounD, exiD, uniD): the Recording model, readers, writers, road maps,
synthetic recordings and the two-vehicle convoy scene extraction."""

from .errors import ConfigError, MapFormatError, RecordingFormatError, SceneError, SimCARSError
from .highd import HighDTables, read_highd, read_highd_tables, write_highd
from .lanelet2 import read_lanelet2, write_lanelet2
from .levelx import LevelXTables, read_levelx, read_levelx_tables, write_levelx
from .files import RecordingFiles, find_recording, recording_ids
from .recording import DATASETS, Recording, RecordingMeta, Track, unwrap_heading
from .roadmap import Lane, LanePoint, RoadMap

__all__ = [
    "ConfigError", "MapFormatError", "RecordingFormatError", "SceneError", "SimCARSError",
    "HighDTables", "read_highd", "read_highd_tables", "write_highd",
    "read_lanelet2", "write_lanelet2", "LevelXTables", "read_levelx", "read_levelx_tables", "write_levelx",
    "RecordingFiles", "find_recording", "recording_ids",
    "DATASETS", "Recording", "RecordingMeta", "Track", "unwrap_heading",
    "Lane", "LanePoint", "RoadMap",
]
