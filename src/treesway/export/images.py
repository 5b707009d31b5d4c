"""Image files written with numpy and zlib only: PNG (8 or 16 bits per
channel) and OpenEXR (half-float scanlines, ZIP-compressed or not)."""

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


EXR_NO_COMPRESSION = 0
EXR_ZIP_COMPRESSION = 3
"""OpenEXR compression codes (the file format's ``compression`` attribute)."""

_ZIP_LINES = 16
"""Scanlines per block of ZIP_COMPRESSION (the file format fixes it)."""


def _zip_block(raw: bytes) -> bytes:
    """A block of ZIP_COMPRESSION, as OpenEXR's ImfZip writes it: the bytes
    split into the even- and the odd-indexed half, each byte then stored as
    its difference from the one before (+128, mod 256), and the result
    deflated; a block that would not shrink is stored raw (a reader tells
    the two apart by the size)."""
    a = np.frombuffer(raw, np.uint8)
    t = np.concatenate([a[0::2], a[1::2]])
    d = t.copy()
    d[1:] = (t[1:].astype(np.int16) - t[:-1].astype(np.int16) + 128).astype(np.uint8)
    packed = zlib.compress(d.tobytes(), 6)
    return packed if len(packed) < len(raw) else raw


def exr_bytes(image: NDArray, compression: str = "zip") -> bytes:
    """OpenEXR 2.0 of an (H, W, 4) array as half floats, channels R G B A,
    increasing Y (row 0 at the top), no mips (a single-part scanline image).

    ``compression``: ``"zip"`` (the default: lossless deflate in blocks of
    16 scanlines, OpenEXR's ZIP_COMPRESSION, which every EXR reader takes;
    about half the size of the uncompressed file for a vertex animation
    texture) or ``"none"`` (one scanline per block)."""
    if compression not in ("zip", "none"):
        raise ValueError(f"exr_bytes: compression: got {compression!r}, expected 'zip' or 'none'")
    a = np.asarray(image, np.float32)
    if a.ndim != 3 or a.shape[2] != 4:
        raise ValueError("exr_bytes: expected 4 channels (RGBA)")
    h, w, _ = a.shape
    half = a.astype("<f2")
    code, lines = (EXR_ZIP_COMPRESSION, _ZIP_LINES) if compression == "zip" else (EXR_NO_COMPRESSION, 1)

    def attr(name: str, kind: str, value: bytes) -> bytes:
        return name.encode() + b"\0" + kind.encode() + b"\0" + struct.pack("<i", len(value)) + value

    # channels are stored in alphabetical order: A B G R
    names = ["A", "B", "G", "R"]
    chlist = b"".join(n.encode() + b"\0" + struct.pack("<iBBBBii", 1, 0, 0, 0, 0, 1, 1) for n in names) + b"\0"
    box = struct.pack("<iiii", 0, 0, w - 1, h - 1)
    header = (struct.pack("<ii", 20000630, 2)
              + attr("channels", "chlist", chlist)
              + attr("compression", "compression", bytes([code]))
              + attr("dataWindow", "box2i", box)
              + attr("displayWindow", "box2i", box)
              + attr("lineOrder", "lineOrder", b"\0")
              + attr("pixelAspectRatio", "float", struct.pack("<f", 1.0))
              + attr("screenWindowCenter", "v2f", struct.pack("<ff", 0.0, 0.0))
              + attr("screenWindowWidth", "float", struct.pack("<f", 1.0))
              + b"\0")
    # a block: each of its scanlines, each scanline its channels in the header's order
    planar = np.ascontiguousarray(half[:, :, [3, 2, 1, 0]].transpose(0, 2, 1))  # (H, channel A B G R, W)
    blocks = []
    for y in range(0, h, lines):
        raw = planar[y:y + lines].tobytes()
        data = _zip_block(raw) if code == EXR_ZIP_COMPRESSION else raw
        blocks.append(struct.pack("<ii", y, len(data)) + data)
    first = len(header) + 8 * len(blocks)
    starts = np.cumsum([0] + [len(b) for b in blocks[:-1]]) + first
    offsets = struct.pack(f"<{len(blocks)}Q", *(int(o) for o in starts))
    return header + offsets + b"".join(blocks)
