"""Image files written with numpy and zlib only: PNG (8 or 16 bits per
channel) and OpenEXR (half-float, uncompressed scanlines)."""

from __future__ import annotations

import struct
import zlib

import numpy as np
from numpy.typing import NDArray


def _chunk(tag: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)


def png_bytes(image: NDArray, level: int = 9) -> bytes:
    """PNG of an (H, W), (H, W, 3) or (H, W, 4) uint8 or uint16 array (row 0 at
    the top): grey, RGB or RGBA, 8 or 16 bits per channel."""
    a = np.asarray(image)
    if a.ndim == 2:
        a = a[:, :, None]
    h, w, c = a.shape
    colour = {1: 0, 3: 2, 4: 6}[c]
    if a.dtype == np.uint16:
        depth = 16
        rows = a.astype(">u2")
    elif a.dtype == np.uint8:
        depth = 8
        rows = a
    else:
        raise TypeError(f"png_bytes: expected uint8 or uint16, got {a.dtype}")
    raw = np.concatenate([np.zeros((h, 1), np.uint8), np.ascontiguousarray(rows).view(np.uint8).reshape(h, -1)], axis=1)
    ihdr = struct.pack(">IIBBBBB", w, h, depth, colour, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", zlib.compress(raw.tobytes(), level))
            + _chunk(b"IEND", b""))


def exr_bytes(image: NDArray) -> bytes:
    """OpenEXR 2.0 of an (H, W, 4) array as half floats, channels R G B A, no
    compression, increasing Y (row 0 at the top), no mips (a single-part
    scanline image)."""
    a = np.asarray(image, np.float32)
    h, w, c = a.shape
    if c != 4:
        raise ValueError("exr_bytes: expected 4 channels (RGBA)")
    half = a.astype("<f2")

    def attr(name: str, kind: str, value: bytes) -> bytes:
        return name.encode() + b"\0" + kind.encode() + b"\0" + struct.pack("<i", len(value)) + value

    # channels are stored in alphabetical order: A B G R
    names = ["A", "B", "G", "R"]
    chlist = b"".join(n.encode() + b"\0" + struct.pack("<iBBBBii", 1, 0, 0, 0, 0, 1, 1) for n in names) + b"\0"
    box = struct.pack("<iiii", 0, 0, w - 1, h - 1)
    header = (struct.pack("<ii", 20000630, 2)
              + attr("channels", "chlist", chlist)
              + attr("compression", "compression", b"\0")
              + attr("dataWindow", "box2i", box)
              + attr("displayWindow", "box2i", box)
              + attr("lineOrder", "lineOrder", b"\0")
              + attr("pixelAspectRatio", "float", struct.pack("<f", 1.0))
              + attr("screenWindowCenter", "v2f", struct.pack("<ff", 0.0, 0.0))
              + attr("screenWindowWidth", "float", struct.pack("<f", 1.0))
              + b"\0")
    line_bytes = w * 2 * 4
    first = len(header) + 8 * h
    offsets = struct.pack(f"<{h}Q", *(first + y * (8 + line_bytes) for y in range(h)))
    order = [3, 2, 1, 0]  # A B G R from the RGBA array
    body = bytearray()
    for y in range(h):
        body += struct.pack("<ii", y, line_bytes)
        body += b"".join(half[y, :, k].tobytes() for k in order)
    return header + offsets + bytes(body)
