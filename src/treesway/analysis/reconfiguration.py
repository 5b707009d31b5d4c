"""The trunk-base bending moment in a steady wind and how it grows with the
wind speed: ``M ~ U^n``, the field measure of crown reconfiguration
(docs/physics.md, section 3, the ``full`` model's reconfiguration).

A leafy broadleaf in the field gives ``n`` 1.5-1.8, a conifer 1.0-1.6, a
leafless crown 1.85-2.05 (a rigid body in a quadratic drag: 2)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from treesway.dynamics import DynamicsParams, Simulator
from treesway.model import TreeModel
from treesway.wind import WindField, WindParams

from .common import F64


def base_moment(model: TreeModel, sim: Simulator, tree: int = 0) -> float:
    """The horizontal part of the moment of tree ``tree``'s aerodynamic loads
    about its root's base, N m: each branch's plane and tip loads at its tip,
    its wood drag at mid-length (where the kernels put them), in the present
    pose."""
    st = sim.state
    s, e = int(model.tree_branch_start[tree]), int(model.tree_branch_start[tree + 1])
    base = st.pos[s]
    wood = st.wood[s:e]
    tip_load = st.load[s:e] - wood
    mid = 0.5 * (st.pos[s:e] + st.tip[s:e])
    m = np.cross(st.tip[s:e] - base, tip_load).sum(axis=0) + np.cross(mid - base, wood).sum(axis=0)
    return float(math.hypot(m[0], m[2]))


def steady_moment(model: TreeModel, speed: float, params: DynamicsParams, settle_s: float = 20.0,
                  average_s: float = 10.0, dt: float = 1 / 30) -> float:
    """The time-mean base moment of the model's first tree in a steady,
    uniform wind of ``speed`` m/s (no turbulence) after ``settle_s`` s, N m."""
    sim = Simulator(model, WindField(WindParams(speed=speed, turbulence=0.0)), params)
    for _ in range(int(round(settle_s / dt))):
        sim.step(dt)
    acc = []
    for _ in range(int(round(average_s / dt))):
        sim.step(dt)
        acc.append(base_moment(model, sim))
    return float(np.mean(acc))


def moment_exponent(model: TreeModel, params: DynamicsParams, speeds: Sequence[float] = (3, 4, 5, 6, 8, 10),
                    **kw: float) -> tuple[float, F64]:
    """``n`` of ``M ~ U^n`` by a least-squares line through ``log M`` against
    ``log U`` over ``speeds`` (m/s), and the moments (N m)."""
    m = np.array([steady_moment(model, float(u), params, **kw) for u in speeds])
    n = float(np.polyfit(np.log(np.asarray(speeds, np.float64)), np.log(m), 1)[0])
    return n, m
