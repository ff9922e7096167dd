"""Stand-ins for the datasets' background images, which may not be redistributed."""

from __future__ import annotations

import struct
import zlib


def placeholder_png() -> bytes:
    """A valid 1×1 grey 8-bit PNG (written where a recording's ``NN_highway.png`` / ``NN_background.png`` goes)."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    header = struct.pack(">IIBBBBB", 1, 1, 8, 0, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(b"\x00\x80"))
            + chunk(b"IEND", b""))
