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


STATE_SHAPES = {"u": (2,), "v": (2,), "rot": (3, 3), "pos": (3,), "tip": (3,), "ex": (3,), "ez": (3,),
                "wind_at": (3,), "load": (3,), "wood": (3,), "force_ext": (3,)}
"""Each array of a :class:`State`: its shape after the branch count."""


def check_state(state: object, model: TreeModel, name: str = "state") -> State:
    """``state`` if it is a :class:`State` of ``model`` (every array of
    ``(n_branch, ...)``; one of another dtype or layout is replaced by its
    float64 C-contiguous copy, as the kernels take it), else
    ParameterError naming the first array that is not, or is read-only (a
    state of another tree failed at the first step with numpy's broadcast
    error)."""
    from treesway.validate import ParameterError

    if not isinstance(state, State):
        raise ParameterError(f"{name}: expected a State (treesway.rest_state(model), or a simulator's .state), got "
                             f"{type(state).__name__}")
    n = model.n_branch
    for field, tail in STATE_SHAPES.items():
        a = getattr(state, field)
        if not isinstance(a, np.ndarray) or a.shape != (n, *tail):
            got = f"shape {a.shape}" if isinstance(a, np.ndarray) else type(a).__name__
            hint = f" (a state of a tree of {a.shape[0]} branches?)" if isinstance(a, np.ndarray) and a.ndim and \
                a.shape[1:] == tail else ""
            raise ParameterError(f"{name}: {field} has {got}, expected {(n, *tail)} for the {n} branches of "
                                 f"{model.name!r}{hint}")
        if a.dtype != np.float64 or not a.flags.c_contiguous:  # (np.load's float32, a Fortran-order copy)
            setattr(state, field, np.ascontiguousarray(a, np.float64))  # stepped as the kernels take it
        elif not a.flags.writeable:
            raise ParameterError(f"{name}: {field} is read-only; the simulator steps the state in place "
                                 "(state.copy() gives a writable one)")
    return state


def rest_state(model: TreeModel) -> State:
    """The state at rest (no displacement), kinematics filled in."""
    from .pack import pack_branches

    n = model.n_branch
    z3 = lambda: np.zeros((n, 3))  # noqa: E731
    st = State(time=0.0, u=np.zeros((n, 2)), v=np.zeros((n, 2)), rot=np.zeros((n, 3, 3)), pos=z3(),
               tip=z3(), ex=z3(), ez=z3(), wind_at=z3(), load=z3(), wood=z3(), force_ext=z3())
    kernels.kinematics(pack_branches(model), st.arrays())
    return st
