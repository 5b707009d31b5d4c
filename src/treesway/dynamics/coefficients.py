"""Leaf-cluster aerodynamics (paper §3.2, Eqs. 11-15) and foliage reconfiguration.

The cluster of a terminal branch is one plane (area ``S``, unit normal ``N``).
For the air velocity ``W`` relative to the plane:

- Eq. 12: angle of attack ``alpha = asin(N . W_hat)`` in ``[-pi/2, pi/2]``;
- Eq. 13: lift direction ``V_L = ((W x N) x W) / |(W x N) x W|``, which equals
  ``(N - (N . W_hat) W_hat) / cos(alpha)``: perpendicular to the wind, in the
  plane of ``W`` and ``N``;
- Eq. 14: drag direction ``V_D = W_hat``;
- Eq. 11: ``L = q S C_L(alpha)``, ``D = q S C_D(alpha)``, ``q = rho V^2 / 2``;
- Eq. 15: ``F1 = L V_L + D V_D``.

Default curves (``PlateCoefficients``) are a flat plate's normal-force shape:
``C_L = cl_max sin(2 alpha)`` (zero edge-on and face-on, odd, largest at
45 degrees) and ``C_D = cd_min + (cd_max - cd_min) sin^2(alpha)`` (smallest
edge-on, largest face-on, even). With ``cd_min = 0`` and
``cl_max = cd_max / 2`` this is the pure normal-force plate
(``D / L = tan(alpha)``), for which ``dC_L/dalpha + C_D >= 0``: the plane does
not gallop by itself, and branch flapping comes from the turbulence turning
the relative wind (and from the branch turning the plane). That is a deliberate
default; a table with a post-stall lift drop can be passed to study galloping.

Reconfiguration: real foliage streamlines in strong wind and its drag grows
only as ``U^(2+b)`` with the Vogel exponent ``b`` about -0.5 to -1 (Barois & de
Langre 2013; Gosselin et al. 2010).
Above ``reconfig_speed`` the dynamic pressure is multiplied by
``(V / reconfig_speed)^vogel_exponent``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from treesway import validate
from treesway.validate import ParameterError

F64 = NDArray[np.float64]

TABLE_SIZE = 721
"""Samples of the coefficient tables the kernels read, uniform in
``sin(alpha)`` over [-1, 1] (see :func:`table_angles`)."""


def table_angles() -> F64:
    """The angles of attack (radians) at which the kernels' tables are sampled."""
    return np.arcsin(np.linspace(-1.0, 1.0, TABLE_SIZE))


@dataclass(frozen=True)
class PlateCoefficients:
    """Smooth flat-plate-shaped lift and drag curves of a leaf cluster.

    Attributes:
        cl_max: largest lift coefficient (at 45 degrees). Default 0.45: a
            porous cluster, a little under a solid square plate's normal-force
            value ``C_N90 / 2 = 0.585`` (ESDU 70015).
        cd_min: drag coefficient edge-on (alpha = 0). Default 0.15: leaves of
            a cluster are never all edge-on.
        cd_max: drag coefficient face-on. Default 0.9, under a solid square
            plate's 1.17 because the cluster is porous.
    """

    cl_max: float = 0.45
    cd_min: float = 0.15
    cd_max: float = 0.9

    def validated(self) -> PlateCoefficients:
        validate.non_negative("cl_max", self.cl_max)
        validate.non_negative("cd_min", self.cd_min)
        validate.number("cd_max", self.cd_max, min=self.cd_min)
        return self

    def tables(self) -> tuple[F64, F64]:
        """(cl, cd) sampled at :func:`table_angles`."""
        a = table_angles()
        return self.cl(a), self.cd(a)

    def cl(self, alpha: F64 | float) -> F64:
        return self.cl_max * np.sin(2.0 * np.asarray(alpha))

    def cd(self, alpha: F64 | float) -> F64:
        return self.cd_min + (self.cd_max - self.cd_min) * np.sin(np.asarray(alpha)) ** 2


