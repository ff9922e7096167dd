"""One entry for reading a recording of any supported dataset: format detection, then the dataset's reader.

A highD tracksMeta file names its track column ``id``, every inD-family file (inD, rounD, exiD, uniD) ``trackId``;
which inD-family dataset a recording belongs to is then told apart by the inD-family reader (see
docs/datasets.md, Which dataset a file is).
"""

from __future__ import annotations

import os

from .errors import ConfigError
from .files import RecordingFiles, find_recording
from .highd import read_highd
from .levelx import read_levelx
from .recording import DATASETS, Recording
from .tables import read_header

__all__ = ["AUTO", "check_map_path", "detect_dataset", "read_recording"]

#: The ``dataset`` value that asks for detection from the files.
AUTO = "auto"


def detect_dataset(files: RecordingFiles, dataset: str | None = AUTO) -> str | None:
    """The dataset of the recording ``files``: ``dataset`` itself unless it is ``"auto"`` (or None); for
    ``"auto"``, ``"highd"`` when the tracksMeta header has no ``trackId`` column, else None (an inD-family
    recording, whose dataset ``read_levelx`` infers).

    ConfigError for a ``dataset`` that is neither ``"auto"`` nor one of DATASETS; RecordingFormatError naming
    the tracksMeta file if its header cannot be read.
    """
    if dataset not in (None, AUTO):
        if dataset not in DATASETS:
            raise ConfigError(f"dataset must be {AUTO!r} or one of {DATASETS}, got {dataset!r}")
        return dataset
    return "highd" if "trackId" not in read_header(files.tracks_meta) else None


def check_map_path(dataset: str | None, map_path: str | os.PathLike | None, option: str = "map_path") -> None:
    """ConfigError if a lanelet2 map is given for a highD recording (its lanes come from its lane markings);
    ``option`` names the setting in the message (``"--map"`` on the command line)."""
    if dataset == "highd" and map_path is not None:
        raise ConfigError(f"{option} is for inD/rounD/exiD/uniD lanelet2 maps; a highD recording's lanes come "
                          "from its recordingMeta lane markings")


def read_recording(directory: str | os.PathLike, recording_id: int | str, dataset: str = AUTO,
                   map_path: str | os.PathLike | None = None) -> Recording:
    """Read recording ``recording_id`` of ``directory`` into a Recording, whatever its dataset.

    Args:
        directory: folder of the recording's CSV files (``.csv`` or ``.csv.gz``).
        recording_id: a recording id (``5`` finds ``05_*.csv`` or ``5_*.csv``), a file prefix (``"05"``) or the
            stem of a trimmed convoy scene (see ``find_recording``).
        dataset: ``"auto"`` (detected by ``detect_dataset``) or one of DATASETS (``highd``, ``ind``, ``round``,
            ``exid``, ``unid``).
        map_path: a lanelet2 ``.osm`` map of an inD-family recording; None finds one near the data (see
            ``read_levelx``). Not for highD.

    Raises:
        RecordingFormatError: naming the file (column, row) when a file is missing or not in its dataset's format.
        ConfigError: for an unknown ``dataset``, or ``map_path`` given for a highD recording.
    """
    files = find_recording(directory, recording_id)
    kind = detect_dataset(files, dataset)
    check_map_path(kind, map_path)
    if kind == "highd":
        return read_highd(directory, recording_id)
    return read_levelx(directory, recording_id, kind, map_path)
