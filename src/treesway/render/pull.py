"""Pulling a branch with the mouse (``treesway view``, pull mode): picking a
branch under the cursor and a spring from the picked point toward the
cursor, applied through the simulator's documented input for a user's pull,
``State.force_ext`` (a world force at each branch tip). GL-free (numpy).

Picking casts the mouse ray against every branch as a capsule (its segment
from base to tip in the current pose, its base radius, widened to a few
pixels so a thin twig can still be caught) and takes the nearest hit. The
picked point is then fixed in its branch's frame and moves with it.

While the button is held, the cursor sets a target on the plane through the
picked point facing the camera. The spring force at the picked point,

    F = k (target - p) - c dp/dt,   |F| <= k * 2 L,

is split between the branch's tip (``s F``, ``s`` the picked point's share of
the branch's length from its base) and its parent's tip (``(1 - s) F``), so
the load on the branch and on everything below it is that of a force at the
picked point, and it propagates tip to trunk like the wind's. ``k`` is
:data:`PULL_STIFFNESS` x the picked point's own stiffness and ``c`` is for a
:data:`PULL_DAMPING` damping ratio on the point's mass, both as the
simulation's mechanics see the point:

- ``paper`` (each branch on its own spring): the branch's tip spring seen at
  ``s`` in series with its parent's tip spring seen at ``1 - s`` (a held
  trunk's base does not give), and the same split of the two branches'
  effective masses;
- ``full`` (the whole tree's articulated dynamics): the coupled tree's
  stiffness at the point in its softest direction and the mass of the tree's
  static deflection under a force there
  (:func:`treesway.trees.modes.point_mechanics`).

The force is explicit: it is worked out from the state once per pull step
and held over it, so it is stable only while the step is short next to the
point's *lightest* apparent mass ``m_min``, its operational-space inertia (in
``full``: the branch's own body with everything it carries free on its
joints; for the small tree's longest limb at 0.8 of its length 0.095 kg,
against 7.8 kg with its subtree held rigid; in ``paper``: the per-branch mass
above). The pull's step ``h`` is therefore the one that makes
``sqrt(k / m_min) h`` equal :data:`PULL_OMEGA_DT`, kept between
:data:`PULL_MIN_STEP_S` and :data:`PULL_STEP_S` (``k`` is lowered where even
the shortest step is too long), and ``c h / m_min`` is held to at most
:data:`PULL_DAMPING_DT`. On release both loads go back to zero and the
branch rings down.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from treesway.model import stem_links
from treesway.trees.modes import point_mechanics

F64 = NDArray[np.float64]

PULL_STIFFNESS = 2.0
"""Spring constant of the pull over the picked point's own stiffness."""
PULL_DAMPING = 0.7
"""Damping ratio of the pull's spring on the picked point's mass."""
PULL_STEP_S = 1.0 / 240.0
"""Longest time the pull's force is held before it is worked out again, s."""
PULL_MIN_STEP_S = PULL_STEP_S / 4.0
"""Shortest pull step, s (a stiffer spring on a lighter point gets a lower ``k``)."""
PULL_OMEGA_DT = 0.5
"""Largest ``sqrt(k / m_min) h`` of the pull's spring over its step ``h``,
``m_min`` the point's lightest apparent mass. A force held over each step from
the point's last two positions on a free mass ``m_min`` is stable up to
``omega h = 0.80`` at ``c`` for a damping ratio of 0.7 and at no ``c`` past
0.83; up to 0.5, with ``c h / m_min`` anywhere from ``1.4 omega h`` to
:data:`PULL_DAMPING_DT`, its spectral radius is below 1 (0.75 to 0.81 at 0.5;
a tree, heavier behind the point, is more stable than the free mass:
tests/render/test_render_pull.py)."""
PULL_DAMPING_DT = 1.0
"""Largest ``c h / m_min`` of the pull's damping (a free mass is stable to
about 1.7 at ``omega h = 0.5``, 2 at 0)."""
PICK_PIXELS = 4.0
"""A branch is hit within its radius plus this many pixels of the mouse ray."""


def mouse_ray(camera, width: int, height: int, x: float, y: float) -> tuple[F64, F64]:
    """Origin and unit direction (world) of the ray through window pixel
    ``(x, y)`` (from the top left) of a ``width`` x ``height`` view."""
    inv = np.linalg.inv(camera.view_proj(width / max(height, 1)))
    nx, ny = 2.0 * (x + 0.5) / width - 1.0, 1.0 - 2.0 * (y + 0.5) / height
    a = inv @ np.array([nx, ny, -1.0, 1.0])
    b = inv @ np.array([nx, ny, 1.0, 1.0])
    a, b = a[:3] / a[3], b[:3] / b[3]
    d = b - a
    return a, d / np.linalg.norm(d)


