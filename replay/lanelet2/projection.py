"""Lanelet2 coordinates: WGS84 lat/lon ↔ UTM (north hemisphere) and the recording's local frame (the ``lanelet2``
package docstring, "Coordinates")."""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import pyproj
from pyproj.enums import TransformDirection

from ..errors import ConfigError

__all__ = ["DEFAULT_UTM_ZONE", "local_origin", "projection", "utm_transformer", "utm_zone_of", "wgs84_of_utm"]

#: UTM zone of every LevelX site (Aachen / Cologne, zone 32N).
DEFAULT_UTM_ZONE = 32


def utm_zone_of(longitude: float) -> int:
    """Standard 6° UTM zone (1..60) of a WGS84 longitude (deg); no Norway/Svalbard exceptions."""
    return int(math.floor((float(longitude) + 180.0) / 6.0)) % 60 + 1


@lru_cache(maxsize=16)
def utm_transformer(zone: int, north: bool) -> pyproj.Transformer:
    """WGS84 (lon, lat) deg → UTM (easting, northing) m of ``zone``."""
    if not 1 <= zone <= 60:
        raise ConfigError(f"UTM zone must be 1..60, got {zone}")
    return pyproj.Transformer.from_crs("EPSG:4326", f"EPSG:{(32600 if north else 32700) + zone}", always_xy=True)


def projection(utm_zone: int | None, lat_lon_hint) -> tuple[int, bool]:
    """(zone, northern hemisphere): ``utm_zone`` if given (north), else the zone of the hint's longitude, else 32N."""
    if utm_zone is not None:
        return int(utm_zone), True
    if lat_lon_hint is not None:
        lat, lon = (float(v) for v in lat_lon_hint)
        if not (abs(lat) <= 90 and abs(lon) <= 180):
            raise ConfigError(f"lat_lon_hint must be (lat, lon) in degrees, got {lat_lon_hint}")
        return utm_zone_of(lon), lat >= 0
    return DEFAULT_UTM_ZONE, True


def wgs84_of_utm(easting: float, northing: float, zone: int = DEFAULT_UTM_ZONE) -> tuple[float, float]:
    """(lat, lon) deg of a UTM point (m) in ``zone`` north."""
    lon, lat = utm_transformer(int(zone), True).transform(easting, northing, direction=TransformDirection.INVERSE)
    return float(lat), float(lon)


def local_origin(utm_origin) -> np.ndarray:
    """``utm_origin`` as a checked (2,) array (m)."""
    origin = np.asarray(utm_origin, dtype=np.float64)
    if origin.shape != (2,) or not np.isfinite(origin).all():
        raise ConfigError(f"utm_origin must be a finite (x, y) pair in metres, got {utm_origin}")
    return origin
