"""The wind sheen: foliage turned paler where a gust is.

Over a real canopy a gust reads as a pale patch that crosses it: the leaves
it turns over show their paler, greyer undersides. The sway of a stand seen
whole is about a pixel (docs/physics.md, "What a forest shows"), so the
sheen is what a render shows of the gusts: per frame, each terminal branch
gets

    sheen_b = clamp((|w_b| - U_ref(y_b)) / (SHEEN_SPAN * max(U_ref(y_b), SHEEN_LOW_SPEED)), 0, 1) * SHEEN_MAX

with ``w_b`` the wind at its tip (``state.wind_at``, m/s) and ``U_ref(y)``
the stand's mean wind speed at the branch's height this frame: the mean
speed over the model's terminal branches in :data:`HEIGHT_BINS` bands of
their rest tip heights (as many branches in each), interpolated linearly
between the bands' mean heights (held beyond the first and last). The
reference follows the height because the canopy's wind profile does: in
``examples/forest.toml`` in a fresh breeze the height alone explains three
quarters of the spread of the terminal branches' wind speed, so a stand-wide
mean would lighten the tall trees' tops in every frame, gust or none.
The span is a share of the reference, but never of less than
:data:`SHEEN_LOW_SPEED`: a scale-free rule would flash the same patches in
a calm's 0.3 m/s as in a fresh breeze, and light air does not turn leaves
over.
A model with fewer than ``2 * MIN_PER_BIN`` terminal branches has one band
(the stand's mean). The leaves (``shaders/leaf.glsl``) and the far trees'
cards (``shaders/card.glsl``) read their branch's value and mix their albedo
toward the underside colour by it (``sheen_albedo`` in ``common.glsl``).

Where no branch is faster than its reference (calm, a uniform wind, the
sheen off) every value is exactly 0, and the shaders then skip the mix: the
frame is bit for bit the one without the sheen.

GL-free: numpy only.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

F32 = NDArray[np.float32]

SHEEN_SPAN = 0.4
"""k: the excess over the reference speed, as a share of it, at which a
branch's sheen is full (0.4: the rms of the wind at the forest's crowns in a
fresh breeze is about a fifth of its mean, so one rms gives half)."""

SHEEN_MAX = 0.7
"""s_max: the largest share of the underside colour in a leaf's albedo (1:
the whole leaf the underside colour)."""

SHEEN_LOW_SPEED = 3.0
"""m/s: the reference below which the span is that of this speed (so
light air, and the still air low in a canopy, lighten little; the leaves'
flutter gain reaches 1 at 3.8 m/s, :class:`~treesway.leaves.LeafParams`)."""

HEIGHT_BINS = 16
"""Bands of rest tip height over which the reference speed is averaged."""

MIN_PER_BIN = 200
"""Fewest terminal branches in a band (a small tree has fewer bands)."""

ROUND_OFF = 1e-9
"""An excess below this share of the reference is round-off (the mean of
equal speeds need not be the speed to the last bit): its sheen is 0."""


class SheenReference:
    """The static part of the sheen of one model: its terminal branches, their
    height bands and the bands' mean heights, built once.

    Attributes:
        rows: (n_term,) int64 the terminal branches.
        band: (n_term,) int64 each one's band, 0 .. n_band - 1.
        band_height: (n_band,) float64 mean rest tip height of each band, m.
        height: (n_term,) float64 rest tip height of each, m.
    """

    def __init__(self, model, bins: int = HEIGHT_BINS, min_per_bin: int = MIN_PER_BIN) -> None:
        self.n_branch = int(model.n_branch)
        self.rows = np.asarray(model.terminal, np.int64)
        self.height = np.asarray(model.branch_tip[self.rows, 1], np.float64)
        n = self.rows.size
        n_band = int(max(1, min(int(bins), n // max(int(min_per_bin), 1))))
        order = np.argsort(self.height, kind="stable")
        self.band = np.empty(n, np.int64)
        self.band[order] = np.arange(n) * n_band // max(n, 1)
        count = np.bincount(self.band, minlength=n_band).astype(np.float64)
        self._count = np.maximum(count, 1.0)
        self.band_height = np.bincount(self.band, self.height, n_band) / self._count
        self.n_band = n_band
        # np.interp's weights, static: U_ref = mean[j] (1 - f) + mean[j + 1] f
        self._j = np.clip(np.searchsorted(self.band_height, self.height, side="right") - 1, 0, max(n_band - 2, 0))
        if n_band > 1:
            lo, hi = self.band_height[self._j], self.band_height[self._j + 1]
            self._f = np.clip((self.height - lo) / np.maximum(hi - lo, 1e-12), 0.0, 1.0)
        else:
            self._f = np.zeros(n)

    def reference(self, speed_term) -> NDArray[np.float64]:
        """(n_term,) U_ref at each terminal branch, m/s, from their speeds (m/s)."""
        mean = np.bincount(self.band, speed_term, self.n_band) / self._count
        if self.n_band == 1:
            return np.full(self.rows.size, mean[0])
        lo = mean[self._j]
        return lo + (mean[self._j + 1] - lo) * self._f

    def sheen(self, wind_at, out=None, span: float = SHEEN_SPAN, top: float = SHEEN_MAX,
              low: float = SHEEN_LOW_SPEED) -> F32:
        """(n_branch,) float32 sheen per branch, 0 .. ``top`` (0 on the
        branches that are not terminal), from ``wind_at`` ((n_branch, 3), m/s;
        None: calm). ``out``: a (n_branch,) float32 array to fill."""
        if out is None:
            out = np.zeros(self.n_branch, np.float32)
        else:
            out[:] = 0.0
        if wind_at is None or self.rows.size == 0:
            return out
        w = np.asarray(wind_at)[self.rows]
        speed = np.sqrt(np.einsum("ij,ij->i", w, w))
        ref = self.reference(speed)
        excess = speed - ref
        on = (ref > 0.0) & (excess > ROUND_OFF * ref)
        s = np.zeros(speed.size)
        s[on] = np.minimum(excess[on] / (span * np.maximum(ref[on], low)), 1.0) * top
        out[self.rows] = s
        return out
