"""Capsule queries: which branches come within reach of each other in a pose
(a uniform grid, then exact segment distances), how far apart their axes are,
which pairs overlap at rest, and the facts about a model the passes build on
(its grid cell, whether every branch starts on its parent's axis). Plain
Python around the compiled :mod:`~treesway.contacts.kernels`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from treesway.model import TreeModel

from .kernels import _closest_many, _grid_pairs

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]


def _on_axis(model: TreeModel) -> bool:
    """Whether every branch of ``model`` starts on its parent's axis (every
    generated tree's do; a tree file's may not): then a base moves no more
    than an end of its parent, and how far a tree moved can be told from its
    tips alone (roots start at a fixed point)."""
    child = model.branch_parent >= 0
    off = np.abs(model.branch_attach[child][:, (0, 2)])
    return bool(off.size == 0 or off.max() <= 1e-9 * (1.0 + float(model.branch_length.max())))


def _cell_size(base: F64, tip: F64, radius: F64, reach: float) -> float:
    """Grid cell: the 90th percentile of the capsules' largest box extent (long
    limbs then span a few cells, twigs one or two)."""
    ext = np.abs(tip - base).max(axis=1) + 2.0 * radius + reach
    return float(max(np.percentile(ext, 90), 1e-3))


def capsule_pairs(base: F64, tip: F64, radius: F64, parent: NDArray[np.integer], reach: float = 0.0) -> I64:
    """(p, 2) pairs (i < j, sorted) of branches not at a joint (neither parent
    and child nor children of one fork) whose axes are closer than
    ``r_i + r_j + reach`` m in this pose (a uniform grid, then exact
    segment distances)."""
    base = np.ascontiguousarray(base, np.float64)
    tip = np.ascontiguousarray(tip, np.float64)
    radius = np.ascontiguousarray(radius, np.float64)
    parent = np.ascontiguousarray(parent, np.int64)
    if base.shape[0] < 2:
        return np.zeros((0, 2), np.int64)
    cand = _grid_pairs(base, tip, radius, parent, float(reach), _cell_size(base, tip, radius, reach),
                       np.zeros(base.shape[0]))
    d = segment_distances(cand, base, tip)
    return cand[d < radius[cand[:, 0]] + radius[cand[:, 1]] + reach]


def segment_distances(pairs: I64, base: F64, tip: F64) -> F64:
    """(p,) distances between the axes of each pair of branches, m."""
    return closest_points(pairs, base, tip)[0]


def closest_points(pairs: I64, base: F64, tip: F64) -> tuple[F64, F64, F64, F64]:
    """Closest points of the axes of each pair ``(i, j)``: distance (p,) m,
    the vector ``c_i - c_j`` (p, 3) m, and the fractions s (along i) and t
    (along j) of the closest points, (p,) each."""
    return _closest_many(np.ascontiguousarray(pairs, np.int64).reshape(-1, 2),
                         np.ascontiguousarray(base, np.float64), np.ascontiguousarray(tip, np.float64))



def rest_overlaps(model: TreeModel, clearance: float = 0.0) -> I64:
    """(p, 2) pairs of branches (not at a joint) whose capsules overlap at
    rest, or come closer than ``clearance`` m: the pairs contact leaves out."""
    return capsule_pairs(model.branch_base, model.branch_tip, model.branch_radius, model.branch_parent, clearance)


def contact_pairs_reference(model: TreeModel, base: F64, tip: F64, reach: float) -> set[tuple[int, int]]:
    """Plain every-pair version of the broad and narrow phase (for tests on
    small trees): pairs not at a joint, not overlapping at rest, whose axes
    are closer than ``r_i + r_j + reach`` in this pose."""
    par = model.branch_parent
    r = model.branch_radius
    b0, t0 = model.branch_base, model.branch_tip
    out = set()
    n = model.n_branch
    for i in range(n):
        for j in range(i + 1, n):
            if par[j] == i or par[i] == j or (par[i] == par[j] and par[i] >= 0):
                continue
            pair = np.array([[i, j]])
            if segment_distances(pair, b0, t0)[0] < r[i] + r[j]:
                continue
            if segment_distances(pair, base, tip)[0] < r[i] + r[j] + reach:
                out.add((i, j))
    return out
