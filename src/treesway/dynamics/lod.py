"""Motion level of detail, the dynamics' side: a reduced skeleton
(:func:`treesway.trees.lod.reduce`) steps, and :class:`Expander` poses the
full tree from it every frame (the kept branches as the reduced tree has
them, the pruned twigs at rest on them), so that the renderer, the leaves and
the exporters read a full tree's state as ever."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from treesway.threads import tree_threads
from treesway.trees.lod import Reduced

from . import kernels
from .pack import pack_branches
from .state import State, rest_state

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

BLEND_S = 0.5
"""Default time over which a tree that is reduced eases its pruned twigs'
own bend to rest (:class:`Fade`), s: a little more than the renderer's
12-frame dissolve at 30 frames/s."""


def fade_weight(s: F64 | float) -> F64:
    """The share of the bend left at ``s`` (0 at the switch .. 1 at the end of
    the fade): ``1 - smoothstep(s)``, 1 before and 0 after, with zero slope
    at both ends."""
    x = np.clip(np.asarray(s, np.float64), 0.0, 1.0)
    return 1.0 - x * x * (3.0 - 2.0 * x)


class Fade:
    """The pruned twigs' own bend at a switch to a reduced skeleton, eased to
    rest over ``duration`` s: at time ``t`` a pruned twig ``rows[k]`` is bent
    by ``fade_weight((t - start) / duration) u0[k]`` on the branch it rides
    on (its rate the weight's rate times ``u0[k]``), so the frame of the
    switch shows each twig where it was and none jumps. Display only: the
    reduced skeleton steps as without it, and once the fade is over the full
    state is the one without it, bit for bit.

    Attributes:
        rows: (n,) full-model indices of the pruned twigs that were bent.
        u0: (n, 2) their bend at the switch, m (``State.u``).
        start: the time of the switch, s. ``duration``: the fade's length, s (> 0).
    """

    def __init__(self, rows: I64, u0: F64, start: float, duration: float):
        self.rows = rows
        self.u0 = u0
        self.start = float(start)
        self.duration = float(duration)

    @classmethod
    def at_switch(cls, full: State, pruned: NDArray[np.bool_], duration: float) -> Fade | None:
        """The fade of the twigs ``pruned`` (n_full bools) from the state
        ``full`` (before its pruned rows are set to rest); None when none of
        them is bent or ``duration`` is 0."""
        if duration <= 0.0:
            return None
        rows = np.flatnonzero(pruned & (full.u != 0.0).any(axis=1)).astype(np.int64)
        if rows.shape[0] == 0:
            return None
        return cls(rows, full.u[rows].copy(), full.time, duration)

    def apply(self, full: State, t: float) -> bool:
        """Set the fading twigs' bend and rate in ``full`` for time ``t``
        (before :meth:`Expander.expand` poses them). Returns False once the
        fade is over (the rows then at rest: 0)."""
        s = (t - self.start) / self.duration
        if s >= 1.0:
            full.u[self.rows] = 0.0
            full.v[self.rows] = 0.0
            return False
        x = min(max(s, 0.0), 1.0)
        full.u[self.rows] = float(fade_weight(x)) * self.u0
        full.v[self.rows] = (-6.0 * x * (1.0 - x) / self.duration) * self.u0
        return True


class Expander:
    """The full model's state from its reduced skeleton's (``reduced``)."""

    def __init__(self, reduced: Reduced):
        self.reduced = reduced
        full = reduced.full
        self.index = np.full(full.n_branch, -1, np.int64)
        self.index[reduced.keep] = np.arange(reduced.keep.shape[0])
        self.owner = np.ascontiguousarray(reduced.owner, np.int64)
        self._branches = pack_branches(full)
        self._ride_rows: NDArray | None = None  # the rows of the last tips() (a copy) and their offsets
        self._ride: tuple = ()

    def reduce_state(self, full: State) -> State:
        """The reduced skeleton's state from a full state (its kept branches'
        swing and wind; a pruned twig's loads on the branch it rides on, its
        own swing dropped), posed."""
        red = rest_state(self.reduced.model)
        keep = self.reduced.keep
        red.u[:] = full.u[keep]
        red.v[:] = full.v[keep]
        red.wind_at[:] = full.wind_at[keep]
        for mine, theirs in ((red.load, full.load), (red.wood, full.wood), (red.force_ext, full.force_ext)):
            mine[:] = 0.0  # a pruned twig's on the branch it rides on
            np.add.at(mine, self.owner, theirs)
        red.time, red.n_steps, red.branch_steps = full.time, full.n_steps, full.branch_steps
        kernels.kinematics(pack_branches(self.reduced.model), red.arrays())
        return red

    def full_state(self, red: State) -> State:
        """A new full state posed from ``red``."""
        st = rest_state(self.reduced.full)
        self.rest_pruned(st)
        self.expand(red, st)
        return st

    @property
    def pruned(self) -> NDArray[np.bool_]:
        """(n_full,) bool: the branches the reduced skeleton takes off."""
        return self.index < 0

    def rest_pruned(self, full: State) -> None:
        """Zero the pruned twigs' swing, rate and loads in ``full`` (what
        :meth:`expand` then leaves as it is)."""
        gone = self.index < 0
        for a in (full.u, full.v, full.load, full.wood):
            a[gone] = 0.0

    def expand(self, red: State, out: State) -> None:
        """Pose ``out`` (the full model's state, its pruned rows at rest:
        :meth:`rest_pruned`) from ``red`` in place."""
        with tree_threads(self.reduced.full.n_tree):
            kernels.expand_pose(self._branches, out.arrays(), red.arrays(), self.index, self.owner)
        out.time, out.n_steps, out.branch_steps = red.time, red.n_steps, red.branch_steps

    def tips(self, red: State, rows: NDArray, out: F64 | None = None) -> F64:
        """(k, 3) the full model's tips of the branches ``rows`` with the
        reduced state ``red`` and every pruned twig at rest on the kept branch
        it rides on: a kept branch's tip is its reduced row's; a pruned twig's
        is ``pos + rot c`` of that kept branch, ``c`` its tip's rest offset in
        the kept branch's frame (made once for each ``rows`` asked for). What
        :meth:`expand` poses, to rounding, without posing the other branches.
        ``out``: a (k, 3) float64 array to write them into (a forest's frame:
        a fresh 30 MB array a frame costs its page faults)."""
        return self.ride_tips(red, self.ride_for(rows), out)

    def ride_for(self, rows: NDArray) -> tuple[I64, NDArray[np.bool_], F64]:
        """:meth:`ride_of` ``rows``, kept for the next call with the same rows."""
        rows = np.asarray(rows)
        seen = self._ride_rows
        if seen is None or seen.dtype != rows.dtype or seen.shape != rows.shape or not np.array_equal(seen, rows):
            # (a compare, 0.4-2 ms for a forest's 1.2 M rows: hashing them took 2.7 ms a frame;
            # Scene.tip_reader checks its rows once)
            self._ride = self.ride_of(rows.astype(np.int64))
            self._ride_rows = rows.copy()
        return self._ride

    def ride_tips(self, red: State, ride: tuple[I64, NDArray[np.bool_], F64], out: F64 | None = None) -> F64:
        """:meth:`tips` of the rows ``ride`` was made for (:meth:`ride_of`)."""
        own, kept, c = ride
        if out is None:
            out = np.empty((own.shape[0], 3))
        with tree_threads(self.reduced.full.n_tree, chunk=0):  # many equal rows: equal shares
            kernels.ride_tips(own, kept, c, red.pos, red.rot, red.tip, out)
        return out

    def ride_of(self, rows: I64) -> tuple[I64, NDArray[np.bool_], F64]:
        """What :meth:`ride_tips` needs for the full model's branches ``rows``
        (int64 indices): each row's kept branch (a reduced index), whether it
        is kept itself, and a pruned tip's rest offset in its kept branch's
        frame, m."""
        full = self.reduced.full  # its rest pose: each branch's frame, base and tip
        own = np.ascontiguousarray(self.owner[rows])
        kept = np.ascontiguousarray(self.index[rows] >= 0)
        k = self.reduced.keep[own]  # the kept branches, full indices
        c = np.einsum("nji,nj->ni", full.branch_frame[k], full.branch_tip[rows] - full.branch_base[k])
        return own, kept, np.ascontiguousarray(c)  # (rot^T (tip - base))

    def push_forces(self, full: State, red: State, full_seen: bool = True) -> None:
        """The external forces a caller set on the full state (a pull) onto
        the reduced one: a pruned twig's on the kept branch it rides on.
        ``full_seen`` False: the caller knows that nobody could have set any
        on ``full`` (it is not read)."""
        if not full_seen or not full.force_ext.any():
            if red.force_ext.any():
                red.force_ext[:] = 0.0
            return
        red.force_ext[:] = 0.0
        np.add.at(red.force_ext, self.owner, full.force_ext)
