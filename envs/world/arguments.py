"""Checks of the World's arguments: integers (frames, counts, ids) and per-world values."""

import numpy as np

from simcars.replay import ConfigError


def integer(value, name: str) -> int:
    """``value`` as an int (integral floats allowed); ConfigError naming ``name`` otherwise."""
    if type(value) is int:                  # the common case, checked first (World.clone's cost is a few µs)
        return value
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        if isinstance(value, (float, np.floating)) and float(value).is_integer():
            return int(value)
        raise ConfigError(f"{name} must be an integer, got {value!r}")
    return int(value)


def per_world(value, count: int, name: str, kind) -> np.ndarray:
    """``value`` as a (count,) array of floats (kind float) or integers (kind int); ConfigError otherwise."""
    array = np.asarray(value)
    if array.ndim == 0:
        array = np.full(count, array.item())
    if array.shape != (count,):
        raise ConfigError(f"{name} must be a scalar or an array of {count} values (one per selected world), "
                          f"got shape {array.shape}")
    if kind is float:
        try:
            return array.astype(np.float64)
        except (TypeError, ValueError):
            raise ConfigError(f"{name} must be numbers, got {value!r}") from None
    if array.dtype.kind == "f":
        bad = ~np.isfinite(array) | (array != np.round(array))
        if bad.any():
            raise ConfigError(f"{name} must be integers, got {array[bad][0]}")
    elif array.dtype.kind not in "iu":
        raise ConfigError(f"{name} must be integers, got {value!r}")
    return array.astype(np.int64)
