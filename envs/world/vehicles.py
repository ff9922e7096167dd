"""Per-body constants of the front-wheel-drive car model, from each track's box size and class (docs/method.md, "Vehicle
parameters").

Cars and trucks (every class of highD, and the non-VRU classes of the inD family) use the reference's formulas

    l = box length along the heading (m),  w = box width across it (m),  h = 0.806·w (m),
    m = 116·l·w·h (kg),  L_a = 0.292·l (m, centre of mass to EACH axle),  r_w = 0.19 m,
    I = 0.0833·m·(l² + w²) (kg·m²),

e.g. a 4.5 × 1.9 m car: h = 1.5314 m, m ≈ 1518.9 kg, L_a = 1.314 m. Vulnerable road users of inD/exiD get the
reference's nominal values: motorcycle / bicycle l = 1.915, w = 0.72, h = 1, m = 110, L_a = 0.6225, r_w = 0.17;
pedestrian l = 0.25, w = 0.4, h = 1.6, m = 70, L_a = 0.01, r_w = 0.8 (their boxes are 0 × 0 in the files).
Every body shares the tyre and drag constants of ``fwd_car.hpp``: cornering stiffness C = 49675 N/rad per axle,
slip clamp ±π/2, drag area A_d = 0.631 m² (the paper resources' "0.616" is the steering limit).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from simcars.replay import ConfigError, Track

HEIGHT_PER_WIDTH = 0.806
DENSITY = 116.0                      # kg/m³ of the box l·w·h
AXLE_PER_LENGTH = 0.292
WHEEL_RADIUS = 0.19                  # m
INERTIA_FACTOR = 0.0833
CORNERING_STIFFNESS = 49675.0        # N/rad per axle
MAX_SLIP_ANGLE = math.pi / 2         # rad
DRAG_AREA = 0.631                    # m²
AIR_DENSITY = 1.2578                 # kg/m³

#: (l, w, h, m, L_a, r_w) of the inD-family VRU classes.
TWO_WHEELER = (1.915, 0.72, 1.0, 110.0, 0.6225, 0.17)
PEDESTRIAN = (0.25, 0.4, 1.6, 70.0, 0.01, 0.8)
TWO_WHEELER_CLASSES = ("motorcycle", "bicycle")
PEDESTRIAN_CLASSES = ("pedestrian",)


@dataclass(frozen=True, eq=False)
class BodyParams:
    """Constants of N bodies, each a (N,) float64 array (read-only).

    Attributes:
        length, width, height: box size (m): along the heading, across it, vertical.
        mass: kg.  inertia: yaw moment of inertia (kg·m²).  axle: centre of mass to each axle L_a (m).
        wheel_radius: r_w (m).  drag_area: A_d (m²).  cornering: C (N/rad per axle).  max_slip: α_max (rad).
    """

    length: np.ndarray
    width: np.ndarray
    height: np.ndarray
    mass: np.ndarray
    inertia: np.ndarray
    axle: np.ndarray
    wheel_radius: np.ndarray
    drag_area: np.ndarray
    cornering: np.ndarray
    max_slip: np.ndarray

    def __post_init__(self) -> None:
        count = len(np.atleast_1d(self.length))
        for name in self.__dataclass_fields__:
            array = np.array(getattr(self, name), dtype=np.float64).reshape(count)
            if not np.isfinite(array).all():
                raise ConfigError(f"body parameter {name} must be finite, got {array}")
            array.setflags(write=False)
            object.__setattr__(self, name, array)

    def __len__(self) -> int:
        return len(self.length)

    def take(self, columns) -> BodyParams:
        """The constants of the bodies at ``columns`` only (in that order)."""
        return BodyParams(**{name: getattr(self, name)[columns] for name in self.__dataclass_fields__})


def car_constants(length: float, width: float) -> tuple[float, float, float, float, float, float]:
    """(l, w, h, m, L_a, r_w) of the car formulas for a box of ``length`` × ``width`` (m)."""
    height = HEIGHT_PER_WIDTH * width
    mass = DENSITY * length * width * height
    return length, width, height, mass, AXLE_PER_LENGTH * length, WHEEL_RADIUS


def body_constants(length: float, width: float, vehicle_class: str, dataset: str) -> tuple[float, ...]:
    """(l, w, h, m, L_a, r_w) of one track: VRU nominal values in the inD family, the car formulas otherwise."""
    kind = vehicle_class.strip().lower()
    if dataset != "highd":
        if kind in TWO_WHEELER_CLASSES:
            return TWO_WHEELER
        if kind in PEDESTRIAN_CLASSES:
            return PEDESTRIAN
    if not (length > 0 and width > 0 and math.isfinite(length) and math.isfinite(width)):
        raise ConfigError(f"a {kind or 'vehicle'} needs a positive finite box size, got {length} x {width} m")
    return car_constants(length, width)


def body_params(tracks: Sequence[Track], dataset: str) -> BodyParams:
    """BodyParams of ``tracks`` (in order) of a recording of ``dataset`` (``highd``, ``ind``, ``exid``, ...)."""
    rows = []
    for track in tracks:
        try:
            rows.append(body_constants(track.length, track.width, track.vehicle_class, dataset))
        except ConfigError as error:
            raise ConfigError(f"track {track.id}: {error}") from None
    table = np.array(rows, dtype=np.float64).reshape(len(rows), 6)
    length, width, height, mass, axle, wheel = table.T
    count = len(rows)
    return BodyParams(
        length=length, width=width, height=height, mass=mass,
        inertia=INERTIA_FACTOR * mass * (length**2 + width**2),
        axle=axle, wheel_radius=wheel,
        drag_area=np.full(count, DRAG_AREA), cornering=np.full(count, CORNERING_STIFFNESS),
        max_slip=np.full(count, MAX_SLIP_ANGLE),
    )
