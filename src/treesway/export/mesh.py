"""Simple export meshes, each in its branch's local frame (+Y along the axis).

- :func:`branch_tube`: an open tapered tube, one ring at the base (radius
  ``branch_radius``) and one at the tip (the radius of the thickest child, at
  most the branch's own, or 0.6 x its own for a terminal branch).
- :func:`leaf_quads`: one quad per leaf, the blade ``leaf_width`` x
  ``leaf_length`` from the petiole base along leaf Z, texture coordinates for a
  leaf-shaped alpha mask (:func:`leaf_mask_png`).
"""

from __future__ import annotations

import math
import struct
import zlib

import numpy as np
from numpy.typing import NDArray

from treesway.model import TreeModel

F64 = NDArray[np.float64]
TERMINAL_TAPER = 0.6
"""Tip radius of a terminal branch as a fraction of its base radius."""


def tip_radii(model: TreeModel) -> F64:
    """(n_branch,) tip radius of each branch's tube, m."""
    r = model.branch_radius
    tip = TERMINAL_TAPER * r.copy()
    par = model.branch_parent
    child_max = np.zeros_like(r)
    has = par >= 0
    np.maximum.at(child_max, par[has], r[has])
    fork = model.branch_n_children > 0
    tip[fork] = np.minimum(child_max[fork], r[fork])
    return tip


def tube_indices(sides: int) -> NDArray[np.uint16]:
    """Triangle indices of one tube with ``sides`` vertices per ring (ring 0 at
    the base, ring 1 at the tip), counter-clockwise seen from outside."""
    s = np.arange(sides)
    a, b = s, (s + 1) % sides
    c, d = a + sides, b + sides
    return np.stack([a, c, b, b, c, d], axis=1).reshape(-1).astype(np.uint16)


def branch_tube(length: float, r0: float, r1: float, sides: int) -> tuple[F64, F64]:
    """Positions and normals (2 * sides, 3) of one tapered tube in the branch's
    local frame."""
    ang = 2.0 * np.pi * np.arange(sides) / sides
    c, s = np.cos(ang), np.sin(ang)
    pos = np.concatenate([np.stack([r0 * c, np.zeros(sides), r0 * s], 1),
                          np.stack([r1 * c, np.full(sides, length), r1 * s], 1)])
    slope = (r0 - r1) / length
    nrm = np.stack([c, np.full(sides, slope), s], 1) / math.sqrt(1.0 + slope * slope)
    return pos, np.concatenate([nrm, nrm])


LEAF_CORNERS = np.array([[-0.5, 0.0, 0.0], [0.5, 0.0, 0.0], [0.5, 0.0, 1.0], [-0.5, 0.0, 1.0]])
"""Quad corners in the leaf frame, in units of (width, -, length)."""
LEAF_UV = np.array([[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]])
LEAF_INDICES = np.array([0, 2, 1, 0, 3, 2])
"""Two triangles whose front face is the blade's upper side (+Y of the leaf)."""


def leaf_corners_leafframe(length: F64, width: F64) -> F64:
    """(n_leaf, 4, 3) quad corners in each leaf's own frame."""
    scale = np.stack([width, np.ones_like(width), length], axis=1)
    return LEAF_CORNERS[None, :, :] * scale[:, None, :]


def leaf_quads(model: TreeModel, leaves: NDArray[np.integer]) -> tuple[F64, F64, F64, NDArray[np.uint32]]:
    """Rest positions (4k, 3), normals (4k, 3), UVs (4k, 2) and indices (6k,) of
    the leaves ``leaves`` (k of them) in their branch's local frame."""
    corners = leaf_corners_leafframe(model.leaf_length[leaves], model.leaf_width[leaves])
    rot = model.leaf_rot[leaves]
    pos = model.leaf_offset[leaves][:, None, :] + np.einsum("lij,lvj->lvi", rot, corners)
    nrm = np.repeat(rot[:, None, :, 1], 4, axis=1)
    uv = np.broadcast_to(LEAF_UV, (len(leaves), 4, 2))
    idx = (LEAF_INDICES[None, :] + 4 * np.arange(len(leaves))[:, None]).astype(np.uint32)
    return pos.reshape(-1, 3), nrm.reshape(-1, 3), uv.reshape(-1, 2).copy(), idx.reshape(-1)


def flutter_rotation(angles: F64) -> F64:
    """(..., 3, 3) ``R_Y(theta_X) R_X(theta_Y) R_Z(theta_R)`` (see ``treesway.leaves``)."""
    tx, ty, tr = angles[..., 0], angles[..., 1], angles[..., 2]
    cx, sx = np.cos(tx), np.sin(tx)
    cy, sy = np.cos(ty), np.sin(ty)
    cr, sr = np.cos(tr), np.sin(tr)
    f = np.empty(angles.shape[:-1] + (3, 3))
    f[..., 0, 0] = cx * cr + sx * sy * sr
    f[..., 0, 1] = -cx * sr + sx * sy * cr
    f[..., 0, 2] = sx * cy
    f[..., 1, 0] = cy * sr
    f[..., 1, 1] = cy * cr
    f[..., 1, 2] = -sy
    f[..., 2, 0] = -sx * cr + cx * sy * sr
    f[..., 2, 1] = sx * sr + cx * sy * cr
    f[..., 2, 2] = cx * cy
    return f


def leaf_mask_png(size: int = 64) -> bytes:
    """An RGBA PNG, white, whose alpha is a pointed leaf outline filling the
    quad (1 inside, 0 outside): the leaf material's alpha mask."""
    v, u = np.mgrid[0:size, 0:size]
    x = (u + 0.5) / size * 2.0 - 1.0  # -1..1 across the blade
    z = 1.0 - (v + 0.5) / size  # 0 at the petiole (bottom row) .. 1 at the tip
    half = np.sin(np.pi * np.clip(z, 0, 1)) ** 0.8  # half-width profile, widest mid-blade
    inside = np.abs(x) <= half
    rgba = np.full((size, size, 4), 255, np.uint8)
    rgba[..., 3] = np.where(inside, 255, 0)
    raw = b"".join(b"\x00" + rgba[row].tobytes() for row in range(size))

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", size, size, 8, 6, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b"")
