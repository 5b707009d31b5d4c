"""Measurements on a simulation run shared by ``simulate`` and ``analyze``."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

F64 = NDArray[np.float64]


def wind_axes(direction: F64) -> F64:
    """(3, 3) rows: downwind (horizontal mean-wind direction), crosswind
    (horizontal, perpendicular: up x downwind), vertical."""
    d = np.asarray(direction, np.float64).copy()
    d[1] = 0.0
    d /= np.linalg.norm(d)
    up = np.array([0.0, 1.0, 0.0])
    return np.stack([d, np.cross(up, d), up])


class TipStats:
    """Streaming RMS of tip displacement about each tip's mean, per wind axis.

    ``add(tips)`` once per frame with (n_tips, 3) world positions; memory does
    not grow with the run's length. Positions are taken relative to the first
    frame's, so the sums of squares stay small (no cancellation).
    """

    def __init__(self, direction: F64):
        self.axes = wind_axes(direction)
        self.n = 0
        self._origin: F64 | None = None
        self._sum: F64 | None = None
        self._sumsq: F64 | None = None

    def add(self, tips: F64) -> bool:
        """Add a frame's (n_tips, 3) tips; returns whether all are finite."""
        if self._origin is None:
            self._origin = np.array(tips, np.float64)
            self._sum = np.zeros_like(self._origin)
            self._sumsq = np.zeros_like(self._origin)
        assert self._sum is not None and self._sumsq is not None
        # one pass, no temporaries (a forest's half a million tips: numpy's
        # (n, 3) @ (3, 3) and its temporaries took longer than the dynamics)
        tips = np.ascontiguousarray(tips, np.float64)
        kernel = _accumulate_parallel if tips.shape[0] >= PARALLEL_ROWS else _accumulate
        bad = kernel(tips, self._origin, self.axes, self._sum, self._sumsq)
        self.n += 1
        return bad == 0

    def result(self) -> dict[str, float]:
        """``rms_downwind_m``, ``rms_crosswind_m``, ``rms_vertical_m`` and
        ``rms_total_m`` (root of the sum of the three squares). Per axis the RMS
        pools all tips and frames: ``sqrt(mean over tips and frames of (x - mean_t x)^2)``."""
        if self.n == 0 or self._sum is None or self._sumsq is None:
            raise ValueError("TipStats: no frames added")
        mean = self._sum / self.n
        var = np.maximum(self._sumsq / self.n - mean * mean, 0.0)  # per tip and axis
        ms = var.mean(axis=0)
        r = np.sqrt(ms)
        return {
            "rms_downwind_m": float(r[0]),
            "rms_crosswind_m": float(r[1]),
            "rms_vertical_m": float(r[2]),
            "rms_total_m": float(np.sqrt(ms.sum())),
        }


def tree_tops(model, tips: np.ndarray) -> np.ndarray:
    """(n_tree,) for each tree, the row of ``tips`` (branch indices, its
    terminals) whose rest tip is the highest: the tree's top."""
    tips = np.asarray(tips)
    height = model.branch_tip[tips, 1]
    tree = model.branch_tree[tips]
    order = np.lexsort((-height, tree))  # by tree, the highest first
    first = np.flatnonzero(np.r_[True, tree[order][1:] != tree[order][:-1]])
    return order[first]


class TopSway:
    """Each tree's top (its highest tip): the mean lean from its rest
    position downwind, and the RMS of its horizontal sway about its mean (the
    field report's ``top_rms_m``), streamed as :class:`TipStats`."""

    def __init__(self, rest: F64, direction: F64):
        self.axes = wind_axes(direction)
        self.rest = np.array(rest, np.float64).reshape(-1, 3)
        self.n = 0
        self._sum = np.zeros_like(self.rest)
        self._sumsq = np.zeros_like(self.rest)

    def add(self, tops: F64) -> None:
        """Add a frame's (n_tree, 3) tops."""
        d = (np.asarray(tops, np.float64) - self.rest) @ self.axes.T
        self._sum += d
        self._sumsq += d * d
        self.n += 1

    def result(self) -> dict[str, float]:
        """``top_lean_downwind_m`` (the mean over the trees of their tops'
        mean downwind displacement from rest), ``top_rms_m`` (the mean over
        the trees of their tops' horizontal RMS about the mean) and
        ``top_rms_max_m`` (the largest)."""
        if self.n == 0:
            raise ValueError("TopSway: no frames added")
        mean = self._sum / self.n
        var = np.maximum(self._sumsq / self.n - mean * mean, 0.0)
        rms = np.sqrt(var[:, 0] + var[:, 1])
        return {"top_lean_downwind_m": float(mean[:, 0].mean()), "top_rms_m": float(rms.mean()),
                "top_rms_max_m": float(rms.max())}


# no "contract" nor "reassoc": each row's arithmetic is the same in a vector
# loop and in its scalar remainder, so the sums do not depend on how the rows
# fall to threads (the parallel pass) or to the vector unit
_FLAGS = {"nsz", "arcp", "afn"}
PARALLEL_ROWS = 20_000
"""From this many tips on :class:`TipStats` accumulates on every thread
(below, waking the pool costs more than it gives)."""


@njit(cache=True, fastmath=_FLAGS, inline="always")
def _accumulate_row(tips, origin, axes, total, total_sq, i):
    """Row ``i`` of :func:`_accumulate`; 1 where a tip is not finite, else 0."""
    dx = tips[i, 0] - origin[i, 0]
    dy = tips[i, 1] - origin[i, 1]
    dz = tips[i, 2] - origin[i, 2]
    for a in range(3):
        x = dx * axes[a, 0] + dy * axes[a, 1] + dz * axes[a, 2]
        total[i, a] += x
        total_sq[i, a] += x * x
    if math.isfinite(tips[i, 0]) and math.isfinite(tips[i, 1]) and math.isfinite(tips[i, 2]):
        return 0
    return 1


@njit(cache=True, fastmath=_FLAGS)
def _accumulate(tips, origin, axes, total, total_sq):
    """``x = (tips - origin) @ axes.T`` per tip (downwind, crosswind,
    vertical); ``total += x``, ``total_sq += x * x``. Returns the number of
    tips that are not finite."""
    bad = 0
    for i in range(tips.shape[0]):
        bad += _accumulate_row(tips, origin, axes, total, total_sq, i)
    return bad


@njit(cache=True, fastmath=_FLAGS, parallel=True)
def _accumulate_parallel(tips, origin, axes, total, total_sq):
    """:func:`_accumulate` with the rows shared among the threads (the same bits)."""
    bad = 0
    for i in prange(tips.shape[0]):
        bad += _accumulate_row(tips, origin, axes, total, total_sq, i)
    return bad


def warm_up() -> None:
    """Compile (or load) the statistics kernel before anything is timed."""
    z = np.zeros((1, 3))
    _accumulate(z, z, np.eye(3), z.copy(), z.copy())
    _accumulate_parallel(z, z, np.eye(3), z.copy(), z.copy())


def axis_rms(tips: F64, direction: F64) -> dict[str, float]:
    """:class:`TipStats` over a whole recording: ``tips`` is
    (n_frames, n_tips, 3) world positions after the warm-up."""
    stats = TipStats(direction)
    for frame in np.asarray(tips, np.float64):
        stats.add(frame)
    return stats.result()
