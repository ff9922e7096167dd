"""The highD format (docs/datasets.md, highD): validated reading into a Recording (``reader``), writing in the exact
file layout (``writer``), and the files' columns (``columns``)."""

from .columns import NEIGHBOUR_COLUMNS, RECORDING_META_COLUMNS, TRACKS_COLUMNS, TRACKS_META_COLUMNS
from .reader import HighDTables, read_highd, read_highd_tables
from .writer import write_highd

__all__ = ["HighDTables", "read_highd", "read_highd_tables", "write_highd", "RECORDING_META_COLUMNS",
           "TRACKS_META_COLUMNS", "TRACKS_COLUMNS", "NEIGHBOUR_COLUMNS"]
