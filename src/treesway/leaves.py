"""Leaf motion by 1/f^beta noise (paper §2.2, Eqs. 7-10).

Each leaf has a local frame at its petiole base: Y normal to the blade, X in
the blade plane, Z along the petiole. Three rotations, each driven by the
leaf's own noise ``N(t)`` in [-1, 1]:

- Eq. 7, horizontal swing ``theta_X = N_X(t) W_X`` about the blade normal (Y);
- Eq. 7, vertical flap ``theta_Y = N_Y(t) W_Y`` about the blade's X axis
  (``W_Y > W_X``: leaves move more vertically when wind strikes their face);
- Eqs. 8-10, petiole twist ``theta_R = N_R(t) W_R + a theta_X`` about Z (the
  spiral term couples twist to the swing).

A leaf's world transform is its terminal branch's animated transform, times
its rest placement, times ``R_Y(theta_X) R_X(theta_Y) R_Z(theta_R)``.

The amplitudes scale with the local wind: ``min(V / reference_speed,
max_gain)`` with ``V`` the wind speed at the branch tip, so a calm leaves the
leaves still and a storm shakes them harder.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from . import seeds, validate
from .dynamics.threads import tree_threads
from .model import TreeModel
from .noise import NoiseBank

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]

LEAVES_PER_THREAD = 50_000
"""Leaf transforms use one thread per this many leaves, up to all threads."""

LEAF_NOISE_TABLES = 32
"""Noise tables all leaves share (each leaf channel reads its own table at its
own random offset into 4096 samples, 410 s at the default rate): 32 float32
tables (512 kB) stay in a core's cache while a frame's leaves are computed;
256 (4 MB) did not and cost half of each leaf's time."""


@dataclass(frozen=True)
class LeafParams:
    """Leaf flutter parameters (angles in degrees).

    Attributes:
        horizontal_deg: ``W_X``, largest horizontal swing. Default 8.
        vertical_deg: ``W_Y``, largest vertical flap. Default 20.
        petiole_deg: ``W_R``, largest petiole twist from noise. Default 12.
        spiral: ``a`` in Eq. 9, twist per unit swing. Default 0.8.
        beta: spectral exponent of the leaf noise. Default 2.
        rate_hz: samples per second of the noise tables: higher is faster
            flutter. Default 10.
        reference_speed: wind speed at which the amplitudes are as given, m/s.
            Default 3.8 (the paper's wind).
        max_gain: cap of the wind scaling. Default 2.5.
    """

    horizontal_deg: float = 8.0
    vertical_deg: float = 20.0
    petiole_deg: float = 12.0
    spiral: float = 0.8
    beta: float = 2.0
    rate_hz: float = 10.0
    reference_speed: float = 3.8
    max_gain: float = 2.5

    def validated(self) -> LeafParams:
        for nm in ("horizontal_deg", "vertical_deg", "petiole_deg"):
            validate.number(nm, getattr(self, nm), min=0.0, max=90.0, unit="degrees")
        validate.number("spiral", self.spiral, min=-10.0, max=10.0)
        validate.number("leaf beta", self.beta, min=0.0, max=6.0)
        validate.positive("leaf noise rate", self.rate_hz, "Hz")
        validate.positive("reference speed", self.reference_speed, "m/s")
        validate.non_negative("max gain", self.max_gain)
        return self


