"""The contact pass of one tree (or of a forest taken as one tree, with one
candidate list over all its branches): :class:`Contacts`."""

from __future__ import annotations

import math

import numpy as np

from treesway.model import TreeModel, stem_links

from .capsules import F64, I64, _cell_size, _on_axis, rest_overlaps
from .kernels import Branches, Moves, Pairs, Params, Scratch, _contact_pass, _tree_build
from .params import CHAIN_MASS_RATIO, ContactParams


def chain_mass_ratio(whole_chains: bool) -> float:
    """The pass's ``Params.mass_ratio``: 0 (no chain stops below the fork)
    with ``whole_chains``, else :data:`CHAIN_MASS_RATIO`."""
    return 0.0 if whole_chains else CHAIN_MASS_RATIO


def u_max2(bend_limit: float | None) -> float:
    """The kernels' ``Params.u_max2`` for a bend limit in rad (None: none)."""
    if bend_limit is None or not math.isfinite(bend_limit):
        return 1e300
    return float(bend_limit) ** 2


def plain(*groups: tuple) -> tuple[tuple, ...]:
    """The named groups of a kernel's arguments as plain tuples, the form
    they are handed over in (see :mod:`~treesway.contacts.kernels`)."""
    return tuple(tuple(g) for g in groups)


def pose_of(state) -> tuple:
    """The :class:`~treesway.contacts.kernels.Pose` of a state, as a plain tuple (in its field order)."""
    return (state.u, state.v, state.rot, state.pos, state.tip, state.ex, state.ez)


class _Counts:
    """The counts a contact pass reports (see :class:`Contacts`), zero at the start."""

    def _zero_counts(self) -> None:
        self.n_contacts = 0
        self.n_crossings = 0
        self.max_candidates = 0
        self.total_contacts = 0
        self.solve_rounds = 0


