"""The inD-family formats (inD, rounD, exiD, uniD; docs/datasets.md, inD, rounD, exiD and uniD): validated reading
into a Recording (``reader``), writing in the datasets' exact formats (``writer``) and the files' columns
(``columns``)."""

from .columns import LEVELX_DATASETS
from .reader import LevelXTables, ListColumn, find_lanelet2_map, read_levelx, read_levelx_tables, recording_from_tables
from .writer import write_levelx

__all__ = ["LevelXTables", "ListColumn", "read_levelx_tables", "read_levelx", "write_levelx",
           "recording_from_tables", "find_lanelet2_map", "LEVELX_DATASETS"]
