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

import math
from dataclasses import dataclass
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

    def validated(self) -> WindParams:
        validate.number("wind speed", self.speed, min=0.0, max=100.0, unit="m/s")
        validate.number("wind direction", self.direction_deg, unit="degrees")
        validate.number("turbulence", self.turbulence, min=0.0, max=100.0, unit="m/s")
        validate.number("beta", self.beta, min=0.0, max=6.0)
        validate.integer("texture size", self.texture_size, min=8, max=4096)
        validate.positive("spatial scale", self.spatial_scale_m, "m")
        if len(self.component_scale) != 3:
            raise validate.ParameterError(
                f"component scale: got {self.component_scale!r}, expected three numbers (x, y, z)"
            )
        for c in self.component_scale:
            validate.non_negative("component scale", c)
        validate.number("gust", self.gust, min=0.0, max=1.0)
        validate.number("gust direction", self.gust_direction_deg, min=0.0, max=90.0, unit="degrees")
        validate.number("step gust", self.step_gust_mps, min=-100.0, max=100.0, unit="m/s")
        validate.non_negative("step gust time", self.step_gust_time_s, "s")
        validate.integer("seed", self.seed, min=0)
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


def named_wind_intensity(speed: float) -> float:
    """Turbulence intensity sigma_u / U of a named wind: the IEC 61400-1 normal
    turbulence model ``I = I_ref (0.75 + 5.6 / U)`` (U in m/s), capped at
    :data:`NAMED_WIND_MAX_INTENSITY`."""
    return float(min(NAMED_WIND_I_REF * (0.75 + 5.6 / max(speed, 1e-6)), NAMED_WIND_MAX_INTENSITY))


def wind_names() -> tuple[str, ...]:
    return tuple(NAMED_WINDS)


def named_wind(name: str, direction_deg: float = 0.0, seed: int = 0) -> WindParams:
    """The wind of a Beaufort force by name (``"fresh breeze"``; ``fresh-breeze``
    and ``fresh_breeze`` work too): the force's mean speed (m/s at 10 m, about
    crown height of a 10 m tree), turbulence intensity from
    :func:`named_wind_intensity`, Kolmogorov's beta = 5/3 and the IEC component
    ratios (:meth:`WindParams.realistic`)."""
    key = " ".join(str(name).strip().lower().replace("-", " ").replace("_", " ").split())
    if key not in NAMED_WINDS:
        raise validate.ParameterError(f"--wind: got {name!r}, expected one of "
                                      f"{', '.join(n.replace(' ', '-') for n in NAMED_WINDS)} "
                                      "(spaces or underscores for the hyphens work too)")
    speed = NAMED_WINDS[key]
    return WindParams.realistic(speed=speed, direction_deg=direction_deg, seed=seed,
                                intensity=named_wind_intensity(speed))


class WindField:
    """Textures built once from :class:`WindParams`; sample with :meth:`sample`.

    A WindField is an input, never changed after it is built: its arrays are
    read-only and its attributes cannot be reassigned. Another wind (a step
    gust, a new speed) is another WindField built from other WindParams.

    Attributes:
        textures: (3, n, n) float64, A, B, C scaled to m/s (component scale and
            turbulence amplitude included).
        mean: (3,) float64, ``W1`` in m/s without gusts (see :meth:`mean_at`).
        shift: (4,) float64, texture shift velocities, m/s: A along x, B along
            z, C along z, C along x.
        texel: texel size, m.
    """

    __slots__ = ("params", "textures", "mean", "shift", "texel", "_gust", "_frozen")

    def __setattr__(self, name: str, value) -> None:
        if getattr(self, "_frozen", False):
            raise AttributeError(f"WindField.{name} cannot be changed: a wind is built once from WindParams; "
                                 "build another WindField (e.g. with a step gust: WindParams.step_gust_mps)")
        object.__setattr__(self, name, value)

    def __init__(self, params: WindParams | None = None):
        self.params = (params or WindParams()).validated()
        p = self.params
        rng = seeds.rng(p.seed, "wind")
        tex = np.stack([noise_2d(p.texture_size, p.beta, rng) for _ in range(3)])
        tex *= p.turbulence * np.asarray(p.component_scale, np.float64)[:, None, None]
        self.textures: F64 = np.ascontiguousarray(tex)
        self.mean: F64 = p.speed * p.direction
        # advection speed: the mean wind's, but at least 0.5 m/s, so that
        # turbulence in a calm still evolves instead of freezing into a fixed push
        speed = max(float(p.speed), 0.5)
        adv = speed * p.direction
        sx = speed if adv[0] >= 0 else -speed
        sz = speed if adv[2] >= 0 else -speed
        self.shift: F64 = np.array([sx, sz, adv[2], adv[0]])
        self.texel = float(p.spatial_scale_m)
        # gusts: two periodic 1/f^2 series (speed, direction), 2 samples/s
        self._gust = noise_1d(4096, 2.0, rng, count=2) if (p.gust > 0 or p.gust_direction_deg > 0) else None
        for a in (self.textures, self.mean, self.shift) + (() if self._gust is None else (self._gust,)):
            a.setflags(write=False)
        self._frozen = True

    GUST_RATE_HZ = 2.0

    def mean_at(self, t: float) -> F64:
        """The directional wind ``W1`` at time ``t`` (m/s): constant unless
        ``gust`` or ``gust_direction_deg`` is set, plus the step gust from
        ``step_gust_time_s`` on."""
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
        """Wind velocity (m, 3) in m/s at world points (m, 3) at time ``t`` s."""
        pts = np.ascontiguousarray(np.asarray(points, np.float64).reshape(-1, 3))
        out = np.empty_like(pts)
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