class Contacts(_Counts):
    """The contact pass of one model (see the module docstring).

    Args:
        model: the tree or forest.
        params: the :class:`ContactParams`. Default ``ContactParams()``.
        fix_roots: the roots (trunks) are held, so contact never moves them.
            Default True.
        whole_chains: each contact moves the two chains all the way to the
            fork they share (True: what the ``full`` model needs, its
            branches' inertia coupled with their ancestors'), instead of
            stopping each chain at the first branch :data:`CHAIN_MASS_RATIO`
            times heavier than the lighter branch in contact (False: the
            ``paper`` model's pass, as recorded). Default False.
        bend_limit: the largest bend ``|u| / L`` a contact may push a joint
            to, rad (the ``full`` model's clamp below its bend limit, which
            the Simulator passes: a joint pushed past it left the dynamics'
            stiffening beyond its pole, and the tree tore); None or inf: no
            limit. Default None.

    Attributes:
        rest_overlaps: (p, 2) int64 pairs of branches that overlap at rest
            (not at a joint); they are left out of contact. The generator
            leaves none; a tree file or a dense forest may have some.
        n_contacts: contacts resolved at the last :meth:`resolve` (see :attr:`pairs`).
        n_crossings: of those, pairs that had passed through each other within the frame.
        rebuilds: candidate lists built so far.
        n_candidates: pairs in the current candidate list.
        max_candidates: the longest candidate list so far.
        total_contacts: contacts resolved over all calls (a pair in contact
            for ten frames counts ten).
        solve_rounds: projection rounds over all calls (one per frame with
            contacts, more when the exact pose still had a pair too close).
    """

    def __init__(self, model: TreeModel, params: ContactParams | None = None, fix_roots: bool = True,
                 whole_chains: bool = False, bend_limit: float | None = None):
        self.model = model
        self.params = (params or ContactParams()).validated()
        self.fix_roots = bool(fix_roots)
        self.whole_chains = bool(whole_chains)
        self._u_max2 = u_max2(bend_limit)
        self._parent = np.ascontiguousarray(model.branch_parent, np.int64)
        self._depth = np.ascontiguousarray(model.branch_depth, np.int64)
        self._radius = np.ascontiguousarray(model.branch_radius, np.float64)
        self._base0 = np.ascontiguousarray(model.branch_base, np.float64)
        self._tip0 = np.ascontiguousarray(model.branch_tip, np.float64)
        self._length = np.ascontiguousarray(model.branch_length, np.float64)
        self._mass = np.ascontiguousarray(model.branch_eff_mass, np.float64)
        self.rest_overlaps = rest_overlaps(model)
        self.tips_only = _on_axis(model)  # how far the branches moved, from their tips alone
        self.follow_lean = True  # the list's reference turns after the whole tree (kernels._follow_lean)
        self._reach = self.params.gap_m + self.params.skin_m
        self._cell = _cell_size(self._base0, self._tip0, self._radius, self._reach)
        self._cand = np.zeros((0, 2), np.int64)
        self._cand_gap = np.zeros(0)
        self._lower = np.zeros(0)  # a lower bound of each candidate's distance, m
        n = model.n_branch
        self._ref_base, self._ref_tip = np.zeros((n, 3)), np.zeros((n, 3))  # pose of the last build
        self._prev_base, self._prev_tip = np.zeros((n, 3)), np.zeros((n, 3))  # pose after the last pass
        self._started = False
        self._still = np.zeros(n)
        self._grow = np.zeros(n)  # each branch's step in the frame of the last build, m
        self._stats = np.zeros(4, np.int64)
        self._found = np.empty(0, np.int64)
        self._c_pair = np.empty(0, np.int64)
        self._c_n, self._c_err, self._c_s, self._c_t = np.empty((0, 3)), np.empty(0), np.empty(0), np.empty(0)
        self._du = np.zeros((n, 2))
        self._changed = np.zeros(n, np.bool_)
        self._step = np.zeros(n)  # how far each branch has moved since the last pass, m
        self._pairs_of = (self._cand, 0)
        self._arguments()
        self.rebuilds = 0
        self._zero_counts()

    @property
    def n_candidates(self) -> int:
        return int(self._cand.shape[0])

    @property
    def pairs(self) -> I64:
        """(n_contacts, 2) the pairs of branches in contact at the last :meth:`resolve`."""
        cand, n = self._pairs_of
        return cand[self._found[:n]]

    def _rebuild(self, base: F64, tip: F64, grow: F64) -> None:
        # the list must hold the pairs that can touch before the next rebuild
        # (the skin), and the pairs that may have passed through each other in
        # this frame (each pair's two steps since the last pass, ``grow``)
        self._cand, self._cand_gap, self._lower = _tree_build(base, tip, self._radius, self._parent, self._reach,
                                                              self._cell, grow, self._base0, self._tip0,
                                                              self.params.gap_m)
        self._ref_base[:] = base
        self._ref_tip[:] = tip
        self._grow[:] = grow
        self.rebuilds += 1
        self.max_candidates = max(self.max_candidates, self.n_candidates)
        if self._found.shape[0] < self.n_candidates:
            k = 2 * self.n_candidates
            self._found, self._c_pair = np.empty(k, np.int64), np.empty(k, np.int64)
            self._c_n, self._c_err, self._c_s, self._c_t = np.empty((k, 3)), np.empty(k), np.empty(k), np.empty(k)
        self._arguments()

    def _arguments(self) -> None:
        """The pass's groups of arguments (:mod:`~treesway.contacts.kernels`),
        built again when the list is rebuilt (or ``tips_only`` or ``follow_lean`` is changed)."""
        p, m = self.params, self.model
        self._list, self._moves, self._branches, self._prm = plain(
            Pairs(self._cand, self._cand_gap, self._lower, self._stats, self._found, self._c_pair, self._c_n,
                  self._c_err, self._c_s, self._c_t),
            Moves(self._ref_base, self._ref_tip, self._prev_base, self._prev_tip, self._grow, self._step),
            Branches(self._parent, self._depth, m.branch_rel_rot, m.branch_attach, self._length, self._radius,
                     self._mass, self._base0, self._tip0, stem_links(m)),
            Params(0.5 * p.skin_m, self._reach, p.gap_m, self.fix_roots, p.iterations, p.friction,
                   chain_mass_ratio(self.whole_chains), self.tips_only, self.follow_lean, self._u_max2))
        self._scratch = tuple(Scratch(self._du, self._changed, self._still))

    def resolve(self, state, velocities: bool = True) -> int:
        """Resolve the contacts of ``state`` (a :class:`~treesway.dynamics.State`)
        in place: its ``u`` (and with ``velocities`` its ``v``) change and the
        pose (``rot``, ``pos``, ``tip``, ``ex``, ``ez``) of the branches that
        moved and their subtrees is recomputed. Returns the number of contacts."""
        st = state
        if not self._started:
            self._prev_base[:] = st.pos
            self._prev_tip[:] = st.tip
            self._rebuild(st.pos, st.tip, self._still)
            self._started = True
        first = True
        pose = pose_of(st)
        for _ in range(6):
            n = _contact_pass(self._list, self._moves, self._branches, self._prm, pose, self._scratch, velocities,
                              first)
            if n >= 0:
                if first:
                    self._pairs_of = (self._cand, n)  # the pairs are listed when asked for
                first = False
                if not self._stats[3]:
                    break
            # a rebuild before the frame's first call covers this frame's steps (the
            # kernel wrote them in _step); after it, the projection's only
            self._rebuild(st.pos, st.tip, self._step if first else self._still)
        self.n_contacts = int(self._stats[0])
        self.n_crossings = int(self._stats[1])
        self.total_contacts += self.n_contacts
        self.solve_rounds = int(self._stats[2])
        return self.n_contacts