@dataclass(frozen=True)
class TableCoefficients:
    """Lift and drag coefficients from a table (angles in degrees, increasing,
    covering -90..90), linearly interpolated."""

    alpha_deg: tuple[float, ...]
    cl_values: tuple[float, ...]
    cd_values: tuple[float, ...]

    def validated(self) -> TableCoefficients:
        a = np.asarray(self.alpha_deg, np.float64)
        if not (len(a) == len(self.cl_values) == len(self.cd_values)) or len(a) < 2:
            raise ParameterError("coefficient table: alpha, cl and cd must have the same length (>= 2)")
        if not np.all(np.diff(a) > 0) or a[0] > -90 or a[-1] < 90:
            raise ParameterError("coefficient table: alpha must increase and cover -90..90 degrees")
        if not np.all(np.isfinite(self.cl_values)) or not np.all(np.isfinite(self.cd_values)):
            raise ParameterError("coefficient table: cl and cd must be finite")
        if np.min(self.cd_values) < 0:
            raise ParameterError("coefficient table: cd must be non-negative")
        return self

    def cl(self, alpha: F64 | float) -> F64:
        return np.interp(np.degrees(alpha), self.alpha_deg, self.cl_values)

    def cd(self, alpha: F64 | float) -> F64:
        return np.interp(np.degrees(alpha), self.alpha_deg, self.cd_values)

    def tables(self) -> tuple[F64, F64]:
        a = table_angles()
        return self.cl(a), self.cd(a)


Coefficients = PlateCoefficients | TableCoefficients


def angle_of_attack(normal: F64, wind: F64) -> F64:
    """Eq. 12: ``alpha = pi/2 - acos(N . W_hat) = asin(N . W_hat)``, radians.
    ``normal`` and ``wind`` are (..., 3); zero wind gives alpha = 0."""
    w = np.asarray(wind, np.float64)
    speed = np.linalg.norm(w, axis=-1, keepdims=True)
    w_hat = np.divide(w, speed, out=np.zeros_like(w), where=speed > 0)
    return np.arcsin(np.clip(np.sum(normal * w_hat, axis=-1), -1.0, 1.0))


def lift_direction(normal: F64, wind: F64) -> F64:
    """Eq. 13: unit ``((W x N) x W) / |...|``; zero where undefined (face-on or no wind)."""
    w = np.asarray(wind, np.float64)
    v = np.cross(np.cross(w, normal), w)
    nv = np.linalg.norm(v, axis=-1, keepdims=True)
    scale = np.linalg.norm(w, axis=-1, keepdims=True) ** 2 * np.linalg.norm(normal, axis=-1, keepdims=True)
    ok = nv > 1e-9 * np.maximum(scale, 1e-300)
    return np.divide(v, nv, out=np.zeros_like(v), where=ok)


def reconfiguration(speed: F64 | float, reconfig_speed: float, vogel_exponent: float) -> F64:
    """Multiplier of the dynamic pressure: 1 below ``reconfig_speed``,
    ``(V / reconfig_speed)^vogel_exponent`` above."""
    v = np.asarray(speed, np.float64)
    return np.where(v > reconfig_speed, (np.maximum(v, 1e-300) / reconfig_speed) ** vogel_exponent, 1.0)


def plane_force(normal: F64, wind: F64, area: F64, coeffs: Coefficients, air_density: float = 1.225,
                reconfig_speed: float = np.inf, vogel_exponent: float = 0.0, lift: bool = True) -> F64:
    """Eq. 15: ``F1 = L V_L + D V_D`` on planes (..., 3), N, with ``wind`` the air
    velocity relative to the plane. The plain numpy version used by tests and
    analysis; the dynamics kernel computes the same in a fused loop."""
    w = np.asarray(wind, np.float64)
    speed = np.linalg.norm(w, axis=-1)
    alpha = angle_of_attack(normal, w)
    q = 0.5 * air_density * speed**2 * reconfiguration(speed, reconfig_speed, vogel_exponent)
    w_hat = np.divide(w, speed[..., None], out=np.zeros_like(w), where=speed[..., None] > 0)
    cl = coeffs.cl(alpha) if lift else np.zeros_like(alpha)
    f = (q * np.asarray(area))[..., None] * (cl[..., None] * lift_direction(normal, w)
                                            + coeffs.cd(alpha)[..., None] * w_hat)
    return f
