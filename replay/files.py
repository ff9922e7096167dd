"""Locating a recording's files: ``NN_`` / ``N_`` prefixes and the trimmed-scene names of the convoy extraction."""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

from .errors import RecordingFormatError

PARTS = ("recordingMeta", "tracksMeta", "tracks")


@dataclass(frozen=True)
class RecordingFiles:
    """Paths of one recording's three CSV files (they need not exist yet: writers use this too).

    ``find_recording`` also accepts gzip-compressed files (``.csv.gz``), as the built-in data ship.
    """

    recording_meta: Path
    tracks_meta: Path
    tracks: Path

    @classmethod
    def from_stem(cls, directory: str | os.PathLike, stem: str, separator: str = "_") -> RecordingFiles:
        """Files ``{stem}{separator}{part}.csv`` in ``directory``: ``("05", "_")`` or a scene stem with ``"-"``."""
        base = Path(directory)
        return cls(*(base / f"{stem}{separator}{part}.csv" for part in PARTS))

    def paths(self) -> tuple[Path, Path, Path]:
        return (self.recording_meta, self.tracks_meta, self.tracks)


def find_recording(directory: str | os.PathLike, recording: int | str) -> RecordingFiles:
    """The files of recording ``recording`` in ``directory``.

    ``recording`` is a recording id (``5`` finds ``05_*.csv`` or ``5_*.csv``), an explicit prefix (``"05"``), or
    the stem of a trimmed scene (``"scene-1-2_follows_1-2_independent"``, files ``<stem>-tracks.csv`` etc.).
    RecordingFormatError naming the directory and the names tried if no complete set exists.
    """
    base = Path(directory)
    if not base.is_dir():
        raise RecordingFormatError(base, "directory not found")
    candidates: list[RecordingFiles] = []
    if isinstance(recording, int) or (isinstance(recording, str) and recording.isdigit()):
        number = int(recording)
        stems = [str(recording)] if isinstance(recording, str) else []
        stems += [f"{number:02d}", str(number)]
        candidates = [RecordingFiles.from_stem(base, s) for s in dict.fromkeys(stems)]
    else:
        candidates = [RecordingFiles.from_stem(base, recording, "-"), RecordingFiles.from_stem(base, recording)]
    for files in map(_existing_or_compressed, candidates):
        if all(p.is_file() for p in files.paths()):
            return files
    for files in map(_existing_or_compressed, candidates):
        if files.recording_meta.is_file():
            missing = [p.name for p in files.paths() if not p.is_file()]
            raise RecordingFormatError(base, f"recording {recording!r} is incomplete: missing {missing}")
    tried = sorted(p.name for files in candidates for p in files.paths()[:1])
    raise RecordingFormatError(base, f"no recording {recording!r} here; looked for {tried}")


def _existing_or_compressed(files: RecordingFiles) -> RecordingFiles:
    """Each path, or its ``.gz`` twin where only that exists."""
    def pick(path: Path) -> Path:
        compressed = path.with_name(path.name + ".gz")
        return compressed if not path.is_file() and compressed.is_file() else path

    return RecordingFiles(*(pick(p) for p in files.paths()))


_ID_PATTERN = re.compile(r"^(\d+)_recordingMeta\.csv(\.gz)?$")


def recording_ids(directory: str | os.PathLike) -> list[int]:
    """Ids of the recordings in ``directory`` (files ``NN_recordingMeta.csv`` or ``N_recordingMeta.csv``, or
    ``.csv.gz``), sorted."""
    base = Path(directory)
    if not base.is_dir():
        raise RecordingFormatError(base, "directory not found")
    ids = {int(m.group(1)) for p in base.iterdir() if (m := _ID_PATTERN.match(p.name))}
    return sorted(ids)
