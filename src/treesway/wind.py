"""The wind field, Eqs. 20-21: ``W(x, y, z) = W1 + W2(x, y, z)``.

``W1`` is the directional wind, the same everywhere. ``W2`` is turbulence
from three periodic 2D 1/f^beta textures on three orthogonal planes::

    W2(x, y, z) = ( A(x, y),  B(y, z),  C(z, x) )

Each texture is cyclically shifted parallel to the ground (a periodic FFT
texture shifts without a seam). ``C(z, x)`` has both horizontal axes and moves
with the mean wind (frozen turbulence, Taylor's hypothesis). ``A(x, y)`` and
``B(y, z)`` have one horizontal axis each: projecting the mean wind on it
would freeze ``B`` -- the vertical gusts -- whenever the wind blows along x
(and ``A`` along z), so each moves along its axis at the full mean speed
``|W1|`` (in the direction of the wind's component on that axis). Every
component then varies in time as a point moving through the field at ``|W1|``
sees it, whatever the wind direction.

``beta`` is the exponent a point moving through the field sees (the spectrum of
a 1D cut), so each texture's 2D spectrum falls as ``|k|^-(beta+1)``;
``turbulence`` is the largest value of each component (m/s), as in the paper.
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from . import seeds, validate
from .noise import noise_1d, noise_2d

F64 = NDArray[np.float64]

# ---------------------------------------------------------------------------
# the compiled lookup of Eq. 21
# ---------------------------------------------------------------------------

# These three functions are a copy, line for line, of those in
# treesway/dynamics/kernels.py, which the aerodynamic step inlines: a jitted
# function must not call one of another file (numba's on-disk cache does not
# see edits there), and the wind stands below the dynamics. tests/test_jit_rule.py
# checks that the two copies are the same text and give the same bits.
FASTMATH = {"nsz", "arcp", "contract", "afn"}  # as kernels.FASTMATH: no reassociation
JIT: Any = dict(cache=True, fastmath=FASTMATH, error_model="numpy")
INLINE: Any = dict(JIT, inline="always")


@njit(**INLINE)
def _bilinear(tex, u: float, v: float) -> float:
    """Periodic bilinear lookup, ``u`` along axis 0 and ``v`` along axis 1, in
    texels. A power-of-two size (the default, 256) wraps the texel indices
    with a mask (any index, even from a non-finite coordinate, lands inside
    the texture); other sizes wrap the coordinates in floating point (an
    integer modulo by the texture size costs more than the whole lookup)."""
    n = tex.shape[0]
    if n & (n - 1) == 0:
        fu = math.floor(u)
        fv = math.floor(v)
        wu = u - fu
        wv = v - fv
        iu = int(fu)
        jv = int(fv)
        mask = n - 1
        i0 = iu & mask
        j0 = jv & mask
        i1 = (iu + 1) & mask
        j1 = (jv + 1) & mask
    else:
        fn = float(n)
        inv_n = 1.0 / fn
        u = u - fn * math.floor(u * inv_n)  # [0, n)
        v = v - fn * math.floor(v * inv_n)
        fu = math.floor(u)
        fv = math.floor(v)
        wu = u - fu
        wv = v - fv
        i0 = min(int(fu), n - 1)
        j0 = min(int(fv), n - 1)
        i1 = i0 + 1 if i0 < n - 1 else 0
        j1 = j0 + 1 if j0 < n - 1 else 0
    a = tex[i0, j0]
    ab = a + (tex[i0, j1] - a) * wv
    c = tex[i1, j0]
    return ab + ((c + (tex[i1, j1] - c) * wv) - ab) * wu


@njit(**INLINE)
def sample_wind(tex, mean, shift, texel: float, t: float,
                x: float, y: float, z: float) -> tuple[float, float, float]:
    """Eq. 21 at one point: (A(x, y), B(y, z), C(z, x)) + W1, textures shifted by ``shift * t``."""
    inv = 1.0 / texel
    yy = y * inv
    wx = mean[0] + _bilinear(tex[0], (x - shift[0] * t) * inv, yy)
    wy = mean[1] + _bilinear(tex[1], yy, (z - shift[1] * t) * inv)
    wz = mean[2] + _bilinear(tex[2], (z - shift[2] * t) * inv, (x - shift[3] * t) * inv)
    return wx, wy, wz


@njit(**JIT)
def sample_wind_many(tex, mean, shift, texel: float, t: float,
                     pts, out) -> None:
    for i in range(pts.shape[0]):
        wx, wy, wz = sample_wind(tex, mean, shift, texel, t, pts[i, 0], pts[i, 1], pts[i, 2])
        out[i, 0] = wx
        out[i, 1] = wy
        out[i, 2] = wz


@njit(**INLINE)
def _trilinear3(box, u: float, v: float, w: float) -> tuple[float, float, float]:
    """Periodic trilinear lookup of the three components of ``box`` (nu, nv,
    nw, 3: a cell's three components side by side, so that a lookup reads 4
    cache lines, not 12), every size a power of two (the indices wrap with a
    mask), at ``(u, v, w)`` in cells."""
    fu = math.floor(u)
    fv = math.floor(v)
    fw = math.floor(w)
    au = u - fu
    av = v - fv
    aw = w - fw
    mu = box.shape[0] - 1
    mv = box.shape[1] - 1
    mw = box.shape[2] - 1
    i0 = int(fu) & mu
    j0 = int(fv) & mv
    k0 = int(fw) & mw
    i1 = (i0 + 1) & mu
    j1 = (j0 + 1) & mv
    k1 = (k0 + 1) & mw
    r0 = 0.0
    r1 = 0.0
    r2 = 0.0
    for c in range(3):
        x00 = box[i0, j0, k0, c] + (box[i0, j0, k1, c] - box[i0, j0, k0, c]) * aw
        x01 = box[i0, j1, k0, c] + (box[i0, j1, k1, c] - box[i0, j1, k0, c]) * aw
        x10 = box[i1, j0, k0, c] + (box[i1, j0, k1, c] - box[i1, j0, k0, c]) * aw
        x11 = box[i1, j1, k0, c] + (box[i1, j1, k1, c] - box[i1, j1, k0, c]) * aw
        x0 = x00 + (x01 - x00) * av
        x1 = x10 + (x11 - x10) * av
        r = x0 + (x1 - x0) * au
        if c == 0:
            r0 = r
        elif c == 1:
            r1 = r
        else:
            r2 = r
    return r0, r1, r2


@njit(**INLINE)
def atmos_time(offsets, atm, t: float) -> tuple[float, float, int, int]:
    """What the atmospheric wind (:func:`sample_atmos`) owes to the time
    alone, made once for every point sampled at ``t``: the cross-fade's two
    weights (energy-preserving, smoothstep in phase) and the two offsets'
    rows (segment k and k + 1 of ``tau`` seconds)."""
    s = t * atm[6]
    fk = math.floor(s)
    f = s - fk
    g = f * f * (3.0 - 2.0 * f)
    wa = math.cos(0.5 * math.pi * g)
    wb = math.sin(0.5 * math.pi * g)
    mo = offsets.shape[0] - 1
    k0 = int(fk) & mo
    k1 = (k0 + 1) & mo
    return wa, wb, k0, k1


@njit(**INLINE)
def sample_atmos_at(box, offsets, gust, atm, t: float, timed, x: float, y: float,
                    z: float) -> tuple[float, float, float]:
    """:func:`sample_atmos` at one point, the time's part ``timed`` made
    (:func:`atmos_time` of the same ``t``)."""
    dx = atm[0]
    dz = atm[1]
    along = x * dx + z * dz
    cross = z * dx - x * dz
    # the directional wind where the gust envelope is now: it travels at U_c
    tg = t - along * atm[19]
    mg = gust.shape[1] - 1  # the series' length, a power of two: the index wraps with a mask
    gx = tg * atm[18]
    fg = math.floor(gx)
    wg = gx - fg
    i0 = int(fg) & mg
    i1 = (i0 + 1) & mg
    g0 = gust[0, i0] + (gust[0, i1] - gust[0, i0]) * wg
    g1 = gust[1, i0] + (gust[1, i1] - gust[1, i0]) * wg
    speed = max(atm[12] * (1.0 + atm[13] * g0), 0.0)
    if tg >= atm[17]:
        speed += atm[16]
    if atm[14] == 0.0:  # a steady direction: its cosine and sine, made once (math.cos, math.sin: the same bits)
        ca = atm[21]
        sa = atm[23]
    else:
        ang = atm[15] + atm[14] * g1
        ca = math.cos(ang)
        sa = math.sin(ang)
    # the height profile: exponential in the canopy, log law above
    h = atm[7]
    zz = max(y, 0.0)
    if zz >= h:
        prof = math.log((zz - atm[9]) / atm[10]) * atm[11]
        turb = 1.0
    else:
        e = zz / h - 1.0
        prof = atm[22] * math.exp(atm[8] * e)
        turb = math.exp(atm[20] * e)
    # turbulence: the box moves with U_c; cross-faded between the offsets of segments k and k + 1
    wa, wb, k0, k1 = timed
    u = (along - atm[5] * t) * atm[2]
    v = cross * atm[3]
    w = y * atm[4]
    a0, a1, a2 = _trilinear3(box, u + offsets[k0, 0], v + offsets[k0, 1], w + offsets[k0, 2])
    b0, b1, b2 = _trilinear3(box, u + offsets[k1, 0], v + offsets[k1, 1], w + offsets[k1, 2])
    tu = (wa * a0 + wb * b0) * turb
    tv = (wa * a1 + wb * b1) * turb
    tw = (wa * a2 + wb * b2) * turb
    m = prof * speed
    return (m * ca + tu * dx - tv * dz, tw, m * sa + tu * dz + tv * dx)


@njit(**INLINE)
def sample_atmos(box, offsets, gust, atm, t: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """The atmospheric wind at one point (docs/physics.md, "The atmospheric
    wind"): the travelling directional wind ``W1(t - x.d / U_c)`` times the
    height profile, plus the turbulence of a periodic 3-D box (components
    along the wind, across it and up) frozen into the flow at ``U_c`` and
    cross-faded between two random offsets every ``tau`` seconds. ``atm``
    holds the scalars (see ``wind.ATM_*``). Many points at one time:
    :func:`atmos_time` once, then :func:`sample_atmos_at` (the same bits)."""
    return sample_atmos_at(box, offsets, gust, atm, t, atmos_time(offsets, atm, t), x, y, z)


@njit(**JIT)
def sample_atmos_many(box, offsets, gust, atm, t: float, pts, out) -> None:
    tw = atmos_time(offsets, atm, t)
    for i in range(pts.shape[0]):
        wx, wy, wz = sample_atmos_at(box, offsets, gust, atm, t, tw, pts[i, 0], pts[i, 1], pts[i, 2])
        out[i, 0] = wx
        out[i, 1] = wy
        out[i, 2] = wz


@dataclass(frozen=True)
class WindParams:
    """Wind parameters (SI units).

    Attributes:
        speed: ``|W1|``, speed of the directional wind, m/s. Default 3.8 (the
            paper; Beaufort 3).
        direction_deg: horizontal direction the wind blows *toward*, degrees;
            0 is +X, 90 is +Z. Default 0.
        turbulence: largest value of each turbulence component, m/s.
            Default 2.2 (the paper).
        beta: spectral exponent of the turbulence along a line. Default 3 (the
            paper; real wind is about 5/3, see ``realistic()``).
        texture_size: texels per side of each 2D texture. Default 256.
        spatial_scale_m: size of one texel, m. Default 0.5, so a texture
            repeats every 128 m (34 s at 3.8 m/s).
        component_scale: multipliers of the (x, y, z) turbulence components.
            Default (1, 1, 1).
        gust: largest relative change of the directional wind's speed over
            time, 0-1 (the paper's future work: a fluctuating ``W1``). Default 0.
        gust_direction_deg: largest swing of the directional wind's direction
            over time, degrees, 0-90. Default 0.
        step_gust_mps: a step gust: from ``step_gust_time_s`` on, ``W1`` is
            this much stronger along the wind direction, m/s, -100..100.
            Default 0 (none). The analysis uses it to test load propagation.
        step_gust_time_s: when the step gust starts, s of simulated time.
            Default 0.
        seed: seed of the textures. Default 0.
        model: ``"paper"`` (Eqs. 20-21: the fields above) or ``"atmospheric"``
            (a 3-D Mann turbulence box, a height profile and gusts that
            travel with the wind; docs/physics.md, "The atmospheric wind").
            Default ``"paper"``; the named winds and scene files default to
            ``"atmospheric"``. The fields below are the atmospheric model's
            (the paper model ignores them; the atmospheric model ignores
            ``turbulence``, ``beta``, ``texture_size``, ``spatial_scale_m``
            and ``component_scale``).
        canopy_height_m: canopy height ``h``, m, 0.5-200: the height profile's
            knee and the turbulence length scale. Default None: the Scene fills
            in its trees' mean height (a bare WindField takes 10 m).
        reference_height_m: height at which the mean speed is ``speed``, m,
            0.5-1000. Default None: the canopy top (10 m is the Beaufort
            scale's height).
        intensity: turbulence intensity ``sigma_u / speed``, 0-2. Default None:
            :func:`named_wind_intensity` of ``speed`` (IEC 61400-1 NTM).
        length_scale_m: Mann's length scale ``L``, m, 0.1-1000. Default None:
            IEC 61400-1 ``0.8 Lambda``, ``Lambda = 0.7 min(h, 60 m)``.
        shear_gamma: Mann's eddy-lifetime (shear) parameter, 0-10. Default
            3.9 (IEC 61400-1).
        box_cells: cells of the periodic box along the wind, across it and up,
            each a power of two, 4-4096. Default (1024, 128, 32): with the
            default cells, 600 m along, 32 h across and 8 h up (320 x 80 m at
            h = 10 m, 4.2 M cells, 50 MB).
        box_resolved_hz: the along-wind cell is ``U_c / (8 f)`` (8 cells per
            wavelength at this frequency), Hz, 0.05-20. Default 2, so the box
            repeats along the wind every ``cells / (8 f)`` = 64 s of travel.
        box_cell_m: the crosswind and vertical cell, m, 0.05-100. Default
            None: ``h / 4`` (the box's spectra are corrected for its grid and
            its lookup, so a coarser cell and a wider box beat a finer cell:
            docs/physics.md, "The atmospheric wind").
        evolve_s: the turbulence cross-fades to a new random offset in the box
            every this many seconds, 0.5-3600. Default None: half the time the
            flow takes to cross the box (32 s with the defaults).

    Gusts follow 1/f^2 noise sampled at 2 samples/s (so ``W1`` changes over
    seconds, not milliseconds), one series for the speed and one for the
    direction; the turbulence pattern keeps moving at the base speed.
    """

    speed: float = 3.8
    direction_deg: float = 0.0
    turbulence: float = 2.2
    beta: float = 3.0
    texture_size: int = 256
    spatial_scale_m: float = 0.5
    component_scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    gust: float = 0.0
    gust_direction_deg: float = 0.0
    step_gust_mps: float = 0.0
    step_gust_time_s: float = 0.0
    seed: int = 0
    model: str = "paper"
    canopy_height_m: float | None = None
    reference_height_m: float | None = None
    intensity: float | None = None
    length_scale_m: float | None = None
    shear_gamma: float = 3.9
    box_cells: tuple[int, int, int] = (1024, 128, 32)
    box_resolved_hz: float = 2.0
    box_cell_m: float | None = None
    evolve_s: float | None = None

    def validated(self) -> WindParams:
        validate.number("speed", self.speed, min=0.0, max=100.0, unit="m/s")
        validate.number("direction_deg", self.direction_deg, unit="degrees")
        validate.number("turbulence", self.turbulence, min=0.0, max=100.0, unit="m/s")
        validate.number("beta", self.beta, min=0.0, max=6.0)
        validate.integer("texture_size", self.texture_size, min=8, max=4096)
        validate.positive("spatial_scale_m", self.spatial_scale_m, "m")
        if not isinstance(self.component_scale, (tuple, list, np.ndarray)) or len(self.component_scale) != 3:
            raise validate.ParameterError(
                f"component_scale: got {self.component_scale!r}, expected three numbers (x, y, z)"
            )
        for c in self.component_scale:
            validate.non_negative("component_scale", c)
        validate.number("gust", self.gust, min=0.0, max=1.0)
        validate.number("gust_direction_deg", self.gust_direction_deg, min=0.0, max=90.0, unit="degrees")
        validate.number("step_gust_mps", self.step_gust_mps, min=-100.0, max=100.0, unit="m/s")
        validate.non_negative("step_gust_time_s", self.step_gust_time_s, "s")
        validate.integer("seed", self.seed, min=0, max=validate.MAX_SEED)
        validate.choice("model", self.model, WIND_MODELS)
        if self.canopy_height_m is not None:
            validate.number("canopy_height_m", self.canopy_height_m, min=0.5, max=200.0, unit="m")
        if self.reference_height_m is not None:
            validate.number("reference_height_m", self.reference_height_m, min=0.5, max=1000.0, unit="m")
        if self.intensity is not None:
            validate.number("intensity", self.intensity, min=0.0, max=2.0)
        if self.length_scale_m is not None:
            validate.number("length_scale_m", self.length_scale_m, min=0.1, max=1000.0, unit="m")
        validate.number("shear_gamma", self.shear_gamma, min=0.0, max=10.0)
        if not (isinstance(self.box_cells, (tuple, list)) and len(self.box_cells) == 3):
            raise validate.ParameterError(f"box_cells: got {self.box_cells!r}, expected three powers of two "
                                          "(along the wind, across it, up)")
        for c in self.box_cells:
            n = validate.integer("box_cells", c, min=4, max=4096)
            if n & (n - 1):
                raise validate.ParameterError(f"box_cells: got {n}, expected a power of two, 4-4096")
        validate.number("box_resolved_hz", self.box_resolved_hz, min=0.05, max=20.0, unit="Hz")
        if self.box_cell_m is not None:
            validate.number("box_cell_m", self.box_cell_m, min=0.05, max=100.0, unit="m")
        if self.evolve_s is not None:
            validate.number("evolve_s", self.evolve_s, min=0.5, max=3600.0, unit="s")
        if self.model == "atmospheric":
            need = box_build_bytes(self.box_cells)
            if need > MAX_BOX_BYTES:
                raise validate.ParameterError(
                    f"box_cells: {tuple(int(c) for c in self.box_cells)} would take about {need / 2**30:.1f} GiB "
                    f"to build (at most {MAX_BOX_BYTES / 2**30:.0f} GiB); use fewer cells")
        return self

    @property
    def direction(self) -> F64:
        """Unit horizontal vector the wind blows toward."""
        a = np.radians(self.direction_deg)
        return np.array([np.cos(a), 0.0, np.sin(a)])

    @staticmethod
    def realistic(speed: float = 3.8, direction_deg: float = 0.0, seed: int = 0,
                  intensity: float = 0.25) -> WindParams:
        """Kolmogorov-like wind: beta = 5/3, turbulence intensity ``intensity``
        (sigma_u / U, default 0.25) and the
        IEC 61400-1 component ratios sigma_v = 0.8 sigma_u (crosswind),
        sigma_w = 0.5 sigma_u (vertical).

        The textures carry world x, y, z components, so the downwind and
        crosswind variances are projected on x and z for the given direction.
        Independent x and z components cannot hold the crosswind/downwind ratio
        exactly for an oblique wind: it is 0.8 along an axis and drifts toward
        1 in between (about 0.95 at 30 degrees).
        ``turbulence`` is a *largest* value: a 256^2 texture of beta = 5/3
        noise peaks at about 3.7 standard deviations (measured: 3.4-4.1 over
        seeds), so ``turbulence = 3.7 sigma_u``."""
        a = np.radians(direction_deg)
        c2, s2 = np.cos(a) ** 2, np.sin(a) ** 2
        scale = (float(np.sqrt(c2 + 0.64 * s2)), 0.5, float(np.sqrt(s2 + 0.64 * c2)))
        validate.number("turbulence intensity", intensity, min=0.0, max=2.0)
        return WindParams(speed=speed, direction_deg=direction_deg, turbulence=3.7 * intensity * speed,
                          beta=5.0 / 3.0, component_scale=scale, seed=seed)


WIND_MODELS = ("paper", "atmospheric")
"""The wind models: the paper's Eqs. 20-21, and the atmospheric wind."""

MAX_BOX_BYTES = 2 * 2**30
"""The largest memory the build of an atmospheric box may take, bytes."""


def box_build_bytes(cells: tuple[int, int, int]) -> int:
    """About the peak memory of building a box of ``cells``, bytes: measured
    (tracemalloc, 1024 x 128 x 32: 151 MiB, 38 bytes a cell; 1024 x 256 x 64:
    29) at 40 bytes a cell at most; the box kept takes 12 bytes a cell (3
    float32 components)."""
    return 40 * int(np.prod(np.asarray(cells, np.int64)))


NAMED_WINDS: dict[str, float] = {
    # Beaufort force name: mean speed, m/s at 10 m (the middle of the force's band; WMO)
    "calm": 0.3,            # force 0, < 0.5 m/s
    "light air": 1.0,       # force 1, 0.5-1.5
    "light breeze": 2.4,    # force 2, 1.6-3.3
    "gentle breeze": 4.4,   # force 3, 3.4-5.4
    "moderate breeze": 6.7,  # force 4, 5.5-7.9
    "fresh breeze": 9.35,   # force 5, 8.0-10.7
    "strong breeze": 12.3,  # force 6, 10.8-13.8
    "near gale": 15.5,      # force 7, 13.9-17.1
    "gale": 18.95,          # force 8, 17.2-20.7
    "strong gale": 22.6,    # force 9, 20.8-24.4
    "storm": 26.45,         # force 10, 24.5-28.4
}
"""Named winds of the Beaufort scale and their mean speeds (WMO), m/s."""

NAMED_WIND_I_REF = 0.16
"""Reference turbulence intensity of the named winds: IEC 61400-1 (ed. 3)
class A, the turbulent end of its normal turbulence model."""

NAMED_WIND_MAX_INTENSITY = 0.35
"""Cap of the named winds' turbulence intensity (the normal turbulence model
grows without bound as U -> 0; over rough ground and forest edges measured
intensities reach about 0.3-0.4)."""


def turbulence_used(params: WindParams) -> tuple[float, float | None, float | None]:
    """The turbulence a wind blows with, as a run reports it: (``turbulence``
    m/s, ``beta``, ``intensity``). The paper model: its own turbulence and
    beta, no intensity. The atmospheric model: its intensity (given, else
    :func:`named_wind_intensity` of the speed), as the turbulence that reads
    as that intensity (``TURBULENCE_PER_SIGMA x intensity x speed``, what
    ``--turbulence`` takes), and no beta (Mann's spectrum): not the
    paper-model ``turbulence`` field, which it does not use."""
    if params.model != "atmospheric":
        return float(params.turbulence), float(params.beta), None
    intensity = float(params.intensity if params.intensity is not None else named_wind_intensity(params.speed))
    return TURBULENCE_PER_SIGMA * intensity * float(params.speed), None, intensity


def named_wind_intensity(speed: float) -> float:
    """Turbulence intensity sigma_u / U of a named wind: the IEC 61400-1 normal
    turbulence model ``I = I_ref (0.75 + 5.6 / U)`` (U in m/s), capped at
    :data:`NAMED_WIND_MAX_INTENSITY`."""
    return float(min(NAMED_WIND_I_REF * (0.75 + 5.6 / max(speed, 1e-6)), NAMED_WIND_MAX_INTENSITY))


def wind_names() -> tuple[str, ...]:
    return tuple(NAMED_WINDS)


def named_wind(name: str, direction_deg: float = 0.0, seed: int = 0, model: str = "atmospheric", *,
               arg: str = "name") -> WindParams:
    """The wind of a Beaufort force by name (``"fresh breeze"``; ``fresh-breeze``
    and ``fresh_breeze`` work too): the force's mean speed (m/s at 10 m, about
    crown height of a 10 m tree), turbulence intensity from
    :func:`named_wind_intensity`, Kolmogorov's beta = 5/3 and the IEC component
    ratios (:meth:`WindParams.realistic`), in the wind model ``model``
    (default ``"atmospheric"``; ``"paper"``: Eqs. 20-21). An unknown name is a
    ParameterError that names the argument as ``arg``."""
    validate.choice("wind model", model, WIND_MODELS)
    key = validate.name_key(name)
    if key not in NAMED_WINDS:
        hint = validate.close_hint(key, [n.replace(" ", "-") for n in NAMED_WINDS])
        raise validate.ParameterError(f"{arg}: got {name!r}{hint}, expected one of "
                                      f"{', '.join(n.replace(' ', '-') for n in NAMED_WINDS)} "
                                      "(spaces or underscores for the hyphens work too)")
    speed = NAMED_WINDS[key]
    return replace(WindParams.realistic(speed=speed, direction_deg=direction_deg, seed=seed,
                                        intensity=named_wind_intensity(speed)), model=model)


TURBULENCE_PER_SIGMA = 3.7
"""``turbulence`` (the paper model's largest value per component, m/s) over
``sigma_u``: the convention of :meth:`WindParams.realistic`, which the
atmospheric model reads back when a ``turbulence`` is given."""


def with_given(params: WindParams, given: dict[str, str]) -> WindParams:
    """``params`` with fields that a user gave explicitly (``given``: field ->
    the name to report, such as ``"--beta"`` or ``"[wind] beta"``) made to
    mean something in its wind model, else a ParameterError naming them:
    the atmospheric model has no ``beta`` (its spectrum is Mann's) and reads
    a ``turbulence`` as the intensity ``turbulence / (3.7 speed)``
    (:data:`TURBULENCE_PER_SIGMA`); the paper model has no height profile,
    so no ``canopy_height_m`` or ``reference_height_m``, and no ``intensity``."""
    if params.model == "atmospheric":
        if "beta" in given:
            raise validate.ParameterError(f"{given['beta']}: the atmospheric wind has no spectral exponent (its "
                                          "turbulence has Mann's spectrum); it applies to the paper wind model "
                                          "(--wind-model paper, [wind] model = \"paper\")")
        if "turbulence" in given:
            if "intensity" in given:
                raise validate.ParameterError(f"{given['turbulence']} and {given['intensity']}: give one of them "
                                              "(the atmospheric wind's turbulence is its intensity)")
            if params.speed <= 0.0:
                if params.turbulence > 0.0:
                    raise validate.ParameterError(f"{given['turbulence']}: got {params.turbulence:g} m/s in a wind "
                                                  "of 0 m/s; the atmospheric wind's turbulence is an intensity of "
                                                  "its speed")
                return replace(params, intensity=0.0)
            intensity = params.turbulence / (TURBULENCE_PER_SIGMA * params.speed)
            if intensity > 2.0:
                raise validate.ParameterError(
                    f"{given['turbulence']}: got {params.turbulence:g} m/s at {params.speed:g} m/s, an intensity "
                    f"sigma_u / U of {intensity:.3g}; expected at most {2.0 * TURBULENCE_PER_SIGMA * params.speed:g} "
                    "m/s (intensity 2)")
            return replace(params, intensity=intensity)
    else:
        for key in ("canopy_height_m", "reference_height_m", "intensity"):
            if key in given:
                raise validate.ParameterError(f"{given[key]}: the paper wind model has no height profile or "
                                              "turbulence intensity; it applies to the atmospheric wind "
                                              "(--wind-model atmospheric, a named --wind)")
    return params


# ---------------------------------------------------------------------------
# the atmospheric model: a Mann (1994) box, the canopy profile
# ---------------------------------------------------------------------------

CANOPY_ATTENUATION = 2.5
"""``a`` of the in-canopy profile ``U(z) = U_h exp(a (z / h - 1))`` (Cionco
1965; Finnigan 2000 gives 2-3 for most canopies)."""

CANOPY_TURBULENCE_ATTENUATION = 1.0
"""The same exponent for the turbulence inside the canopy: ``sigma`` falls
more slowly than the mean (Finnigan 2000: ``sigma_u / u*`` from about 2 at
the top to about 1 at 0.3 h), so the intensity grows toward the ground."""

DISPLACEMENT = 0.7
"""Zero-plane displacement of the log law above the canopy, ``d = 0.7 h``."""

ROUGHNESS = 0.1
"""Roughness length above the canopy, ``z0 = 0.1 h``."""

SIGMA_RATIOS = (1.0, 0.8, 0.5)
"""sigma_v / sigma_u and sigma_w / sigma_u: IEC 61400-1."""

DEFAULT_CANOPY_M = 10.0
"""The canopy height of a WindField built without one (the Scene gives its trees')."""

N_OFFSETS = 4096
"""Cross-fade segments before the offsets repeat (4096 x 32 s = 36 h with the defaults)."""

# indices into WindField.atm (the compiled lookup's scalars)
ATM_SIZE = 24


def log_profile_shape(z: F64 | float, h: float) -> F64:
    """Unnormalised profile ``S(z)``: ``ln((z - d) / z0)`` above the canopy,
    ``ln((h - d) / z0) exp(a (z / h - 1))`` inside (continuous at ``h``)."""
    z = np.maximum(np.asarray(z, np.float64), 0.0)
    d, z0 = DISPLACEMENT * h, ROUGHNESS * h
    top = np.log((h - d) / z0)
    with np.errstate(invalid="ignore", divide="ignore"):
        above = np.log(np.maximum(z - d, 1e-300) / z0)
    out: F64 = np.where(z >= h, above, top * np.exp(CANOPY_ATTENUATION * (z / h - 1.0)))
    return out


def mann_length_scale(h: float) -> float:
    """IEC 61400-1 (ed. 3, Annex C): ``L = 0.8 Lambda_1``, ``Lambda_1 = 0.7 min(z, 60 m)``, z = the canopy height."""
    return 0.8 * 0.7 * min(h, 60.0)


def _beta_table(gamma: float) -> tuple[F64, F64]:
    """Mann's eddy lifetime ``beta(kL)`` tabulated on log10(kL) in -3..4 (2049
    points; linear in log kL between them, relative error < 1e-5): 2F1 at
    every wavenumber took most of a build."""
    from scipy.special import hyp2f1

    tab = np.linspace(-3.0, 4.0, 2049)
    kt = 10.0 ** tab
    bt = gamma * kt ** (-2.0 / 3.0) / np.sqrt(hyp2f1(1.0 / 3.0, 17.0 / 6.0, 4.0 / 3.0, -kt ** -2.0))
    return tab, bt


def _mann_rows(k1: F64, k2: F64, k3: F64, length_m: float, tab: tuple[F64, F64]) -> tuple[F64, ...]:
    """The matrix ``C(k)`` of Mann (1998, Eqs. 46-47) at broadcast wavenumbers,
    rad/m, as the eight non-zero entries ``(u_a, u_b, u_c, v_a, v_b, v_c, w_a,
    w_b)``: component u is ``u_a n_a + u_b n_b + u_c n_c`` of the three noises,
    up to one constant (zero at k = 0)."""
    ksq = k1 * k1 + k2 * k2 + k3 * k3
    ksq0 = ksq == 0
    with np.errstate(divide="ignore", invalid="ignore"):
        beta = np.interp(np.log10(np.maximum(np.sqrt(ksq) * length_m, 1e-3)), tab[0], tab[1])
        k30 = k3 + beta * k1
        k0sq = k1 * k1 + k2 * k2 + k30 * k30
        kh2 = k1 * k1 + k2 * k2
        c1 = beta * k1 * k1 * (k0sq - 2 * k30 * k30 + beta * k1 * k30) / (ksq * kh2)
        c2 = k2 * k0sq / kh2 ** 1.5 * np.arctan2(beta * k1 * np.sqrt(kh2), k0sq - k30 * k1 * beta)
        kr = np.where(k1 == 0, 0.0, k2 / np.where(k1 == 0, 1.0, k1))
        zeta1 = np.where(k1 == 0, -beta, c1 - kr * c2)
        zeta2 = np.where(k1 == 0, 0.0, kr * c1 + c2)
        del c1, c2, kr, beta
        kl0 = np.sqrt(k0sq) * length_m
        energy = length_m ** (5.0 / 3.0) * kl0 ** 4 / (1.0 + kl0 * kl0) ** (17.0 / 6.0)
        amp = np.where(ksq0, 0.0, np.sqrt(energy / (4 * np.pi)) / k0sq)
        kk = np.where(ksq0, 0.0, k0sq / np.where(ksq0, 1.0, ksq))
    return (amp * (k2 * zeta1), amp * (k30 - k1 * zeta1), -amp * k2,
            amp * (k2 * zeta2 - k30), -amp * (k1 * zeta2), amp * k1,
            amp * kk * k2, -amp * kk * k1)


def _power(rows: tuple[F64, ...]) -> list[F64]:
    """Each component's power ``|C_c(k)|^2`` (unit noise) from :func:`_mann_rows`."""
    return [rows[0] ** 2 + rows[1] ** 2 + rows[2] ** 2, rows[3] ** 2 + rows[4] ** 2 + rows[5] ** 2,
            rows[6] ** 2 + rows[7] ** 2]


@functools.lru_cache(maxsize=16)
def _mann_1d_table(length_m: float, gamma: float) -> tuple[F64, F64]:
    """Mann's continuous 1-D spectra along the wind, ``F_c(k1) = int int
    Phi_cc dk2 dk3`` (3, 97), on log10(k1 L) in -4..4, in the units of
    :func:`_mann_rows`'s power (the tensor integrated on a sinh-spaced grid,
    Phi even in k2)."""
    tab = _beta_table(gamma)
    s = np.linspace(-16.0, 16.0, 241)
    g = 1e-3 * np.sinh(s) / length_m
    wg = 1e-3 * np.cosh(s) / length_m * (s[1] - s[0])
    half = s >= 0
    k2 = g[half][:, None]
    w2 = np.where(s[half] == 0, 1.0, 2.0) * wg[half]
    k3 = g[None, :]
    w = w2[:, None] * wg[None, :]
    x = np.linspace(-4.0, 4.0, 97)
    out = np.empty((3, len(x)))
    for i, kl in enumerate(x):
        p = _power(_mann_rows(np.asarray(10.0 ** kl / length_m), k2, k3, length_m, tab))
        for c in range(3):
            out[c, i] = float((p[c] * w).sum())
    return x, out


def mann_box(cells: tuple[int, int, int], cell_m: tuple[float, float, float], length_m: float, gamma: float,
             rng: np.random.Generator, *, match_1d: bool = True,
             lookup_gain: bool = True) -> NDArray[np.float32]:
    """A periodic box of Mann (1994) sheared turbulence, (3, n1, n2, n3)
    float32: components along axis 1 (the wind), 2 (across) and 3 (up),
    each scaled so that what the trilinear lookup of a point moving along
    axis 1 samples has unit variance.

    Synthesis (Mann 1998, Eqs. 46-47): white Gaussian noise in each component
    -> FFT -> multiplied by ``i C(k)``, ``C`` the square root of the sheared
    von Karman tensor (eddy lifetime ``beta = gamma (kL)^(-2/3) /
    sqrt(2F1(1/3, 17/6; 4/3; -(kL)^-2))``) -> inverse FFT. Two corrections
    make the wind a point samples carry Mann's 1-D spectra rather than the
    box grid's:

    - ``match_1d``: each component's modes at along-wind wavenumber ``k1``
      are scaled by ``sqrt(F_c(k1) / F_box_c(k1))``, Mann's continuous 1-D
      spectrum over the tensor summed on the box's (k2, k3) grid: a box a few
      length scales across sums the tensor coarsely at low ``k1`` (too little
      v, too much w) and its crosswind and vertical cells cut off part of it at
      high ``k1``.
    - ``lookup_gain``: each mode is divided by the mean gain of the trilinear
      lookup, ``sinc^2(k1 d1 / 2 pi)`` along the wind (a point moving through
      the box) and ``sqrt((2 + cos k d) / 3)`` across and up (a fixed point,
      averaged over where it falls between nodes): linear interpolation
      averages neighbouring lines, which no longer correlate near the grid's
      Nyquist wavenumber.

    Memory: about 30 bytes a cell at the peak (complex64 noise and spectra,
    the coefficients a slab of k1 at a time), 12 bytes a cell kept."""
    import scipy.fft as sfft

    n1, n2, n3 = (int(c) for c in cells)
    d1, d2, d3 = (float(c) for c in cell_m)
    tab = _beta_table(gamma)
    k1a = 2 * np.pi * np.fft.fftfreq(n1, d1)
    k2 = (2 * np.pi * np.fft.fftfreq(n2, d2))[None, :, None]
    k3 = (2 * np.pi * np.fft.rfftfreq(n3, d3))[None, None, :]
    # white noise, one component at a time (float32 -> complex64 half spectrum)
    noise = []
    for _ in range(3):
        x = rng.standard_normal((n1, n2, n3), dtype=np.float32)
        noise.append(sfft.rfftn(x, workers=-1))
        del x
    m3 = k3.shape[2]
    # rfft along the last axis: the planes 0 < k3 < Nyquist stand for two modes each
    w3 = np.full(m3, 2.0)
    w3[0] = 1.0
    if n3 % 2 == 0:
        w3[-1] = 1.0
    spec = [np.empty((n1, n2, m3), np.complex64) for _ in range(3)]
    row_power = np.zeros((3, n1))  # the tensor's power in each k1 row, summed over (k2, k3)
    row_real = np.zeros((3, n1))  # this noise's power in each row (its expectation: n1 n2 n3 row_power)
    slab = max(1, (1 << 18) // max(n2 * m3, 1))
    for i0 in range(0, n1, slab):
        sl = slice(i0, min(i0 + slab, n1))
        k1 = k1a[sl][:, None, None]
        rows = _mann_rows(k1, k2, k3, length_m, tab)
        for c, pc in enumerate(_power(rows)):
            row_power[c, sl] = (pc * w3).sum(axis=(1, 2))
        na, nb, nc = (x[sl] for x in noise)
        # the velocity is i C(k) n(k): C is real and odd in k, so C n alone is
        # anti-Hermitian and irfftn keeps only its Hermitian part -- the whole
        # k3 = 0 plane (most of u's energy at low k1) came out zero
        spec[0][sl] = 1j * (rows[0] * na + rows[1] * nb + rows[2] * nc)
        spec[1][sl] = 1j * (rows[3] * na + rows[4] * nb + rows[5] * nc)
        spec[2][sl] = 1j * (rows[6] * na + rows[7] * nb)
        for c in range(3):
            row_real[c, sl] = (np.abs(spec[c][sl]) ** 2 * w3).sum(axis=(1, 2), dtype=np.float64)
        del rows, na, nb, nc
    del noise
    ka = np.abs(k1a)
    gain1 = (np.sinc(ka * d1 / (2 * np.pi)) ** 2).astype(np.float32)[:, None, None]
    gain23 = np.sqrt((2.0 + np.cos(k2 * d2)) / 3.0 * (2.0 + np.cos(k3 * d3)) / 3.0).astype(np.float32)
    box = np.empty((3, n1, n2, n3), np.float32)
    for c in range(3):
        if match_1d:
            # both rows +-k1 hold the along-wind wavenumber |k1| (Phi(-k) = Phi(k))
            sym = 0.5 * (row_power[c] + row_power[c][(-np.arange(n1)) % n1]) * (
                2 * np.pi / (n2 * d2)) * (2 * np.pi / (n3 * d3))
            xt, table = _mann_1d_table(float(length_m), float(gamma))
            want = np.interp(np.log10(np.maximum(ka * length_m, 1e-4)), xt, table[c])
            with np.errstate(divide="ignore", invalid="ignore"):
                s = np.where(sym > 0, want / np.where(sym > 0, sym, 1.0), 1.0)
            # and each row's power its expectation: the few (k2, k3) modes that hold a low k1 in a box
            # a few length scales across scattered its 1-D spectrum by +-30 % from seed to seed
            with np.errstate(divide="ignore", invalid="ignore"):
                exact = np.where(row_real[c] > 0, n1 * n2 * n3 * row_power[c] / np.where(
                    row_real[c] > 0, row_real[c], 1.0), 1.0)
            spec[c] *= np.sqrt(s * exact).astype(np.float32)[:, None, None]
        else:
            s = np.ones(n1)
        # the k1 = 0 plane (eddies longer than the box: below half its lowest frequency, where the
        # cross-fade, not the box, would set the spectrum) holds none of the variance: sigma^2 is
        # spread over the band the box resolves (u's plane held 16 % of it, and the band then 84 %)
        s[0] = 0.0
        spec[c][0] = 0.0
        # the variance the lookup samples, its expectation (Parseval, E|n(k)|^2 = n1 n2 n3), before the
        # lookup's gain is undone: the modes of an hour's band then hold Mann's spectrum whatever the
        # few largest eddies of this seed happen to hold (an exact-variance box gave them the rest)
        var = float((s * row_power[c]).sum()) / float(n1 * n2 * n3)
        if lookup_gain:
            spec[c] /= gain1
            spec[c] /= gain23
        box[c] = sfft.irfftn(spec[c], (n1, n2, n3), workers=-1, overwrite_x=True)
        spec[c] = np.empty((0, 0, 0), np.complex64)  # frees this spectrum
        box[c] -= box[c].mean(dtype=np.float64)
        if var > 0:
            box[c] /= np.float32(np.sqrt(var))
    return box


BOX_CACHE_VERSION = 2
"""Bumped whenever :func:`mann_box` makes other numbers from the same inputs (the on-disk cache's names hold it)."""

BOX_CACHE_ENV = "TREESWAY_BOX_CACHE"
"""Environment variable that turns the on-disk box cache on: ``1`` (the user's
cache folder, ``$XDG_CACHE_HOME/treesway`` or ``~/.cache/treesway``) or a
folder; unset, empty or ``0``: off (boxes are still kept in the process)."""

BOX_CACHE_FILES = 8
"""The on-disk cache keeps this many boxes at most (the least recently used go first)."""


def box_cache_dir() -> Path | None:
    """The folder of the on-disk box cache, or None when it is off (:data:`BOX_CACHE_ENV`)."""
    v = os.environ.get(BOX_CACHE_ENV, "").strip()
    if v in ("", "0"):
        return None
    if v != "1":
        return Path(v).expanduser()
    base = os.environ.get("XDG_CACHE_HOME", "").strip()
    return (Path(base) if base else Path.home() / ".cache") / "treesway"


def _box_key(cells: tuple[int, int, int], cell_m: tuple[float, float, float], length_m: float, gamma: float,
             seed: int) -> str:
    text = repr((BOX_CACHE_VERSION, cells, tuple(float(c).hex() for c in cell_m), float(length_m).hex(),
                 float(gamma).hex(), seed))
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def _load_cached_box(path: Path, cells: tuple[int, int, int]) -> NDArray[np.float32] | None:
    try:
        box = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError):
        return None
    if box.dtype != np.float32 or box.shape != (3,) + tuple(cells):
        return None
    try:
        os.utime(path)  # recently used
    except OSError:
        pass
    return np.ascontiguousarray(box)


def _store_cached_box(folder: Path, path: Path, box: NDArray[np.float32]) -> None:
    """Write ``box`` to ``path`` whole or not at all (a temporary file beside it,
    renamed onto it), then drop the least recently used beyond
    :data:`BOX_CACHE_FILES`; a cache that cannot be written is no error."""
    tmp = None
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=".mann-box-", suffix=".tmp", dir=folder)
        tmp = Path(name)
        with os.fdopen(fd, "wb") as f:
            np.save(f, box, allow_pickle=False)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        tmp = None
        old = sorted(folder.glob("mann-box-*.npy"), key=lambda q: q.stat().st_mtime, reverse=True)
        for q in old[BOX_CACHE_FILES:]:
            q.unlink(missing_ok=True)
    except OSError:
        pass
    finally:
        if tmp is not None:
            tmp.unlink(missing_ok=True)


@functools.lru_cache(maxsize=2)
def cached_mann_box(cells: tuple[int, int, int], cell_m: tuple[float, float, float], length_m: float, gamma: float,
                    seed: int) -> NDArray[np.float32]:
    """The unit :func:`mann_box` of these inputs and ``seed`` (stream
    ``"wind-box"``), read-only: the last two are kept in the process, and in
    the on-disk cache when it is on (:func:`box_cache_dir`), so scenes in the
    same wind build their box once."""
    folder = box_cache_dir()
    path = folder / f"mann-box-{_box_key(cells, cell_m, length_m, gamma, seed)}.npy" if folder else None
    box = _load_cached_box(path, cells) if path is not None and path.is_file() else None
    if box is None:
        box = mann_box(cells, cell_m, length_m, gamma, seeds.rng(seed, "wind-box"))
        if folder is not None and path is not None:
            _store_cached_box(folder, path, box)
    box.setflags(write=False)
    return box


class WindField:
    """Textures built once from :class:`WindParams`; sample with :meth:`sample`.

    A WindField is an input, never changed after it is built: its arrays are
    read-only and its attributes cannot be reassigned. Another wind (a step
    gust, a new speed) is another WindField built from other WindParams.

    ``WindField(params, seed_offset=0)``: ``seed_offset`` (>= 0) is added to
    ``params.seed`` for the random draws (:attr:`texture_seed`); a
    :class:`~treesway.scene.Scene` passes its seed, so ``scene.wind.params``
    are the parameters it was given and can be given back.

    Attributes:
        params: the validated WindParams (their ``seed`` without the offset).
        seed_offset: the offset, default 0.
        textures: (3, n, n) float64, A, B, C scaled to m/s (component scale and
            turbulence amplitude included).
        mean: (3,) float64, ``W1`` in m/s without gusts (see :meth:`mean_at`).
        shift: (4,) float64, texture shift velocities, m/s: A along x, B along
            z, C along z, C along x.
        texel: texel size, m.

    Atmospheric model (``params.model == "atmospheric"``) only:

    Attributes:
        box: (3, n1, n2, n3) float32 Mann box in m/s (along the wind, across
            it, up; sigma_u, sigma_v, sigma_w at and above the canopy top);
            the paper model's is (3, 1, 1, 1) zeros. A read-only view of
            ``box_lookup``.
        box_lookup: the same box as (n1, n2, n3, 3), C-contiguous: a cell's
            three components side by side, the layout the lookups read (a
            forest's points, spread over the box, miss the cache a third as
            often: 97 -> 67 ns a point).
        offsets: (4096, 3) float64 random offsets into the box, cells, one per
            cross-fade segment.
        gust_table: (2, n) float64 the gust series (zeros when none).
        atm: (24,) float64 the lookup's scalars.
        canopy_height: ``h``, m; ``speed_at_canopy``: ``U_h``, m/s;
        convection_speed: ``U_c``, the speed the gusts and the box travel at, m/s.
        cell: the box's cells along, across and up, m; ``evolve_s`` the cross-fade time, s.

    Memory: the box takes 12 bytes a cell (50 MB at the default 1024 x 128 x
    32) and about 38 bytes a cell while it is built (1.5-2 s with two
    cores). A sample costs two trilinear lookups (48 reads) and one log or exp.
    """

    __slots__ = ("params", "seed_offset", "textures", "mean", "shift", "texel", "_gust", "_frozen", "model",
                 "box_lookup", "offsets", "gust_table", "atm", "canopy_height", "speed_at_canopy", "convection_speed",
                 "cell", "evolve_s")

    @property
    def texture_seed(self) -> int:
        """The seed the textures, the box and the gusts are drawn from:
        ``params.seed`` offset by ``seed_offset`` (a scene's seed)."""
        return seeds.wind_seed(self.params.seed, self.seed_offset)

    @property
    def box(self) -> NDArray[np.float32]:
        """(3, n1, n2, n3) the Mann box, m/s: a read-only view of ``box_lookup``."""
        return np.moveaxis(self.box_lookup, 3, 0)

    def __setattr__(self, name: str, value) -> None:
        if getattr(self, "_frozen", False):
            raise AttributeError(f"WindField.{name} cannot be changed: a wind is built once from WindParams; "
                                 "build another WindField (e.g. with a step gust: WindParams.step_gust_mps)")
        object.__setattr__(self, name, value)

    def __init__(self, params: WindParams | None = None, seed_offset: int = 0):
        if params is not None and not isinstance(params, WindParams):
            raise TypeError(f"WindField: expected a WindParams or None, got {type(params).__name__}"
                            + (" (a wind's name: treesway.wind.named_wind(name))" if isinstance(params, str) else ""))
        self.params = (params or WindParams()).validated()
        # a scene's seed, added to params.seed for the draws (seeds.wind_seed) and kept apart, so that
        # the params of a scene's wind given back to a scene are that wind again
        self.seed_offset = validate.integer("seed_offset", seed_offset, min=0)
        p = self.params
        seed = self.texture_seed
        rng = seeds.rng(seed, "wind")
        tex = np.stack([noise_2d(p.texture_size, p.beta, rng) for _ in range(3)])
        tex *= p.turbulence * np.asarray(p.component_scale, np.float64)[:, None, None]
        self.textures: F64 = np.ascontiguousarray(tex)
        self.mean: F64 = p.speed * p.direction
        # advection speed: the mean wind's, but at least 0.5 m/s, so that
        # turbulence in a calm still evolves instead of freezing into a fixed push
        speed = max(float(p.speed), 0.5)
        adv = speed * p.direction
        # which way each texture scrolls: along the wind's components; one within rounding of 0 counts
        # as 0 (+), so that 360, -180 or -270 degrees give the wind of 0, 180 or 90 (sin(2 pi) is -2e-16)
        sx = -speed if adv[0] < -1e-9 * speed else speed
        sz = -speed if adv[2] < -1e-9 * speed else speed
        self.shift: F64 = np.array([sx, sz, adv[2], adv[0]])
        self.texel = float(p.spatial_scale_m)
        # gusts: two periodic 1/f^2 series (speed, direction), 2 samples/s
        self._gust = noise_1d(4096, 2.0, rng, count=2) if (p.gust > 0 or p.gust_direction_deg > 0) else None
        self.model = 1 if p.model == "atmospheric" else 0
        self._build_atmospheric(rng)
        self._freeze()

    def _freeze(self) -> None:
        """Make the arrays read-only and the field unchangeable."""
        for a in (self.textures, self.mean, self.shift, self.box_lookup, self.offsets, self.gust_table, self.atm) + (
                () if self._gust is None else (self._gust,)):
            a.setflags(write=False)
        object.__setattr__(self, "_frozen", True)

    # a pickled or copied field (a Simulator sent to another process, copy.deepcopy)
    # carries its arrays, so it samples the same bits without building its box again
    def __getstate__(self) -> dict:
        return {k: getattr(self, k) for k in self.__slots__ if k != "_frozen" and hasattr(self, k)}

    def __setstate__(self, state: dict) -> None:
        for k, v in state.items():
            object.__setattr__(self, k, v)
        self._freeze()

    def _build_atmospheric(self, rng: np.random.Generator) -> None:
        p = self.params
        h = float(p.canopy_height_m if p.canopy_height_m is not None else DEFAULT_CANOPY_M)
        z_ref = float(p.reference_height_m if p.reference_height_m is not None else h)
        s_ref = float(log_profile_shape(z_ref, h))
        s_top = float(log_profile_shape(h, h))
        self.canopy_height = h
        self.speed_at_canopy = float(p.speed) * s_top / s_ref
        self.convection_speed = max(self.speed_at_canopy, 0.5)
        uc = self.convection_speed
        cross = float(p.box_cell_m if p.box_cell_m is not None else h / 4.0)
        self.cell = (uc / (8.0 * p.box_resolved_hz), cross, cross)
        period = p.box_cells[0] * self.cell[0] / uc
        self.evolve_s = float(p.evolve_s if p.evolve_s is not None else 0.5 * period)
        atm = np.zeros(ATM_SIZE)
        if self.model == 0:
            self.box_lookup: NDArray[np.float32] = np.zeros((1, 1, 1, 3), np.float32)
            self.offsets = np.zeros((1, 3))
            self.gust_table = np.zeros((2, 2))
            self.atm = atm
            return
        intensity = p.intensity if p.intensity is not None else named_wind_intensity(p.speed)
        sigma_u = intensity * float(p.speed)
        length = p.length_scale_m if p.length_scale_m is not None else mann_length_scale(h)
        # the box's own generators, after the paper fields' draws (which they do not change)
        unit = cached_mann_box(tuple(int(c) for c in p.box_cells), self.cell, float(length), float(p.shear_gamma),
                               int(self.texture_seed))
        sigmas = np.asarray(SIGMA_RATIOS, np.float32) * np.float32(sigma_u)
        lookup: NDArray[np.float32] = np.empty(unit.shape[1:] + (3,), np.float32)  # the same products, interleaved
        np.multiply(np.moveaxis(unit, 0, 3), sigmas, out=lookup)
        self.box_lookup = lookup
        orng = seeds.rng(self.texture_seed, "wind-box-offsets")
        self.offsets = orng.uniform(0.0, 1.0, (N_OFFSETS, 3)) * np.asarray(p.box_cells, np.float64)
        self.gust_table = np.ascontiguousarray(self._gust) if self._gust is not None else np.zeros((2, 2))
        a = np.radians(p.direction_deg)
        atm[0], atm[1] = np.cos(a), np.sin(a)
        atm[2], atm[3], atm[4] = (1.0 / c for c in self.cell)
        atm[5] = uc
        atm[6] = 1.0 / self.evolve_s
        atm[7] = h
        atm[8] = CANOPY_ATTENUATION
        atm[9] = DISPLACEMENT * h
        atm[10] = ROUGHNESS * h
        atm[11] = 1.0 / s_ref
        atm[12] = p.speed
        atm[13] = p.gust
        atm[14] = np.radians(p.gust_direction_deg)
        atm[15] = a
        atm[16] = p.step_gust_mps
        atm[17] = p.step_gust_time_s
        atm[18] = self.GUST_RATE_HZ
        atm[19] = 1.0 / uc
        atm[20] = CANOPY_TURBULENCE_ATTENUATION
        atm[21], atm[23] = math.cos(a), math.sin(a)  # the lookup's steady direction (the kernel's math.cos bits)
        atm[22] = s_top / s_ref
        if self.gust_table.shape[1] & (self.gust_table.shape[1] - 1):
            raise AssertionError("the gust series' length must be a power of two (the lookup wraps with a mask)")
        self.atm = atm

    def profile(self, z: F64 | float) -> F64:
        """Mean speed at height ``z`` over ``speed`` (atmospheric model): 1 at the reference height."""
        return log_profile_shape(z, self.canopy_height) * float(self.atm[11])

    GUST_RATE_HZ = 2.0

    def mean_at(self, t: float) -> F64:
        """The directional wind ``W1`` at time ``t`` (m/s): constant unless
        ``gust`` or ``gust_direction_deg`` is set, plus the step gust from
        ``step_gust_time_s`` on. (The atmospheric model's ``W1`` at a point
        ``x`` is this at ``t - x.d / U_c``, times the height profile.)"""
        p = self.params
        step = p.step_gust_mps * p.direction if (p.step_gust_mps and t >= p.step_gust_time_s) else None
        if self._gust is None:
            return self.mean if step is None else self.mean + step
        x = float(t) * self.GUST_RATE_HZ
        n = self._gust.shape[1]
        i0 = int(np.floor(x))
        w = x - i0
        g = self._gust[:, i0 % n] * (1.0 - w) + self._gust[:, (i0 + 1) % n] * w
        speed = max(p.speed * (1.0 + p.gust * g[0]), 0.0)
        a = np.radians(p.direction_deg + p.gust_direction_deg * g[1])
        w1: F64 = np.array([speed * np.cos(a), 0.0, speed * np.sin(a)])
        return w1 if step is None else w1 + step

    def sample(self, points: F64, t: float) -> F64:
        """Wind velocity (m, 3) in m/s at world points (m, 3) at time ``t`` s
        (ParameterError for points not of shape (3,) or (m, 3), or not finite,
        and a time not a finite number)."""
        arr = np.asarray(points, np.float64)
        if arr.shape[-1:] != (3,) or arr.ndim > 2:
            raise validate.ParameterError(f"points: got shape {arr.shape}, expected (3,) or (m, 3) positions, m")
        if not np.isfinite(arr).all():
            raise validate.ParameterError("points: got a value that is not finite, expected positions in m")
        if isinstance(t, (str, bytes)):
            raise validate.ParameterError(f"t: got {t!r}, expected a time in s")
        t = validate.number("t", t, unit="s")
        pts = np.ascontiguousarray(arr.reshape(-1, 3))
        out = np.empty_like(pts)
        if self.model == 1:
            sample_atmos_many(self.box_lookup, self.offsets, self.gust_table, self.atm, float(t), pts, out)
            return out
        sample_wind_many(self.textures, np.array(self.mean_at(t)), self.shift, self.texel, float(t), pts, out)
        return out


def sample_wind_reference(field: WindField, points: F64, t: float) -> F64:
    """Plain numpy version of :meth:`WindField.sample` (for tests)."""
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    n = field.textures.shape[1]
    h = field.texel

    def bil(tex: F64, u: F64, v: F64) -> F64:
        i0 = np.floor(u).astype(np.int64)
        j0 = np.floor(v).astype(np.int64)
        wu, wv = u - i0, v - j0
        i0 %= n
        j0 %= n
        i1, j1 = (i0 + 1) % n, (j0 + 1) % n
        return ((tex[i0, j0] * (1 - wv) + tex[i0, j1] * wv) * (1 - wu)
                + (tex[i1, j0] * (1 - wv) + tex[i1, j1] * wv) * wu)

    sh = field.shift
    x, y, z = pts[:, 0], pts[:, 1], pts[:, 2]
    out = np.stack([bil(field.textures[0], (x - sh[0] * t) / h, y / h),
                    bil(field.textures[1], y / h, (z - sh[1] * t) / h),
                    bil(field.textures[2], (z - sh[2] * t) / h, (x - sh[3] * t) / h)], axis=1)
    return out + field.mean_at(t)