class LeafMotion:
    """Per-leaf noise, built once; :meth:`matrices` gives the transforms."""

    def __init__(self, model: TreeModel, params: LeafParams | None = None, seed: int = 0):
        self.model = model
        self.params = (params or LeafParams()).validated()
        rng = seeds.rng(seed, "leaves")
        self.noise = NoiseBank(model.n_leaf, 3, self.params.beta, self.params.rate_hz, rng,
                               n_tables=LEAF_NOISE_TABLES, length=4096)
        p = self.params
        self.amplitude = np.radians([p.horizontal_deg, p.vertical_deg, p.petiole_deg])
        self._angles = np.zeros((model.n_leaf, 3))
        # what the CPU kernel reads per leaf, compact (float32 where the output's precision allows)
        self._tables32 = np.ascontiguousarray(self.noise.tables, np.float32)
        self._leaf_rot32 = np.ascontiguousarray(model.leaf_rot, np.float32)
        self._leaf_offset32 = np.ascontiguousarray(model.leaf_offset, np.float32)
        self._gain = np.ones(model.n_branch)

    def angles(self, t: float, wind_at: F64 | None = None) -> F64:
        """(n_leaf, 3) ``(theta_X, theta_Y, theta_R)`` in radians at time ``t``."""
        a = self.noise.sample(t, self.amplitude, out=self._angles)
        if wind_at is not None and self.model.n_leaf:
            speed = np.linalg.norm(wind_at[self.model.leaf_branch], axis=1)
            gain = np.minimum(speed / self.params.reference_speed, self.params.max_gain)
            a *= gain[:, None]
        a[:, 2] += self.params.spiral * a[:, 0]  # Eqs. 9-10: spiral angle
        return a

    def matrices(self, t: float, rot: F64, pos: F64, wind_at: F64 | None = None,
                 out: F32 | None = None) -> F32:
        """(n_leaf, 4, 4) float32 world transforms (column vectors, metres).
        ``rot``/``pos`` are the branches' animated rotations and bases.
        Computed on all cores (leaves in parallel; the same result for any
        thread count)."""
        m = self.model
        if out is None:
            out = np.empty((m.n_leaf, 4, 4), np.float32)
        if m.n_leaf == 0:
            return out
        p = self.params
        if wind_at is None:
            self._gain[:] = 1.0
        else:
            branch_gain(wind_at, 1.0 / p.reference_speed, p.max_gain, self._gain)
        nb = self.noise
        n_len = nb.tables.shape[1]
        # the phase t * rate reduced in float64 once; each leaf adds its offset
        phase = math.fmod(float(t) * nb.rate_hz, float(n_len))
        if phase < 0.0:
            phase += n_len
        # one thread per LEAVES_PER_THREAD leaves at most: for one tree's leaves,
        # waking the pool costs more than it gives
        with tree_threads(max(1, m.n_leaf // LEAVES_PER_THREAD), chunk=0):
            leaf_frame(self._tables32, phase, nb.index, nb.offset, self.amplitude, p.spiral, self._gain,
                       m.leaf_branch, self._leaf_offset32, self._leaf_rot32, rot, pos, out)
        return out


@njit(cache=True, fastmath=True)
def branch_gain(wind_at, inv_ref_speed, max_gain, out):
    """Each branch's flutter gain ``min(|wind| / reference_speed, max_gain)``."""
    for b in range(wind_at.shape[0]):
        w = math.sqrt(wind_at[b, 0] ** 2 + wind_at[b, 1] ** 2 + wind_at[b, 2] ** 2)
        out[b] = min(w * inv_ref_speed, max_gain)


@njit(cache=True, fastmath=True, inline="always")
def _sincos(a: float) -> tuple[float, float]:
    """sin and cos: a polynomial (error < 6e-8, below float32's) for
    |a| <= pi/2, the leaf angles' usual range; the library beyond."""
    if abs(a) <= 1.5707963267948966:
        x2 = a * a
        s = a * (1.0 + x2 * (-1.0 / 6.0 + x2 * (1.0 / 120.0 + x2 * (-1.0 / 5040.0 + x2 * (
            1.0 / 362880.0 - x2 / 39916800.0)))))
        c = 1.0 + x2 * (-0.5 + x2 * (1.0 / 24.0 + x2 * (-1.0 / 720.0 + x2 * (1.0 / 40320.0 + x2 * (
            -1.0 / 3628800.0 + x2 / 479001600.0)))))
        return s, c
    return math.sin(a), math.cos(a)


@njit(cache=True, fastmath=True, inline="always")
def _read(tables, tb, x, n_len):
    """Table ``tb`` at ``x`` samples, ``0 <= x < 2 n_len``, linear, periodic
    (no integer modulo: it costs more than the rest of the lookup)."""
    f = math.floor(x)
    w = x - f
    j0 = int(f)
    if j0 >= n_len:
        j0 -= n_len
    j1 = j0 + 1
    if j1 >= n_len:
        j1 = 0
    return tables[tb, j0] * (1.0 - w) + tables[tb, j1] * w


@njit(cache=True, fastmath=True, parallel=True)
def leaf_frame(tables, phase, index, offset, amplitude, spiral, gain, leaf_branch, leaf_offset, leaf_rot,
               rot, pos, out):
    """Angles (Eqs. 7-10, as :meth:`LeafMotion.angles`) and world transforms
    of every leaf in one pass, leaves in parallel:
    ``[rot | pos][b] @ [leaf_rot | leaf_offset] @ R_Y(tx) R_X(ty) R_Z(tr)``.
    ``tables`` (float32) are read at ``phase + offset`` samples (``phase`` the
    time's, reduced modulo the table length); ``gain`` is per branch."""
    n_len = tables.shape[1]
    for li in prange(leaf_branch.shape[0]):
        b = leaf_branch[li]
        g = gain[b]
        tx = g * amplitude[0] * _read(tables, index[li, 0], phase + offset[li, 0], n_len)
        ty = g * amplitude[1] * _read(tables, index[li, 1], phase + offset[li, 1], n_len)
        tr = g * amplitude[2] * _read(tables, index[li, 2], phase + offset[li, 2], n_len) + spiral * tx
        sx, cx = _sincos(tx)
        sy, cy = _sincos(ty)
        sr, cr = _sincos(tr)
        # F = R_Y(tx) @ R_X(ty) @ R_Z(tr), written out
        f00 = cx * cr + sx * sy * sr
        f01 = -cx * sr + sx * sy * cr
        f02 = sx * cy
        f10 = cy * sr
        f11 = cy * cr
        f12 = -sy
        f20 = -sx * cr + cx * sy * sr
        f21 = sx * sr + cx * sy * cr
        f22 = cx * cy
        # local = leaf_rot @ F (the leaf in its branch's frame)
        l00 = leaf_rot[li, 0, 0] * f00 + leaf_rot[li, 0, 1] * f10 + leaf_rot[li, 0, 2] * f20
        l01 = leaf_rot[li, 0, 0] * f01 + leaf_rot[li, 0, 1] * f11 + leaf_rot[li, 0, 2] * f21
        l02 = leaf_rot[li, 0, 0] * f02 + leaf_rot[li, 0, 1] * f12 + leaf_rot[li, 0, 2] * f22
        l10 = leaf_rot[li, 1, 0] * f00 + leaf_rot[li, 1, 1] * f10 + leaf_rot[li, 1, 2] * f20
        l11 = leaf_rot[li, 1, 0] * f01 + leaf_rot[li, 1, 1] * f11 + leaf_rot[li, 1, 2] * f21
        l12 = leaf_rot[li, 1, 0] * f02 + leaf_rot[li, 1, 1] * f12 + leaf_rot[li, 1, 2] * f22
        l20 = leaf_rot[li, 2, 0] * f00 + leaf_rot[li, 2, 1] * f10 + leaf_rot[li, 2, 2] * f20
        l21 = leaf_rot[li, 2, 0] * f01 + leaf_rot[li, 2, 1] * f11 + leaf_rot[li, 2, 2] * f21
        l22 = leaf_rot[li, 2, 0] * f02 + leaf_rot[li, 2, 1] * f12 + leaf_rot[li, 2, 2] * f22
        ox = leaf_offset[li, 0]
        oy = leaf_offset[li, 1]
        oz = leaf_offset[li, 2]
        for a in range(3):
            r0 = rot[b, a, 0]
            r1 = rot[b, a, 1]
            r2 = rot[b, a, 2]
            out[li, a, 0] = r0 * l00 + r1 * l10 + r2 * l20
            out[li, a, 1] = r0 * l01 + r1 * l11 + r2 * l21
            out[li, a, 2] = r0 * l02 + r1 * l12 + r2 * l22
            out[li, a, 3] = pos[b, a] + r0 * ox + r1 * oy + r2 * oz
        out[li, 3, 0] = 0.0
        out[li, 3, 1] = 0.0
        out[li, 3, 2] = 0.0
        out[li, 3, 3] = 1.0


def leaf_matrices_reference(model: TreeModel, angles: F64, rot: F64, pos: F64) -> F64:
    """Plain numpy version of :func:`leaf_matrices` (for tests and shader checks)."""
    def ry(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])

    def rx(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])

    def rz(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])

    out = np.zeros((model.n_leaf, 4, 4))
    for li in range(model.n_leaf):
        b = model.leaf_branch[li]
        local = model.leaf_rot[li] @ ry(angles[li, 0]) @ rx(angles[li, 1]) @ rz(angles[li, 2])
        out[li, :3, :3] = rot[b] @ local
        out[li, :3, 3] = pos[b] + rot[b] @ model.leaf_offset[li]
        out[li, 3, 3] = 1.0
    return out
