"""Every track row of a recording as the inD-family writer writes it: rounded to the written decimals, and the
pyarrow text cells of numbers and ``;``-joined lists."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from ..recording import Recording

__all__ = ["DECIMALS", "WrittenRows", "fixed_text", "integer_text", "joined_text", "rounded"]

#: Decimals of every written real number in tracks / tracksMeta (as the released files).
DECIMALS = 5
#: Written numbers are integers of this many units (1 = 10^-DECIMALS).
SCALE = 10**DECIMALS
FULL_TURN = 360 * SCALE


@dataclass(frozen=True, eq=False)
class WrittenRows:
    """Every track row of a recording, concatenated in track order and rounded as written.

    Attributes: track (R,) id; frame, lifetime (R,); starts (T,) first row per track; position (R, 2) m;
    heading (R,) deg in [0, 360); velocity (R, 2) m/s; acceleration (R, 2) m/s²; length, width (R,) m; lane_hint
    (R,) the Track.lane_ids (0 = none).
    """

    track: np.ndarray
    frame: np.ndarray
    lifetime: np.ndarray
    starts: np.ndarray
    position: np.ndarray
    heading: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    length: np.ndarray
    width: np.ndarray
    lane_hint: np.ndarray

    @classmethod
    def of(cls, recording: Recording) -> WrittenRows:
        tracks = list(recording.tracks.values())
        sizes = np.array([len(t) for t in tracks], dtype=np.int64)

        def stack(name: str, shape: tuple[int, ...] = ()) -> np.ndarray:
            parts = [getattr(t, name) for t in tracks]
            return np.concatenate(parts) if parts else np.zeros((0, *shape))

        frames = stack("frames").astype(np.int64)
        turns = np.rint(np.degrees(stack("heading")) % 360.0 * SCALE).astype(np.int64) % FULL_TURN
        return cls(
            track=np.repeat([t.id for t in tracks], sizes).astype(np.int64),
            frame=frames,
            lifetime=frames - np.repeat([t.first_frame for t in tracks], sizes).astype(np.int64),
            starts=np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64) if tracks else sizes,
            position=rounded(stack("position", (2,))),
            heading=turns / SCALE,
            velocity=rounded(stack("velocity", (2,))),
            acceleration=rounded(stack("acceleration", (2,))),
            length=np.repeat(rounded(np.array([t.length for t in tracks])), sizes),
            width=np.repeat(rounded(np.array([t.width for t in tracks])), sizes),
            lane_hint=stack("lane_ids").astype(np.int64),
        )


def rounded(values: np.ndarray) -> np.ndarray:
    """Values as written with DECIMALS decimals and read back (n / 10^5 is the float nearest the text)."""
    return np.rint(np.asarray(values, dtype=np.float64) * SCALE) / SCALE


def fixed_text(values: np.ndarray) -> pa.Array:
    """Text of ``values`` with DECIMALS decimals ("-0.00000" never appears), vectorised with pyarrow kernels."""
    scaled = np.rint(np.asarray(values, dtype=np.float64) * SCALE).astype(np.int64)
    magnitude = np.abs(scaled)
    whole = pc.cast(pa.array(magnitude // SCALE), pa.string())
    fraction = pc.utf8_lpad(pc.cast(pa.array(magnitude % SCALE), pa.string()), DECIMALS, "0")
    sign = pc.if_else(pa.array(scaled < 0), "-", "")
    return pc.binary_join_element_wise(sign, whole, ".", fraction, "")


def integer_text(values: np.ndarray) -> pa.Array:
    return pc.cast(pa.array(np.asarray(values, dtype=np.int64)), pa.string())


def joined_text(offsets: np.ndarray, texts: pa.Array) -> pa.Array:
    """``;``-joined cells of the flat ``texts`` split at ``offsets`` (R + 1)."""
    return pc.binary_join(pa.ListArray.from_arrays(pa.array(offsets, type=pa.int64()).cast(pa.int32()), texts), ";")
