"""The aerodynamic method (the paper, §3): frames of sub-steps, tree by tree."""

from __future__ import annotations

from typing import Any

import numpy as np

from treesway.dynamics import kernels
from treesway.model import TreeModel
from treesway.threads import tree_threads
from treesway.validate import SimulationError
from treesway.wind import WindField

from .integrator import propagator, tree_max_substep, tree_substeps
from .pack import Packed, wind_frame
from .params import DynamicsParams
from .state import State


def failure(model: TreeModel, fail_time: np.ndarray) -> SimulationError:
    """The one-line error for the first tree whose state went non-finite."""
    t = int(np.flatnonzero(~np.isnan(fail_time))[0])
    others = int(np.count_nonzero(~np.isnan(fail_time))) - 1
    more = f" (and {others} other tree{'s' if others != 1 else ''})" if others > 0 else ""
    return SimulationError(
        f"tree {model.tree_name[t]!r} (tree {t} of {model.n_tree}){more} went non-finite at "
        f"t = {float(fail_time[t]):.4f} s; its state cannot be stepped further (check the tree's "
        "planes, masses and stiffness, and the wind)")


class AeroMethod:
    """Steps a state by frames; each tree by its own equal sub-steps
    (:mod:`treesway.dynamics.integrator`), all trees in parallel."""

    def __init__(self, model: TreeModel, wind: WindField, params: DynamicsParams, packed: Packed):
        self.model, self.wind, self.params, self.packed = model, wind, params, packed
        self.tree_h_max = tree_max_substep(model, params)
        self.dt_max = float(self.tree_h_max.min()) if model.n_tree else np.inf
        n = model.n_branch
        self._wind = [np.empty((n, 3)), np.empty((n, 3))]
        self._fail = np.empty(model.n_tree)
        self._tree_size = np.diff(model.tree_branch_start).astype(np.int64)
        self._wind_key: tuple | None = None
        self._plan_dt = -1.0
        self._plan: kernels.Plan | None = None

    def plan(self, dt: float) -> kernels.Plan:
        """Each tree's sub-steps for a frame ``dt`` and each branch's
        propagator for its tree's sub-step (kept while ``dt`` does not change)."""
        if self._plan is None or dt != self._plan_dt:
            m = self.model
            n_sub, h = tree_substeps(self.tree_h_max, dt)
            coef = propagator(m.branch_stiffness, m.branch_eff_mass, m.branch_damping, h[m.branch_tree])
            self._plan = kernels.Plan(n_sub=n_sub, h=h, coef=np.ascontiguousarray(coef))
            if self.packed.bodies is not None:
                n = m.n_branch
                self._factors = kernels.Factors(U=np.zeros((n, 6, 2)), D=np.zeros((n, 3)))
                kernels.articulated_factors(m.branch_parent, self.packed.bodies, self.packed.body_inertia,
                                            np.ascontiguousarray(h[m.branch_tree]),
                                            bool(self.params.fix_roots), self.packed.branches.held,
                                            self._factors.U, self._factors.D)
            self._plan_dt = dt
            self._plan_steps = (int(n_sub.max()) if n_sub.size else 1, float(h.min()) if h.size else dt,
                                int(np.dot(n_sub.astype(np.int64), self._tree_size)))
        return self._plan

    def adopt_wind(self, other: AeroMethod, other_state: State, state: State) -> None:
        """Take ``other``'s wind at the tips at the start of its next frame
        (the end sample of its last one), for ``state``, a copy of
        ``other_state``: a copy of a scene then steps as the scene itself
        (a fresh sample at the frame's start is taken at the tips of then,
        not of the last frame's start, and moved a copy 0.1 mm in 2 s). Only
        for the same wind and branches; nothing when ``other`` has none for
        that state."""
        key = other._wind_key
        if key is None or key[0] is not other_state or key[1:] != (other_state.time, other_state.n_steps):
            return
        self._wind[0][:] = other._wind[0]
        self._wind_key = (state, state.time, state.n_steps)

    def substeps(self, dt: float) -> tuple[int, float]:
        plan = self.plan(dt)
        i = int(np.argmax(plan.n_sub))
        return int(plan.n_sub[i]), float(plan.h[i])

    def branch_substeps(self, dt: float) -> int:
        self.plan(dt)
        return self._plan_steps[2]

    def step(self, st: State, dt: float) -> tuple[int, float, int]:
        """One frame; returns (most sub-steps of a tree, its sub-step, branch-steps)."""
        plan = self.plan(dt)
        pk = self.packed
        # the wind at the tips at the start of the frame is the previous frame's
        # end sample, unless the state was not stepped here last
        # (the state itself, not its id: a pickled simulator keeps who is who, not the ids)
        sample0 = self._wind_key is None or self._wind_key[0] is not st or self._wind_key[1:] != (st.time, st.n_steps)
        scr = kernels.Scratch(wind0=self._wind[0], wind1=self._wind[1])
        self._fail[:] = np.nan
        wf = wind_frame(self.wind, st.time, st.time + dt)
        args: tuple[Any, ...]
        if pk.bodies is None:
            args = (pk.branches, pk.planes, pk.params, wf, plan, float(st.time), sample0, st.arrays(), scr,
                    self._fail)
            tree, frame = kernels.aero_tree, kernels.aero_frame
        else:
            args = (pk.branches, pk.planes, pk.params, wf, plan, pk.bodies, self._factors, float(st.time), sample0,
                    st.arrays(), scr, self._fail)
            tree, frame = kernels.full_tree, kernels.full_frame
        if self.model.n_tree == 1:  # on this thread: no pool to wake
            tree(*args, 0)
        else:
            with tree_threads(self.model.n_tree):
                frame(*args)
        if not np.isnan(self._fail).all():
            self._wind_key = None
            raise failure(self.model, self._fail)
        self._wind.reverse()
        n_max, h_min, branch_steps = self._plan_steps
        self._wind_key = (st, st.time + dt, st.n_steps + n_max)
        return n_max, h_min, branch_steps
