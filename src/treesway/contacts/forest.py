"""The contact pass of a forest: each tree's own pass, the trees in parallel,
then the pairs between trees (:class:`ForestContacts`); and
:func:`make_contacts`, the pass a model gets."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from treesway.model import TreeModel, stem_links

from .capsules import F64, I64, _cell_size, _on_axis, rest_overlaps
from .kernels import (
    Between,
    Branches,
    Moves,
    Pairs,
    Params,
    Scratch,
    Slots,
    Trees,
    _between_halves,
    _between_pass,
    _between_query,
    _forest_resolve,
    _query_merge,
    _query_prepare,
)
from .params import BETWEEN_SKIN_FACTOR, ContactParams
from .tree import Contacts, _Counts, chain_mass_ratio, plain, pose_of, u_max2


class _BetweenList:
    """One list of pairs between trees (global indices, sorted) with its
    lower bounds, work buffers and counts (:class:`ForestContacts` keeps three:
    the pairs inside each half of the forest and the pairs across)."""

    def __init__(self) -> None:
        self.cand: I64 = np.zeros((0, 2), np.int64)
        self.gap: F64 = np.zeros(0)
        self.lower: F64 = np.zeros(0)
        self.stats = np.zeros(4, np.int64)
        self.pairs_of: tuple[I64, int] = (self.cand, 0)
        self.found = np.empty(0, np.int64)
        self.sized = False
        self.buffers()

    def buffers(self) -> None:
        k = int(self.cand.shape[0])
        if self.found.shape[0] < k or not self.sized:
            k = max(16, 2 * k)
            self.found = np.empty(k, np.int64)
            self.c_pair = np.empty(k, np.int64)
            self.c_n = np.empty((k, 3))
            self.c_err, self.c_s, self.c_t = np.empty(k), np.empty(k), np.empty(k)
            self.sized = True

    def own(self) -> tuple:
        """The list as the kernels take it (:class:`~treesway.contacts.kernels.Pairs`, plain)."""
        return tuple(Pairs(self.cand, self.gap, self.lower, self.stats, self.found, self.c_pair, self.c_n, self.c_err,
                           self.c_s, self.c_t))


class ForestContacts(_Counts):
    """The contact pass of a forest: every tree's own pairs as
    :class:`Contacts` would handle them for that tree alone (its own
    candidate list, rebuilt when *its* branches have moved past the skin),
    the trees in parallel; then the pairs between trees, from a list of the
    branches near another tree's crown (:data:`BETWEEN_SKIN_FACTOR`). The
    result does not depend on the thread count. Same attributes and
    :meth:`resolve` as :class:`Contacts` (the counts summed over the lists)."""

    def __init__(self, model: TreeModel, params: ContactParams | None = None, fix_roots: bool = True,
                 whole_chains: bool = False, bend_limit: float | None = None):
        self.model = model
        self.params = (params or ContactParams()).validated()
        self.fix_roots = bool(fix_roots)
        self.whole_chains = bool(whole_chains)
        n, nt = model.n_branch, model.n_tree
        self._bs = np.ascontiguousarray(model.tree_branch_start, np.int64)
        self._tree_of = np.ascontiguousarray(model.branch_tree, np.int64)
        parent = np.ascontiguousarray(model.branch_parent, np.int64)
        self._parent = parent
        # each tree's parents as indices into its own slice (every parent is in its child's tree)
        self._local_parent = np.where(parent >= 0, parent - self._bs[self._tree_of], -1).astype(np.int64)
        self._depth = np.ascontiguousarray(model.branch_depth, np.int64)
        self._radius = np.ascontiguousarray(model.branch_radius, np.float64)
        self._base0 = np.ascontiguousarray(model.branch_base, np.float64)
        self._tip0 = np.ascontiguousarray(model.branch_tip, np.float64)
        self._length = np.ascontiguousarray(model.branch_length, np.float64)
        self._mass = np.ascontiguousarray(model.branch_eff_mass, np.float64)
        self._rel_rot = np.ascontiguousarray(model.branch_rel_rot, np.float64)
        self._attach = np.ascontiguousarray(model.branch_attach, np.float64)
        self.rest_overlaps = rest_overlaps(model)
        p = self.params
        self._reach = p.gap_m + p.skin_m
        self._b_skin = BETWEEN_SKIN_FACTOR * p.skin_m
        self._b_reach = p.gap_m + self._b_skin
        b = self._bs
        self._cell = np.array([_cell_size(self._base0[b[t]:b[t + 1]], self._tip0[b[t]:b[t + 1]],
                                          self._radius[b[t]:b[t + 1]], self._reach) for t in range(nt)])
        self._b_cell = _cell_size(self._base0, self._tip0, self._radius, self._b_reach)
        z3 = lambda: np.zeros((n, 3))  # noqa: E731
        # each tree's list in its slot of these (cs[t]:cs[t] + cap[t], count[t] used), local indices
        self._cap = np.zeros(nt, np.int64)
        self._cs = np.zeros(nt + 1, np.int64)
        self._count = np.zeros(nt, np.int64)
        self._need = np.zeros(nt, np.int64)
        self._n_found = np.zeros(nt, np.int64)
        self._tree_rebuilds = np.zeros(nt, np.int64)
        self._stats = np.zeros((nt, 4), np.int64)
        self._phase = np.zeros(nt, np.int64)
        self._first_of = np.ones(nt, np.bool_)
        self._cand: I64 = np.zeros((0, 2), np.int64)
        self._cand_gap: F64 = np.zeros(0)
        self._lower: F64 = np.zeros(0)
        self._found: I64 = np.zeros(0, np.int64)
        self._found_pairs: I64 = np.zeros((0, 2), np.int64)
        self._slots(np.zeros(nt, np.int64))
        self._ref_base, self._ref_tip = z3(), z3()
        self._prev_base, self._prev_tip = z3(), z3()
        self._grow, self._step, self._still = np.zeros(n), np.zeros(n), np.zeros(n)
        self._du = np.zeros((n, 2))
        self._changed = np.zeros(n, np.bool_)
        # the lists between trees (global indices): inside the forest's west half, its east half (those two
        # in parallel: their trees are disjoint), and across
        x = self._base0[self._bs[:-1], 0] if nt else np.zeros(0)
        self._half = (x >= np.median(x)).astype(np.int64) if nt else np.zeros(0, np.int64)
        self._lists = [_BetweenList(), _BetweenList(), _BetweenList()]
        self.split_halves = True  # (False: one serial list, for comparison)
        self._b_ref_base, self._b_ref_tip = z3(), z3()
        self._b_prev_base, self._b_prev_tip = z3(), z3()
        self._b_snap_base, self._b_snap_tip = z3(), z3()
        self._b_grow, self._b_step, self._b_g = np.zeros(n), np.zeros(n), np.zeros(n)
        self._b_top = np.zeros((nt, 4))
        self._b_moved = np.zeros(n)
        self._b_rebuilds = 0
        self._tips_only = _on_axis(model)  # how far a tree moved, from its tips alone
        ratio = chain_mass_ratio(self.whole_chains)
        # the kernels' static groups (plain tuples, see treesway.contacts.kernels)
        self._moves, self._branches, self._forest, self._prm, self._prm_between, self._scratch = plain(
            Moves(self._ref_base, self._ref_tip, self._prev_base, self._prev_tip, self._grow, self._step),
            Branches(self._local_parent, self._depth, self._rel_rot, self._attach, self._length, self._radius,
                     self._mass, self._base0, self._tip0, stem_links(model)),
            Trees(self._bs, self._tree_of, parent),
            Params(0.5 * p.skin_m, self._reach, p.gap_m, self.fix_roots, p.iterations, p.friction, ratio,
                   self._tips_only, True, u_max2(bend_limit)),
            Params(0.5 * self._b_skin, self._b_reach, p.gap_m, self.fix_roots, p.iterations, p.friction, ratio,
                   self._tips_only, False, u_max2(bend_limit)),
            Scratch(self._du, self._changed, self._still))
        self.n_contacts_between = 0
        self._started = False
        self._zero_counts()

    # -- bookkeeping ------------------------------------------------------------------

    @property
    def rebuilds(self) -> int:
        return int(self._tree_rebuilds.sum()) + self._b_rebuilds

    @property
    def n_candidates(self) -> int:
        return int(self._count.sum()) + sum(int(lst.cand.shape[0]) for lst in self._lists)

    @property
    def between_candidates(self) -> I64:
        """(p, 2) the candidate pairs between trees now (forest indices)."""
        return np.concatenate([lst.cand for lst in self._lists]).astype(np.int64)

    @property
    def pairs(self) -> I64:
        """(n_contacts, 2) the pairs of branches in contact at the last :meth:`resolve`, sorted."""
        parts = []
        for t in range(self.model.n_tree):
            s0, k = int(self._cs[t]), int(self._n_found[t])
            if k:
                parts.append(self._found_pairs[s0:s0 + k])
        for lst in self._lists:
            cand, k = lst.pairs_of
            if k:
                parts.append(cand[lst.found[:k]])
        if not parts:
            return np.zeros((0, 2), np.int64)
        out: I64 = np.concatenate(parts).astype(np.int64)
        return out[np.lexsort((out[:, 1], out[:, 0]))]

    def _slots(self, cap: I64) -> None:
        """Give tree t a slot of ``cap[t]`` pairs (keeping each tree's list)."""
        cs = np.zeros(cap.shape[0] + 1, np.int64)
        np.cumsum(cap, out=cs[1:])
        total = int(cs[-1])
        cand, found, pairs = np.zeros((total, 2), np.int64), np.zeros(total, np.int64), np.zeros((total, 2), np.int64)
        gap, lower = np.zeros(total), np.zeros(total)
        if self._cap.sum():
            for t in range(cap.shape[0]):
                a, b = int(self._cs[t]), int(cs[t])
                m, k = int(self._count[t]), int(self._n_found[t])
                cand[b:b + m] = self._cand[a:a + m]
                gap[b:b + m] = self._cand_gap[a:a + m]
                lower[b:b + m] = self._lower[a:a + m]
                found[b:b + k] = self._found[a:a + k]
                pairs[b:b + k] = self._found_pairs[a:a + k]
        self._cand, self._cand_gap, self._lower, self._found, self._found_pairs = cand, gap, lower, found, pairs
        self._c_pair = np.zeros(total, np.int64)
        self._c_n, self._c_err, self._c_s, self._c_t = np.zeros((total, 3)), np.zeros(total), np.zeros(total), \
            np.zeros(total)
        self._cap = cap.astype(np.int64)
        self._cs = cs
        self._slot_args, self._pairs = plain(
            Slots(self._cs, self._cap, self._count, self._need, self._n_found, self._found_pairs, self._tree_rebuilds,
                  self._cell, self._first_of, self._phase),
            Pairs(self._cand, self._cand_gap, self._lower, self._stats, self._found, self._c_pair, self._c_n,
                  self._c_err, self._c_s, self._c_t))

    def _query(self, st, query: NDArray[np.bool_], first: bool) -> None:
        """List again the pairs between trees that involve a tree marked in
        ``query`` (those within the skin's reach, each branch's box grown by
        its step in this frame before the frame's first pass -- pairs that
        passed through each other -- and, for the other trees' branches, by
        how far they have moved since their own query, so that the pairs not
        listed stay the skin away less the two branches' moves); those trees'
        moves count from now."""
        from treesway.threads import tree_threads

        g = self._b_g
        _query_prepare(query, first, self._b_step, self._b_moved, self._bs, st.pos, st.tip, self._b_ref_base,
                       self._b_ref_tip, g)
        with tree_threads(int(query.sum())):
            new, new_gap, new_lower = _between_query(st.pos, st.tip, self._radius, self._tree_of, self._bs, query,
                                                     self._b_reach, self._b_cell, g, self._base0, self._tip0,
                                                     self.params.gap_m)
        kind = self._half[self._tree_of[new[:, 0]]] + self._half[self._tree_of[new[:, 1]]]
        kind = np.where(kind == 1, 2, kind // 2) if self.split_halves else np.full(len(new), 2)  # 0, 1: in a half
        for k, lst in enumerate(self._lists):
            mine = kind == k
            lst.cand, lst.gap, lst.lower = _query_merge(lst.cand, lst.gap, lst.lower,
                                                        np.ascontiguousarray(new[mine]), new_gap[mine],
                                                        new_lower[mine], query, self._tree_of)
            lst.buffers()
        self._b_top[query] = 0.0
        self._b_rebuilds += 1

    # -- the pass ---------------------------------------------------------------------

    def _trees(self, pose: tuple, between: tuple, velocities: bool, todo: I64) -> None:
        from treesway.threads import tree_threads

        with tree_threads(int(todo.shape[0])):
            _forest_resolve(todo, self._slot_args, self._pairs, self._moves, self._branches, self._forest, self._prm,
                            pose, self._scratch, between, velocities)

    def resolve(self, state, velocities: bool = True) -> int:
        """Resolve the contacts of ``state`` in place (see :meth:`Contacts.resolve`);
        returns the number of contacts."""
        from treesway.threads import tree_threads

        st = state
        nt = self.model.n_tree
        if not self._started:
            far = 1e6  # every list is built at the first pass: its build pose is "far away"
            for prev, ref, now in ((self._prev_base, self._ref_base, st.pos), (self._prev_tip, self._ref_tip, st.tip),
                                   (self._b_prev_base, self._b_ref_base, st.pos),
                                   (self._b_prev_tip, self._b_ref_tip, st.tip)):
                prev[:] = now
                ref[:] = now + far
            self._started = True
        self._stats[:, 0:2] = 0
        self._n_found[:] = 0
        pose = pose_of(st)
        between = tuple(Between(self._b_ref_base, self._b_ref_tip, self._b_prev_base, self._b_prev_tip, self._b_grow,
                                self._b_step, self._b_snap_base, self._b_snap_tip, self._b_top, self._b_moved))
        todo = np.arange(nt, dtype=np.int64)
        self._first_of[:] = True
        self._phase[:] = 0
        self._trees(pose, between, velocities, todo)
        while self._phase.any():  # a rebuilt list outgrew its slot: more room, and those trees again
            todo = np.flatnonzero(self._phase).astype(np.int64)
            cap = self._cap.copy()
            cap[todo] = 2 * self._need[todo] + 16
            self._slots(cap)
            self._first_of[:] = False
            self._first_of[todo] = self._phase[todo] == 1
            self._phase[:] = 0
            self._trees(pose, between, velocities, todo)
        # the pairs between trees
        first = True
        half = 0.5 * self._b_skin
        for _ in range(8):
            col = self._b_top[:, 2 if first else 0]
            two = np.sort(col)[-2:] if nt > 1 else np.zeros(2)
            if two.sum() <= 2.0 * half:  # no two trees' moves add up to the skin: the list holds
                m1, m2 = np.sort(self._b_top[:, 0])[-2:][::-1]
                shared: tuple[Any, ...] = (between, self._branches, self._forest, self._prm_between, pose,
                                           self._scratch, float(m1), float(m2), velocities, first)
                west, east, across = self._lists
                with tree_threads(2):
                    _between_halves(west.own(), east.own(), *shared)
                _between_pass(across.own(), *shared)
                if first:  # (a pass's contacts: its stats[0])
                    for lst in self._lists:
                        lst.pairs_of = (lst.cand, int(lst.stats[0]))
                    self.n_contacts_between = sum(int(lst.stats[0]) for lst in self._lists)
                first = False
                if not any(lst.stats[3] for lst in self._lists):
                    break
                query = np.ones(nt, np.bool_)  # the projection moved a branch past the skin (rare): all again
            else:  # the trees whose branches moved half the skin (at least one of the two that add up to it)
                query = col >= half
            self._query(st, query, first)
        # the next frame's "pose after the last pass between trees"
        self._b_prev_base, self._b_snap_base = self._b_snap_base, self._b_prev_base
        self._b_prev_tip, self._b_snap_tip = self._b_snap_tip, self._b_prev_tip
        self.n_contacts = int(self._stats[:, 0].sum()) + sum(int(lst.stats[0]) for lst in self._lists)
        self.n_crossings = int(self._stats[:, 1].sum()) + sum(int(lst.stats[1]) for lst in self._lists)
        self.total_contacts += self.n_contacts
        self.solve_rounds = int(self._stats[:, 2].sum()) + sum(int(lst.stats[2]) for lst in self._lists)
        self.max_candidates = max(self.max_candidates, self.n_candidates)
        return self.n_contacts


def make_contacts(model: TreeModel, params: ContactParams | None = None, fix_roots: bool = True,
                  whole_chains: bool = False, bend_limit: float | None = None) -> Contacts | ForestContacts:
    """The contact pass for a model: :class:`Contacts` for one tree,
    :class:`ForestContacts` for a forest (``whole_chains``, ``bend_limit``:
    see :class:`Contacts`; the Simulator sets them for the ``full`` model)."""
    if model.n_tree > 1:
        return ForestContacts(model, params, fix_roots, whole_chains, bend_limit)
    return Contacts(model, params, fix_roots, whole_chains, bend_limit)
