"""Recordings of drone traffic (highD, inD, rounD, exiD, uniD): the Recording model, readers, writers, road maps,
synthetic recordings and the two-vehicle convoy scene extraction."""

from .atomic import atomic_paths, check_writable_file, check_writable_folder, write_bytes_atomic, write_text_atomic
from .builtin import BUILTIN, builtin_dir, builtin_scenes_dir
from .errors import ConfigError, MapFormatError, OutputError, RecordingFormatError, SceneError, SimCARSError
from .files import RecordingFiles, find_recording, recording_ids
from .highd import HighDTables, read_highd, read_highd_tables, write_highd
from .highd_map import highd_road_map
from .lanelet2 import read_lanelet2, write_lanelet2
from .levelx import LevelXTables, read_levelx, read_levelx_tables, write_levelx
from .reading import check_map_path, detect_dataset, read_recording
from .recording import DATASETS, Recording, RecordingMeta, Track, unwrap_heading
from .roadmap import BOUNDARY_TOLERANCE, Lane, LanePoint, RoadMap
from .scenes import SceneMeta, extract_directory, load_scene, read_json_object, read_scene_meta
from .tables import Column, open_text, read_header, read_table

__all__ = [
    "ConfigError", "MapFormatError", "OutputError", "RecordingFormatError", "SceneError", "SimCARSError",
    "HighDTables", "read_highd", "read_highd_tables", "write_highd",
    "read_lanelet2", "write_lanelet2", "LevelXTables", "read_levelx", "read_levelx_tables", "write_levelx",
    "RecordingFiles", "find_recording", "recording_ids", "check_map_path", "detect_dataset", "read_recording",
    "DATASETS", "Recording", "RecordingMeta", "Track", "unwrap_heading",
    "Lane", "LanePoint", "RoadMap", "BOUNDARY_TOLERANCE", "highd_road_map",
    "atomic_paths", "check_writable_file", "check_writable_folder", "write_bytes_atomic", "write_text_atomic",
    "BUILTIN", "builtin_dir", "builtin_scenes_dir",
    "SceneMeta", "extract_directory", "load_scene", "read_json_object", "read_scene_meta",
    "Column", "open_text", "read_header", "read_table",
]
