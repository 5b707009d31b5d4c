"""GPU vertex data built once from a :class:`~treesway.model.TreeModel`,
from the shared geometry policy (:mod:`treesway.geometry`: taper, tube sides,
closed joins, root flare, leaf shape and colour).

Bark is one tube per branch, skinned to the branch transforms: every vertex
stores a position in the local frame of one branch ("bone") and the shader
places it with that branch's animated world matrix. A tube's top ring is its
continuing child's bottom ring, skinned to the child, so the join stays closed
while both move.

Leaves carry only static per-leaf data here (size, tint, occlusion); their
transforms come from the simulation every frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from treesway import geometry

F32 = NDArray[np.float32]
U32 = NDArray[np.uint32]

BRANCH_VERTEX = "3f 3f 2f 1f 1f 3f"
"""Vertex layout: local position (m), local normal, bark coords (m), bone, occlusion, bark albedo (linear RGB)."""

LEAF_SHAPE_CODE = {"broad": 0.0, "ovate": 1.0, "needle": 2.0}
"""Leaf outline by name (``TreeParams.leaf_shape``), as the leaf shader's code."""


def tree_looks(model) -> list:
    """The :class:`treesway.trees.species.SpeciesLook` of each tree, by its ``tree_name``."""
    from treesway.trees.species import species_look

    return [species_look(name) for name in model.tree_name]


@dataclass
class BarkBuffers:
    """Bark vertex data of a model, ready to upload.

    Attributes:
        vertices: (V, 13) float32 in the :data:`BRANCH_VERTEX` layout.
        indices: (3 T,) uint32 triangle indices.
        tree_range: (n_tree, 2) int64, ``[start, stop)`` of each tree's
            triangles in ``indices`` (index units: three per triangle).
    """

    vertices: F32
    indices: U32
    tree_range: NDArray[np.int64]


def build_branch_mesh(model, bark_color: tuple[float, float, float] = (0.16, 0.115, 0.08),
                      trunk_sides: int = geometry.TRUNK_SIDES, keep: NDArray[np.bool_] | None = None,
                      min_sides: int = geometry.MIN_SIDES, occlusion: F32 | None = None) -> BarkBuffers:
    """The bark of ``model`` (:func:`treesway.geometry.bark_mesh` with
    ``trunk_sides``, ``keep`` and ``min_sides``) as :class:`BarkBuffers`; each
    tree's bark albedo is its species' (:func:`tree_looks`), else
    ``bark_color``. ``occlusion``: (n_branch,) ambient occlusion of each
    branch, default :func:`branch_occlusion`."""
    bark_rgb = np.array([lk.bark if lk.bark is not None else bark_color for lk in tree_looks(model)],
                        np.float32)[model.branch_tree]
    bark = geometry.bark_mesh(model, trunk_sides, keep=keep, min_sides=min_sides)
    occl = branch_occlusion(model) if occlusion is None else occlusion
    v = np.empty((bark.n_vertex, 13), np.float32)
    v[:, 0:3] = bark.local
    v[:, 3:6] = bark.normal
    v[:, 6] = bark.around_m
    v[:, 7] = bark.along_m
    v[:, 8] = bark.bone
    v[:, 9] = occl[bark.branch]
    v[:, 10:13] = bark_rgb[bark.branch]
    tri_tree = model.branch_tree[bark.branch[bark.indices[:, 0]]] if bark.indices.size else np.zeros(0, np.int64)
    starts = 3 * np.searchsorted(tri_tree, np.arange(model.n_tree + 1))
    return BarkBuffers(v, bark.indices.reshape(-1).astype(np.uint32), np.stack([starts[:-1], starts[1:]], 1))


def branch_occlusion(model) -> F32:
    """(n_branch,) ambient occlusion of each branch's middle in its tree's crown."""
    mid = model.branch_base + 0.5 * model.branch_length[:, None] * model.branch_frame[:, :, 1]
    return geometry.crown_occlusion(model, mid, model.branch_tree).astype(np.float32)


def leaf_instance_data(model, seed: int = 0) -> F32:
    """(n_leaf, 7) float32: length, width (m), outline code (:data:`LEAF_SHAPE_CODE`), tint rgb, occlusion."""
    out = np.zeros((model.n_leaf, 7), np.float32)
    if model.n_leaf == 0:
        return out
    looks = tree_looks(model)
    leaf_tree = model.branch_tree[model.leaf_branch]
    tint, occl = geometry.leaf_tints(model, seed)
    out[:, 0] = model.leaf_length
    out[:, 1] = model.leaf_width
    out[:, 2] = np.array([LEAF_SHAPE_CODE.get(lk.leaf_shape, 0.0) for lk in looks], np.float32)[leaf_tree]
    out[:, 3:6] = tint
    out[:, 6] = occl
    return out


def arrow_mesh(sides: int = 20) -> F32:
    """A unit arrow along +X (shaft 0..0.72, head to 1), as triangles:
    (n, 6) float32 position and normal."""
    tris: list[list[float]] = []
    ang = np.linspace(0, 2 * np.pi, sides + 1)
    rs, rh, xs = 0.045, 0.12, 0.72

    def ring(x, r, a):
        return [x, r * np.cos(a), r * np.sin(a)]

    for a0, a1 in zip(ang[:-1], ang[1:]):
        n0 = [0.0, np.cos(a0), np.sin(a0)]
        n1 = [0.0, np.cos(a1), np.sin(a1)]
        # shaft side
        for p, nn in ((ring(0, rs, a0), n0), (ring(xs, rs, a0), n0), (ring(0, rs, a1), n1),
                      (ring(0, rs, a1), n1), (ring(xs, rs, a0), n0), (ring(xs, rs, a1), n1)):
            tris.append(p + nn)
        # tail cap and head base
        for x, r, nx in ((0.0, rs, -1.0), (xs, rh, -1.0)):
            for p in (ring(x, 0, a0), ring(x, r, a1), ring(x, r, a0)):
                tris.append(p + [nx, 0.0, 0.0])
        # head cone
        k = rh / (1.0 - xs)
        c0 = [k, np.cos(a0), np.sin(a0)]
        c1 = [k, np.cos(a1), np.sin(a1)]
        tris.append(ring(xs, rh, a0) + c0)
        tris.append(ring(xs, rh, a1) + c1)
        tris.append([1.0, 0.0, 0.0] + [k, np.cos(0.5 * (a0 + a1)), np.sin(0.5 * (a0 + a1))])
    a = np.asarray(tris, np.float32)
    nrm = a[:, 3:]
    a[:, 3:] = nrm / np.linalg.norm(nrm, axis=1, keepdims=True)
    return a
