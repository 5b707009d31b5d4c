"""The mutable state of the branch dynamics."""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from treesway.dynamics import kernels
from treesway.model import TreeModel

F64 = NDArray[np.float64]


@dataclass
class State:
    """Everything that changes while stepping (``n`` = model.n_branch).

    Attributes:
        time: simulated time, s.
        u: (n, 2) tip displacement in the pre-swing bending axes, m.
        v: (n, 2) its rate, m/s.
        rot: (n, 3, 3) world rotation of each branch (columns: local axes).
        pos: (n, 3) world position of each branch's base, m.
        tip: (n, 3) world position of each tip, m.
        ex, ez: (n, 3) the pre-swing bending axes in the world.
        wind_at: (n, 3) wind at each tip at the last sub-step, m/s.
        load: (n, 3) external load on each branch (wind + force_ext) at the
            end of the last step, N, for both methods;
            :meth:`Simulator.carried_load` adds the subtrees (Eq. 19).
        wood: (n, 3) bare-wood drag on each branch at the last sub-step, N.
        force_ext: (n, 3) extra world force at each tip, N (zero unless a
            caller sets it: a pluck test, an interaction).
        n_steps: dynamics steps taken (sub-steps counted; in a forest, those
            of the tree with the most sub-steps).
        branch_steps: branch sub-steps taken (each tree's sub-steps times
            its branches, summed).
    """

    time: float
    u: F64
    v: F64
    rot: F64
    pos: F64
    tip: F64
    ex: F64
    ez: F64
    wind_at: F64
    load: F64
    wood: F64
    force_ext: F64
    n_steps: int = 0
    branch_steps: int = 0

    def copy(self) -> State:
        return copy.deepcopy(self)

    def arrays(self) -> kernels.Arrays:
        """The state's arrays as the kernels take them (views, not copies)."""
        return kernels.Arrays(self.u, self.v, self.rot, self.pos, self.tip, self.ex, self.ez,
                              self.wind_at, self.wood, self.load, self.force_ext)

    def matrices(self) -> NDArray[np.float32]:
        """(n, 4, 4) float32 world-from-branch-local transforms (column vectors)."""
        n = self.rot.shape[0]
        m = np.zeros((n, 4, 4), np.float32)
        m[:, :3, :3] = self.rot
        m[:, :3, 3] = self.pos
        m[:, 3, 3] = 1.0
        return m


def rest_state(model: TreeModel) -> State:
    """The state at rest (no displacement), kinematics filled in."""
    from .pack import pack_branches

    n = model.n_branch
    z3 = lambda: np.zeros((n, 3))  # noqa: E731
    st = State(time=0.0, u=np.zeros((n, 2)), v=np.zeros((n, 2)), rot=np.zeros((n, 3, 3)), pos=z3(),
               tip=z3(), ex=z3(), ez=z3(), wind_at=z3(), load=z3(), wood=z3(), force_ext=z3())
    kernels.kinematics(pack_branches(model), st.arrays())
    return st
