"""Lanelet2 maps (OSM XML, ``.osm``) read into a RoadMap (``reader``) and written from one (``writer``).

Coordinates (``projection``): nodes carry WGS84 ``lat``/``lon`` (deg), the Lanelet2 standard. They are projected to
UTM (north hemisphere) and the recording's UTM origin (xUtmOrigin, yUtmOrigin, m) is subtracted, so lanes land in
the tracks' local frame (docs/datasets.md, "Lanelet2 maps"). Other coordinate tags (``local_x``/``local_y`` of Autoware
maps, ``ele``) are ignored. Local coordinates are rounded to 1 µm, far below the maps' accuracy, so that a map written
and read again is bit-identical to the map read the first time. The lane graph a map gives: ``reader``.
"""

from .projection import utm_zone_of, wgs84_of_utm
from .reader import parse_lanelet2, read_lanelet2
from .writer import format_lanelet2, write_lanelet2

__all__ = ["read_lanelet2", "write_lanelet2", "parse_lanelet2", "format_lanelet2", "utm_zone_of", "wgs84_of_utm"]
