"""What several commands share."""

from __future__ import annotations

from simcars.replay import DATASETS, ConfigError


def recording_argument(text: str) -> tuple[str, str]:
    """(folder, recording id or prefix) of ``--recording DIR:ID``."""
    directory, sep, recording = text.rpartition(":")
    if not sep or not directory or not recording:
        raise ConfigError(f"--recording must be DIR:ID (e.g. highD/data:5), got {text!r}")
    return directory, recording


def add_format_options(group) -> None:
    """``--dataset`` and ``--map``: the file format of the recording read and its lanelet2 map."""
    group.add_argument("--dataset", default="auto", choices=["auto", *DATASETS],
                       help="file format (default auto: highD if tracksMeta has 'id', else the inD family)")
    group.add_argument("--map", metavar="PATH", help="lanelet2 .osm map of an inD/rounD/exiD/uniD recording "
                                                     "(default: found beside the data)")