@dataclass(frozen=True)
class Pick:
    """A branch hit by a ray: ``branch``, the picked point's share ``s`` of the
    branch's length from its base (0..1), the point (world, m) and its distance
    along the ray (m)."""

    branch: int
    s: float
    point: F64
    depth: float


def pick(model, state, origin, direction, pixel_angle: float) -> Pick | None:
    """The branch nearest the camera whose capsule (base to tip in ``state``,
    radius its base radius + :data:`PICK_PIXELS` x ``pixel_angle`` x distance)
    the ray meets, or None. ``pixel_angle`` is one pixel's angle, rad."""
    a = state.pos
    e = state.tip - a
    o = np.asarray(origin, np.float64)
    d = np.asarray(direction, np.float64)
    w0 = a - o
    ee = (e * e).sum(1)
    de = e @ d
    we = (w0 * e).sum(1)
    wd = w0 @ d
    denom = ee - de * de  # |d| = 1
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(denom > 1e-12, (de * wd - we) / denom, 0.0)
    u = np.clip(u, 0.0, 1.0)
    t = np.maximum(wd + u * de, 0.0)          # the ray point nearest the clamped segment point
    # back-project once more: the segment point nearest that ray point
    seg = a + u[:, None] * e
    ray = o + t[:, None] * d
    gap = np.linalg.norm(seg - ray, axis=1)
    pixel = pixel_angle * np.maximum(t, 1e-3)
    off = np.maximum(gap - model.branch_radius, 0.0) / pixel      # pixels off the branch's surface
    hit = np.flatnonzero((off <= PICK_PIXELS) & (t > 0.0))
    if hit.size == 0:
        return None
    # the branch the ray passes closest to (in pixels); of those within a pixel of that, the nearest
    best = off[hit].min()
    close = hit[off[hit] <= best + 1.0]
    i = int(close[np.argmin(t[close])])
    return Pick(branch=i, s=float(u[i]), point=seg[i].copy(), depth=float(t[i]))


