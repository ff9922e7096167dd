"""Typed errors for bad recordings, maps, scenes and configuration.

Every message names the file, the column / key / element, the row where known, what was found and what was
expected, so that a user can fix the input without reading a traceback from pandas or pyarrow.
"""

from __future__ import annotations

from os import PathLike


class SimCARSError(Exception):
    """Base class of every error SimCARS raises for bad user input."""


class ConfigError(SimCARSError, ValueError):
    """An option, argument or keyword has a value SimCARS cannot use."""


class RecordingFormatError(SimCARSError, ValueError):
    """A recording file is missing, or one of its columns or rows is not in the dataset's format.

    Attributes:
        path: the offending file (or directory when a file is missing).
        column: the offending column, if one.
        row: 1-based data row (the header is row 0), if one.
    """

    #: How the message labels ``column``.
    location_label = "column"

    def __init__(self, path: str | PathLike, message: str, *, column: str | None = None, row: int | None = None):
        self.path = str(path)
        self.column = column
        self.row = row
        self.message = message
        where = self.path
        if column is not None:
            where += f", {self.location_label} '{column}'"
        if row is not None:
            where += f", row {row}"
        super().__init__(f"{where}: {message}")

    def __reduce__(self):
        # keyword-only arguments: pickle (process pools, Ray) rebuilds the error from all of them
        return _rebuild_format_error, (type(self), self.path, self.message, self.column, self.row)


def _rebuild_format_error(kind, path, message, column, row):
    return kind(path, message, column=column, row=row)


class MapFormatError(RecordingFormatError):
    """A road map (lanelet2 .osm, or the lane markings of a highD recording) cannot be read or is inconsistent.

    ``column`` holds the element (e.g. ``"relation 1203"``) when the problem is inside an .osm file.
    """

    location_label = "element"


class SceneError(SimCARSError, ValueError):
    """A scene names tracks, frames or files that the recording does not have, or its meta JSON is malformed."""


class OutputError(SimCARSError, OSError):
    """An output file or folder cannot be written: the path is a file (or under one), read-only, or the disk is
    full. The message names the path and the system's reason."""
