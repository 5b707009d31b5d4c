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


class Expander:
    """The full model's state from its reduced skeleton's (``reduced``)."""

    def __init__(self, reduced: Reduced):
        self.reduced = reduced
        full = reduced.full
        self.index = np.full(full.n_branch, -1, np.int64)
        self.index[reduced.keep] = np.arange(reduced.keep.shape[0])
        self.owner = np.ascontiguousarray(reduced.owner, np.int64)
        self._branches = pack_branches(full)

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

    def push_forces(self, full: State, red: State) -> None:
        """The external forces a caller set on the full state (a pull) onto
        the reduced one: a pruned twig's on the kept branch it rides on."""
        if not full.force_ext.any():
            if red.force_ext.any():
                red.force_ext[:] = 0.0
            return
        red.force_ext[:] = 0.0
        np.add.at(red.force_ext, self.owner, full.force_ext)
