"""Export meshes from the shared geometry policy (:mod:`treesway.geometry`).

- :func:`skinned_bark`: one tree's bark in the bind pose (the rest pose, in
  world metres) with each vertex's joint; the tube's top rings are bound to
  the joint of the continuing child, so joins stay closed in every pose;
- :func:`skinned_leaves`: one tree's leaves, four corners each, in the bind
  pose, with per-leaf colour and the leaf's joint;
- :func:`branch_tube`: one branch's tube in its own frame, for the
  node-per-branch rig (its top ring at the child's rest pose);
- textures: :func:`bark_pngs`, :func:`leaf_png`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from treesway import geometry

from .images import png_bytes

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]


@dataclass
class SubMesh:
    """Vertex arrays of one primitive (bind pose or a branch frame).

    Attributes: ``position``, ``normal`` (V, 3); ``tangent`` (V, 4) or None;
    ``uv`` (V, 2) texture coordinates (glTF's: v grows down the image); ``color``
    (V, 3) linear or None; ``joint`` (V,) index into the skin's joints (or
    the branch for unskinned meshes); ``indices`` (T, 3).
    """

    position: F64
    normal: F64
    uv: F64
    joint: I64
    indices: I64
    tangent: F64 | None = None
    color: F64 | None = None

    @property
    def n_vertex(self) -> int:
        return int(self.position.shape[0])


def _select(mask: NDArray[np.bool_], indices: I64) -> tuple[I64, I64]:
    """Vertex ids kept by ``mask`` and the triangles among them, renumbered."""
    keep = np.flatnonzero(mask)
    new = np.full(mask.size, -1, np.int64)
    new[keep] = np.arange(keep.size)
    tri = new[indices]
    return keep, tri[(tri >= 0).all(axis=1)]


def skinned_bark(model, bark: geometry.BarkMesh, branches: I64, owner: I64) -> SubMesh:
    """The bark of ``branches`` (one tree) in the bind pose; ``owner`` maps each
    branch to its joint (index into the skin's joints)."""
    inside = np.zeros(model.n_branch, bool)
    inside[branches] = True
    keep, tri = _select(inside[bark.branch], bark.indices)
    pos, nrm, tan = bark.rest_world(model)
    tangent = np.concatenate([tan[keep], np.ones((keep.size, 1))], axis=1)
    return SubMesh(position=pos[keep], normal=nrm[keep], uv=bark.uv[keep], joint=owner[bark.bone[keep]], indices=tri,
                   tangent=tangent)


def leaf_colors(model, seed: int = 0) -> F64:
    """(n_leaf, 3) linear vertex colour of every leaf: the renderer's per-leaf
    albedo and crown occlusion, divided by the texture's blade brightness."""
    tint, occl = geometry.leaf_tints(model, seed)
    return np.clip(tint * (0.55 + 0.45 * occl)[:, None] / geometry.LEAF_TEXTURE_SCALE, 0.0, 1.0)


def skinned_leaves(model, leaves: NDArray[np.integer], owner: I64, corners_branch: F64 | None = None,
                   colors: F64 | None = None) -> SubMesh:
    """The leaves ``leaves`` in the bind pose, four corners each. ``corners_branch``
    (k, 4, 3): corner positions in the branch frame (default: the rest pose)."""
    leaves = np.asarray(leaves)
    k = leaves.size
    if corners_branch is None:
        corners_branch = geometry.leaf_positions(model, leaves)
    b = model.leaf_branch[leaves]
    fr = model.branch_frame[b]
    pos = model.branch_base[b][:, None, :] + np.einsum("lij,lvj->lvi", fr, corners_branch)
    nrm = np.einsum("lij,lj->li", fr, model.leaf_rot[leaves][:, :, 1])
    tri = (geometry.LEAF_TRIANGLES[None] + 4 * np.arange(k)[:, None, None]).reshape(-1, 3)
    col = colors[leaves] if colors is not None else leaf_colors(model)[leaves]
    return SubMesh(position=pos.reshape(-1, 3), normal=np.repeat(nrm, 4, axis=0),
                   uv=np.tile(geometry.LEAF_UV, (k, 1)), joint=np.repeat(owner[b], 4), indices=tri,
                   color=np.repeat(col, 4, axis=0))


def to_bind(model, leaves: NDArray[np.integer], local: F64) -> F64:
    """Branch-frame vectors (..., k, 4, 3) of leaf corners into the bind pose's axes."""
    fr = model.branch_frame[model.leaf_branch[np.asarray(leaves)]]
    return np.einsum("lij,...lvj->...lvi", fr, local)


def branch_tube(model, bark: geometry.BarkMesh, i: int) -> SubMesh:
    """Branch ``i``'s tube in its own frame (the node-per-branch rig): the top
    ring, which the skinned mesh binds to the continuing child, sits at the
    child's rest pose."""
    sel = np.flatnonzero(bark.branch == i)
    lo = int(sel[0])
    pos, nrm, tan = bark.rest_world(model)
    fr = model.branch_frame[i]
    p = (pos[sel] - model.branch_base[i]) @ fr
    n = nrm[sel] @ fr
    t = tan[sel] @ fr
    tri = bark.indices[(bark.indices >= lo).all(axis=1) & (bark.indices <= sel[-1]).all(axis=1)] - lo
    return SubMesh(position=p, normal=n, uv=bark.uv[sel], joint=np.full(sel.size, i, np.int64), indices=tri,
                   tangent=np.concatenate([t, np.ones((sel.size, 1))], axis=1))


def bark_pngs(size: int = 256) -> tuple[bytes, bytes]:
    """PNG bytes of the bark base colour and normal map (see :func:`treesway.geometry.bark_textures`)."""
    colour, normal = geometry.bark_textures(size)
    return png_bytes(colour), png_bytes(normal)


def leaf_png(size: int = 128) -> bytes:
    """PNG bytes of the leaf texture (see :func:`treesway.geometry.leaf_texture`)."""
    return png_bytes(geometry.leaf_texture(size))