class Pull:
    """A held branch: built from a :class:`Pick` on ``model`` in ``state``,
    ``view_dir`` the camera's line of sight, ``fixed_roots`` whether the
    trunks are held (``DynamicsParams.fix_roots``) and ``mechanics`` the
    simulation's (``DynamicsParams.model``: ``"paper"`` or ``"full"``; the
    spring is sized as that model sees the point, module docstring;
    :meth:`in_scene` takes both from a scene); :meth:`aim` sets the cursor's
    ray, :meth:`apply` writes the spring's loads into ``state.force_ext``
    (the only thing it writes), :meth:`release` clears them.

    Attributes (besides the spring's ``stiffness`` N/m, ``damping`` N s/m and
    ``max_force`` N): ``mass``, the point's mass the damping is sized on, kg;
    ``min_mass``, its lightest apparent mass, kg; ``step_s``, the longest step
    :func:`advance_pulled` holds the force over, s; ``omega_dt``,
    ``sqrt(stiffness / min_mass) step_s`` (at most :data:`PULL_OMEGA_DT`)."""

    def __init__(self, model, state, hit: Pick, view_dir, fixed_roots: bool = True, mechanics: str = "full"):
        if mechanics not in ("paper", "full"):
            raise ValueError(f"mechanics: got {mechanics!r}, expected 'paper' or 'full'")
        self.branch = hit.branch
        self.parent = int(model.branch_parent[hit.branch])
        self.s = min(max(hit.s, 0.0), 1.0)
        i = self.branch
        self.local = state.rot[i].T @ (hit.point - state.pos[i])
        # the picked point's own stiffness and mass: the branch's tip spring seen at s, in series with
        # its parent's tip spring seen at 1 - s (a held trunk's base does not give)
        s = self.s
        k_i, m_i = float(model.branch_stiffness[i]), float(model.branch_eff_mass[i])
        compliance = s * s / k_i
        mass = s * s * m_i
        if self.parent >= 0 and not (fixed_roots and stem_links(model)[self.parent]):
            k_p, m_p = float(model.branch_stiffness[self.parent]), float(model.branch_eff_mass[self.parent])
            compliance += (1.0 - s) ** 2 / k_p
            mass += (1.0 - s) ** 2 * m_p
        min_mass = mass
        if mechanics == "full":
            # the coupled tree's, at the point's place in the rest pose (the dynamics' linearisation)
            rest = model.branch_base[i] + model.branch_frame[i] @ self.local
            pm = point_mechanics(model, i, rest, fixed_roots)
            if pm.moving:  # (a held trunk does not move: the per-branch figures stand, the force moves nothing)
                compliance, mass, min_mass = 1.0 / pm.stiffness, pm.shape_mass, pm.mass
        compliance = max(compliance, 1e-3 / k_i)
        mass = max(mass, 1e-6)
        min_mass = min(max(min_mass, 1e-6), mass)
        k = PULL_STIFFNESS / compliance
        # the explicit spring's step: omega h <= PULL_OMEGA_DT on the lightest mass (k lowered where even
        # the shortest step is too long)
        step = min(max(PULL_OMEGA_DT * math.sqrt(min_mass / k), PULL_MIN_STEP_S), PULL_STEP_S)
        k = min(k, min_mass * (PULL_OMEGA_DT / step) ** 2)
        self.stiffness = k
        self.damping = min(2.0 * PULL_DAMPING * math.sqrt(k * mass), PULL_DAMPING_DT * min_mass / step)
        self.mass = mass
        self.min_mass = min_mass
        self.step_s = step
        self.omega_dt = math.sqrt(k / min_mass) * step
        self.max_force = self.stiffness * 2.0 * float(model.branch_length[i])
        self.normal = np.asarray(view_dir, np.float64) / np.linalg.norm(view_dir)
        self.anchor = hit.point.copy()
        self.target = hit.point.copy()
        self.rest = hit.point.copy()
        self.force = np.zeros(3)
        self._last: F64 | None = None

    @classmethod
    def in_scene(cls, scene, hit: Pick, view_dir) -> Pull:
        """A pull on ``scene``'s tree, sized for its simulation's mechanics and
        held trunk. A twig that a reduced tree carries rigidly (motion LOD)
        is held by the point on the branch it rides on: that branch's tip,
        where the twig's force goes."""
        params = scene.sim.params
        lod = scene.lod
        if lod is not None and not np.isin(hit.branch, lod.keep):
            hit = Pick(int(lod.keep[lod.owner[hit.branch]]), 1.0, hit.point, hit.depth)
        return cls(scene.model, scene.state, hit, view_dir, bool(params.fix_roots), str(params.model))

    def point(self, state) -> F64:
        """Where the picked point is now, world m."""
        i = self.branch
        return state.pos[i] + state.rot[i] @ self.local

    def aim(self, origin, direction) -> None:
        """Set the target where the cursor's ray meets the plane through the
        picked point (when it was picked) facing the camera."""
        d = np.asarray(direction, np.float64)
        den = float(d @ self.normal)
        if abs(den) < 1e-6:
            return
        t = float((self.anchor - origin) @ self.normal) / den
        if t > 0:
            self.target = np.asarray(origin, np.float64) + t * d

    def apply(self, state, dt: float) -> F64:
        """Work the spring out for the state as it is and write its loads
        (``s F`` at the branch's tip, ``(1 - s) F`` at its parent's) into
        ``state.force_ext``; ``dt`` is the time since the last call (for the
        point's speed). Returns F, N."""
        p = self.point(state)
        v = np.zeros(3) if self._last is None or dt <= 0 else (p - self._last) / dt
        self._last = p
        f = self.stiffness * (self.target - p) - self.damping * v
        mag = float(np.linalg.norm(f))
        if mag > self.max_force:
            f *= self.max_force / mag
        self.force = f
        state.force_ext[self.branch] = self.s * f
        if self.parent >= 0:
            state.force_ext[self.parent] = (1.0 - self.s) * f
        return f

    def release(self, state) -> None:
        """Take the pull's loads off (the branch rings down)."""
        state.force_ext[self.branch] = 0.0
        if self.parent >= 0:
            state.force_ext[self.parent] = 0.0
        self.force = np.zeros(3)
        self._last = None


def advance_pulled(scene, pull: Pull | None, dt: float) -> None:
    """Advance ``scene`` by ``dt``; with a held ``pull``, in steps of at most
    its ``step_s`` (at most :data:`PULL_STEP_S`), the spring worked out again
    before each."""
    if pull is None:
        scene.advance(dt)
        return
    n = max(1, int(math.ceil(dt / pull.step_s - 1e-9)))
    h = dt / n
    for _ in range(n):
        pull.apply(scene.state, h)
        scene.advance(h)
