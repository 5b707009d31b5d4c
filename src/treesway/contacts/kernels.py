"""The compiled unit of the contact pass: every numba kernel of
:mod:`treesway.contacts`, in this one file (numba's on-disk cache does not
notice edits to a jitted function in another file, so no kernel here calls a
jitted function of another file, and this module imports nothing of
treesway's but the constants it hands on unchanged).

The Python around them: :mod:`~treesway.contacts.capsules` (the capsule
queries), :mod:`~treesway.contacts.tree` (the pass of one tree) and
:mod:`~treesway.contacts.forest` (the pass of a forest).

The kernels of the pass take a few named groups of arrays instead of long
positional lists, as ``dynamics/kernels.py`` does (module-level NamedTuples):

- :class:`Branches`  static per-branch arrays (topology, rest pose, radius, mass);
- :class:`Params`    the scalars of a pass;
- :class:`Pose`      the state arrays the pass reads and writes;
- :class:`Pairs`     a candidate list, its counts and its contacts' work buffers;
- :class:`Moves`     the poses a list measures the branches' moves from;
- :class:`Scratch`   per-branch work arrays;
- :class:`Trees`     a forest's trees (where each starts, each branch's tree);
- :class:`Between`   the moves of the list between trees, and what each tree's pass hands it;
- :class:`Slots`     each tree's list in its slot of a forest's arrays, and the per-tree counts.

**Handed over as plain tuples.** numba types a NamedTuple argument of a call
from Python several times slower than a plain tuple of the same arrays (about
0.5 us more each: on the paper tree in the paper's wind, 15 % of a frame's
contact pass), so the Python side hands each group over as a plain tuple
(``tuple(group)``, in the group's field order) and a kernel called from
Python names its groups again on entry (``lst = Pairs(*lst)``, free in
compiled code); kernels pass them on to each other named.

**Groups cost a little inside too.** A compiled call passes every array of a
group (numba flattens it into the call's arguments) and takes a reference to
each array it reads from one, so the helpers that run several times a pass
and read few of a group's arrays (:func:`_narrow`, :func:`_round_narrow`,
:func:`_pose_changed`) take those arrays themselves: with whole groups the
pass of the paper tree took about 10 % longer. What is left, about 1 us a
call of a pass, is the price of the groups.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit, prange

from .params import BETWEEN_ROUNDS, MAX_TURN

# fast math without reassociation (as in treesway/dynamics/kernels.py): with it, this
# code compiled in one process and loaded from numba's cache in another could
# round differently, and a bake on Dask workers would differ from the same
# bake in one process
FASTMATH = {"nsz", "arcp", "contract", "afn"}


class Branches(NamedTuple):
    """Static per-branch arrays of what a pass works on (``n`` rows: one tree,
    a forest taken as one tree, or a forest whose passes take a tree's slice)."""

    parent: np.ndarray  # (n,) int64, parent index, -1 for a root; parent[i] < i (in a forest: within its tree)
    depth: np.ndarray  # (n,) int64, 0 for a root
    rel_rot: np.ndarray  # (n, 3, 3) rest rotation in the parent's frame (in the world for a root)
    attach: np.ndarray  # (n, 3) base in the parent's local frame, m (in the world for a root)
    length: np.ndarray  # (n,) m
    radius: np.ndarray  # (n,) capsule radius, m
    eff_mass: np.ndarray  # (n,) effective mass, kg
    base0: np.ndarray  # (n, 3) base at rest, m
    tip0: np.ndarray  # (n, 3) tip at rest, m
    held: np.ndarray  # (n,) bool, what a held trunk holds: each root and its split links (model.stem_links)


class Params(NamedTuple):
    """The scalars of a pass (:class:`~treesway.contacts.ContactParams` and the model's)."""

    half_skin: float  # half the Verlet skin of the list, m
    reach: float  # a list holds the pairs within r_i + r_j + reach (+ grow), m: gap + skin
    gap: float  # contact gap, m
    fixed_roots: bool  # the roots are held
    iterations: int  # Gauss-Seidel sweeps
    friction: float  # Coulomb coefficient
    mass_ratio: float  # CHAIN_MASS_RATIO; 0: whole chains, to the fork (the full model's; _solve)
    tips_only: bool  # how far the branches moved, from their tips alone (_on_axis)
    follow_lean: bool  # the list's reference pose turns after the whole tree (_follow_lean)
    u_max2: float  # (|u| / L)^2 no projection takes a joint past (the full model's bend limit), rad^2; 1e300: none


class Pose(NamedTuple):
    """The state arrays a pass reads and writes (fields of ``dynamics.State``; ``n`` rows)."""

    u: np.ndarray  # (n, 2) tip displacement in the pre-swing bending axes, m
    v: np.ndarray  # (n, 2) its rate, m/s
    rot: np.ndarray  # (n, 3, 3) world rotation
    pos: np.ndarray  # (n, 3) world base, m
    tip: np.ndarray  # (n, 3) world tip, m
    ex: np.ndarray  # (n, 3) pre-swing bending axis x in the world
    ez: np.ndarray  # (n, 3) pre-swing bending axis z in the world


class Pairs(NamedTuple):
    """A candidate list (``m`` pairs) with its counts and the work buffers of
    its contacts (``k >= m`` entries)."""

    cand: np.ndarray  # (m, 2) int64 candidate pairs, i < j, sorted
    gap: np.ndarray  # (m,) each pair's contact gap, m
    lower: np.ndarray  # (m,) a lower bound of each pair's distance, m
    stats: np.ndarray  # (4,) int64: contacts, crossings, projection rounds, moved past the skin
    found: np.ndarray  # (k,) int64, candidate index of each contact of the frame's first round
    c_pair: np.ndarray  # (k,) int64, a round's contacts: candidate index,
    c_n: np.ndarray  # (k, 3) normal,
    c_err: np.ndarray  # (k,) signed distance less the target, m,
    c_s: np.ndarray  # (k,) fraction of the closest point along i,
    c_t: np.ndarray  # (k,) and along j


class Moves(NamedTuple):
    """How far the branches have moved since a list's build and its last pass (``n`` rows)."""

    ref_base: np.ndarray  # (n, 3) base at the list's build, m
    ref_tip: np.ndarray  # (n, 3) tip at the list's build, m
    prev_base: np.ndarray  # (n, 3) base after the last pass, m
    prev_tip: np.ndarray  # (n, 3) tip after the last pass, m
    grow: np.ndarray  # (n,) each branch's step in the frame of the build, m
    step: np.ndarray  # (n,) how far an end of each branch has moved since the last pass, m (the pass writes it)


class Scratch(NamedTuple):
    """Per-branch work arrays of a pass (``n`` rows), left as they were found."""

    du: np.ndarray  # (n, 2) zeros
    changed: np.ndarray  # (n,) False
    still: np.ndarray  # (n,) zeros (the growth of a list rebuilt after the frame's first pass)


class Trees(NamedTuple):
    """A forest's trees (each tree's branches contiguous, in topological order)."""

    start: np.ndarray  # (n_tree + 1,) int64, tree t's branches are start[t]:start[t + 1]
    tree_of: np.ndarray  # (n,) int64, each branch's tree
    parent: np.ndarray  # (n,) int64, parent index in the forest (Branches.parent of a forest: in its tree)


class Between(NamedTuple):
    """The moves of the list of pairs between trees (as :class:`Moves`, over
    the whole forest) and what the pass of each tree hands it (``n`` rows)."""

    ref_base: np.ndarray  # (n, 3) base at each tree's last query, m
    ref_tip: np.ndarray  # (n, 3) tip at each tree's last query, m
    prev_base: np.ndarray  # (n, 3) base after the last pass between trees, m
    prev_tip: np.ndarray  # (n, 3) tip after the last pass between trees, m
    grow: np.ndarray  # (n,) each branch's growth at its tree's query, m
    step: np.ndarray  # (n,) how far an end of each branch has moved since the last pass between trees, m
    snap_base: np.ndarray  # (n, 3) base after this frame's passes (the next frame's prev_base), m
    snap_tip: np.ndarray  # (n, 3) tip after this frame's passes, m
    top: np.ndarray  # (n_tree, 4) each tree's two largest moves since its query, and with this frame's step, m
    moved: np.ndarray  # (n,) how far an end of each branch has moved since its tree's query (less grow), m


class Slots(NamedTuple):
    """Each tree's candidate list in its slot of a forest's :class:`Pairs`
    (tree t's: ``start[t]:start[t] + cap[t]``, the first ``used[t]`` in
    use, local indices), and the per-tree counts of a forest's pass."""

    start: np.ndarray  # (n_tree + 1,) int64
    cap: np.ndarray  # (n_tree,) int64
    used: np.ndarray  # (n_tree,) int64, pairs in the slot
    need: np.ndarray  # (n_tree,) int64, the length of a rebuilt list that did not fit its slot
    n_found: np.ndarray  # (n_tree,) int64, contacts of the frame's first round
    found_pairs: np.ndarray  # (total, 2) int64, those pairs (forest indices), in each tree's slot
    rebuilds: np.ndarray  # (n_tree,) int64, lists built so far
    cell: np.ndarray  # (n_tree,) grid cell of each tree, m
    first: np.ndarray  # (n_tree,) bool, the frame's first pass of the tree is still to run
    phase: np.ndarray  # (n_tree,) int64, 0 done, 1 or 2: a rebuilt list did not fit (before, after the first pass)

@njit(cache=True, fastmath=FASTMATH)
def _closest(base, tip, i, j, out):  # pragma: no cover - compiled
    """Closest points of segments i and j (Ericson, Real-Time Collision
    Detection 5.1.9): writes ``c_i - c_j`` into ``out`` and returns
    ``(distance, s, t)``, the closest points at fractions s of i and t of j."""
    d1x = tip[i, 0] - base[i, 0]
    d1y = tip[i, 1] - base[i, 1]
    d1z = tip[i, 2] - base[i, 2]
    d2x = tip[j, 0] - base[j, 0]
    d2y = tip[j, 1] - base[j, 1]
    d2z = tip[j, 2] - base[j, 2]
    rx = base[i, 0] - base[j, 0]
    ry = base[i, 1] - base[j, 1]
    rz = base[i, 2] - base[j, 2]
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    c = d1x * rx + d1y * ry + d1z * rz
    b = d1x * d2x + d1y * d2y + d1z * d2z
    den = a * e - b * b
    s = 0.0
    if den > 1e-12 * a * e:
        s = min(max((b * f - c * e) / den, 0.0), 1.0)
    t = (b * s + f) / max(e, 1e-300)
    if t < 0.0:
        t = 0.0
        s = min(max(-c / max(a, 1e-300), 0.0), 1.0)
    elif t > 1.0:
        t = 1.0
        s = min(max((b - c) / max(a, 1e-300), 0.0), 1.0)
    out[0] = rx + d1x * s - d2x * t
    out[1] = ry + d1y * s - d2y * t
    out[2] = rz + d1z * s - d2z * t
    return math.sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2]), s, t


_CELL_OFFSET = 1 << 20  # cell coordinates are packed into one int64 key, 21 bits per axis


@njit(cache=True)
def _grid_entries(base, tip, radius, reach, cell, grow):  # pragma: no cover - compiled
    """The grid of :func:`_grid_pairs`: each capsule's box (``lo``, ``hi``)
    and its cells (``c0`` to ``c1``); the entries (a capsule in a cell) cell
    by cell, each cell's in capsule order: their keys, capsules and boxes."""
    n = base.shape[0]
    lo = np.empty((n, 3))
    hi = np.empty((n, 3))
    c0 = np.empty((n, 3), np.int64)
    c1 = np.empty((n, 3), np.int64)
    inv = 1.0 / cell
    total = 0
    for i in range(n):
        g = radius[i] + 0.5 * reach + grow[i]
        k = 1
        for a in range(3):
            lo[i, a] = min(base[i, a], tip[i, a]) - g
            hi[i, a] = max(base[i, a], tip[i, a]) + g
            c0[i, a] = int(math.floor(lo[i, a] * inv)) + _CELL_OFFSET
            c1[i, a] = int(math.floor(hi[i, a] * inv)) + _CELL_OFFSET
            k *= c1[i, a] - c0[i, a] + 1
        total += k
    size = 1
    while size < 2 * total:
        size *= 2
    mask = size - 1
    e_key = np.empty(total, np.int64)
    e_own = np.empty(total, np.int64)
    e_b = np.empty(total, np.int64)
    count = np.zeros(size + 1, np.int64)
    m = 0
    for i in range(n):
        for x in range(c0[i, 0], c1[i, 0] + 1):
            for y in range(c0[i, 1], c1[i, 1] + 1):
                for z in range(c0[i, 2], c1[i, 2] + 1):
                    b = ((x * 73856093) ^ (y * 19349663) ^ (z * 83492791)) & mask
                    e_key[m] = (x << 42) | (y << 21) | z
                    e_own[m] = i
                    e_b[m] = b
                    count[b] += 1
                    m += 1
    start = 0
    for b in range(size):  # bucket starts
        c = count[b]
        count[b] = start
        start += c
    count[size] = start
    s_key = np.empty(total, np.int64)  # entries bucket by bucket, so the pair loop reads them in order
    s_own = np.empty(total, np.int64)
    for e in range(total):
        b = e_b[e]
        q = count[b]
        s_key[q] = e_key[e]
        s_own[q] = e_own[e]
        count[b] = q + 1
    # count[b] is now the end of bucket b: order each bucket by cell (a stable
    # insertion sort; a bucket rarely holds more than one cell), so that the
    # entries of one cell are next to each other
    s0 = 0
    for b in range(size):
        s1 = count[b]
        for p in range(s0 + 1, s1):
            key = s_key[p]
            own = s_own[p]
            q = p - 1
            while q >= s0 and s_key[q] > key:
                s_key[q + 1] = s_key[q]
                s_own[q + 1] = s_own[q]
                q -= 1
            s_key[q + 1] = key
            s_own[q + 1] = own
        s0 = s1
    box = np.empty((total, 6))  # each entry's box, in entry order
    for p in range(total):
        i = s_own[p]
        for a in range(3):
            box[p, a] = lo[i, a]
            box[p, 3 + a] = hi[i, a]
    return lo, hi, c0, c1, s_key, s_own, box


@njit(cache=True)
def _sorted_pairs(out_i, out_j, n_out, n):  # pragma: no cover - compiled
    """(n_out, 2) the pairs ``(out_i, out_j)[:n_out]`` of capsules ``< n``, sorted by (i, j)."""
    # a counting sort by i, then each i's few j in order
    row = np.zeros(n + 1, np.int64)
    for p in range(n_out):
        row[out_i[p] + 1] += 1
    for i in range(n):
        row[i + 1] += row[i]
    fill = row[:n].copy()
    res = np.empty((n_out, 2), np.int64)
    for p in range(n_out):
        i = out_i[p]
        q = fill[i]
        res[q, 0] = i
        res[q, 1] = out_j[p]
        fill[i] = q + 1
    for i in range(n):
        for p in range(row[i] + 1, row[i + 1]):
            j = res[p, 1]
            q = p - 1
            while q >= row[i] and res[q, 1] > j:
                res[q + 1, 1] = res[q, 1]
                q -= 1
            res[q + 1, 1] = j
    return res




@njit(cache=True)
def _grid_pairs(base, tip, radius, parent, reach, cell, grow):  # pragma: no cover - compiled
    """(p, 2) pairs (i < j, sorted) of capsules that are not at a joint and
    whose axes may be closer than ``r_i + r_j + reach + grow_i + grow_j``:
    each capsule's box, grown by its radius, ``reach / 2`` and its own
    ``grow``, goes into every cell of a uniform grid that it overlaps (cells
    hashed into a table twice the entries' size, filled by a counting sort,
    the entries of one cell then laid out next to each other with their
    boxes); boxes that overlap are listed once, in the cell that holds the
    low corner of their intersection."""
    n = base.shape[0]
    lo, hi, c0, c1, s_key, s_own, box = _grid_entries(base, tip, radius, reach, cell, grow)
    total = s_key.shape[0]
    out_i = np.empty(max(16, 4 * n), np.int64)
    out_j = np.empty(max(16, 4 * n), np.int64)
    n_out = 0
    r0 = 0
    while r0 < total:  # runs of entries of one cell
        key = s_key[r0]
        r1 = r0 + 1
        while r1 < total and s_key[r1] == key:
            r1 += 1
        for p in range(r0, r1):
            lx = box[p, 0]
            ly = box[p, 1]
            lz = box[p, 2]
            hx = box[p, 3]
            hy = box[p, 4]
            hz = box[p, 5]
            i = s_own[p]
            for q in range(p + 1, r1):
                if (lx > box[q, 3] or box[q, 0] > hx or ly > box[q, 4] or box[q, 1] > hy
                        or lz > box[q, 5] or box[q, 2] > hz):
                    continue
                j = s_own[q]
                # list the pair only in the cell of the low corner of the boxes' intersection
                if ((max(c0[i, 0], c0[j, 0]) << 42) | (max(c0[i, 1], c0[j, 1]) << 21)
                        | max(c0[i, 2], c0[j, 2])) != key:
                    continue
                if parent[i] == j or parent[j] == i or (parent[i] == parent[j] and parent[i] >= 0):
                    continue  # a joint: touching by construction
                if n_out == out_i.shape[0]:
                    grown = np.empty(2 * n_out, np.int64)
                    grown[:n_out] = out_i[:n_out]
                    out_i = grown
                    grown = np.empty(2 * n_out, np.int64)
                    grown[:n_out] = out_j[:n_out]
                    out_j = grown
                out_i[n_out] = min(i, j)
                out_j[n_out] = max(i, j)
                n_out += 1
        r0 = r1
    return _sorted_pairs(out_i, out_j, n_out, n)


@njit(cache=True)
def _filter_pairs(pairs, base, tip, radius, reach, grow, base0, tip0, gap):  # pragma: no cover - compiled
    """The pairs closer than ``r_i + r_j + reach + grow_i + grow_j`` in this pose that do not
    overlap at rest, each one's contact gap (``gap``, or its clearance at rest
    where that is smaller, so that no pair is in contact at rest) and its
    distance in this pose."""
    v = np.empty(3)
    keep = np.zeros(pairs.shape[0], np.bool_)
    gaps = np.empty(pairs.shape[0])
    dist = np.empty(pairs.shape[0])
    for p in range(pairs.shape[0]):
        i = pairs[p, 0]
        j = pairs[p, 1]
        rr = radius[i] + radius[j]
        d, _s, _t = _closest(base, tip, i, j, v)
        dist[p] = d
        if d >= rr + reach + grow[i] + grow[j]:
            continue
        d0, _s, _t = _closest(base0, tip0, i, j, v)
        if d0 < rr:
            continue  # overlapping at rest: not a contact (Contacts.rest_overlaps)
        keep[p] = True
        gaps[p] = min(gap, d0 - rr)
    n_keep = 0
    for p in range(pairs.shape[0]):
        if keep[p]:
            n_keep += 1
    out = np.empty((n_keep, 2), np.int64)
    out_gap = np.empty(n_keep)
    out_dist = np.empty(n_keep)
    k = 0
    for p in range(pairs.shape[0]):
        if keep[p]:
            out[k, 0] = pairs[p, 0]
            out[k, 1] = pairs[p, 1]
            out_gap[k] = gaps[p]
            out_dist[k] = dist[p]
            k += 1
    return out, out_gap, out_dist


_LOW = -1e300  # below any distance (fastmath assumes no infinities)
_HIGH = 1e300  # above any mass


@njit(cache=True, fastmath=FASTMATH)
def _max_moved2(base, tip, ref_base, ref_tip, prev_base, prev_tip, grow, step, each):  # pragma: no cover
    """How far the branches have moved, m: ``step[i]``, how far an end of
    branch i has moved from the second pose (``prev_*``); and, with ``D_i``
    how far an end has moved from the first (``ref_*``), the largest and
    second largest over the branches of ``D_i - grow_i`` and of
    ``D_i - grow_i + step_i``; ``D_i - grow_i`` of each branch in ``each``
    unless it is empty."""
    keep = each.shape[0] > 0
    m1 = _LOW
    m2 = _LOW
    f1 = _LOW
    f2 = _LOW
    for i in range(base.shape[0]):
        rb = 0.0
        rt = 0.0
        pb = 0.0
        pt = 0.0
        for a in range(3):
            rb += (base[i, a] - ref_base[i, a]) ** 2
            rt += (tip[i, a] - ref_tip[i, a]) ** 2
            pb += (base[i, a] - prev_base[i, a]) ** 2
            pt += (tip[i, a] - prev_tip[i, a]) ** 2
        r = math.sqrt(max(rb, rt)) - grow[i]
        q = math.sqrt(max(pb, pt))
        step[i] = q
        if keep:
            each[i] = r
        if r > m1:
            m2 = m1
            m1 = r
        elif r > m2:
            m2 = r
        r += q
        if r > f1:
            f2 = f1
            f1 = r
        elif r > f2:
            f2 = r
    return m1, m2, f1, f2


@njit(cache=True, fastmath=FASTMATH)
def _max_moved2_tips(tip, ref_tip, prev_tip, parent, grow, step, each):  # pragma: no cover - compiled
    """:func:`_max_moved2` from the tips alone, for a tree whose branches all
    start on their parent's axis and whose roots start at a fixed point (see
    :func:`_on_axis`): a base then moves no more than an end of its parent,
    so the largest move of a tip of branch i and of its ancestors bounds how
    far an end of branch i has moved. Reads half the arrays."""
    n = tip.shape[0]
    far = np.empty(n)
    keep = each.shape[0] > 0
    m1 = _LOW
    m2 = _LOW
    f1 = _LOW
    f2 = _LOW
    for i in range(n):
        d = 0.0
        e = 0.0
        for a in range(3):
            d += (tip[i, a] - ref_tip[i, a]) ** 2
            e += (tip[i, a] - prev_tip[i, a]) ** 2
        d = math.sqrt(d)
        e = math.sqrt(e)
        p = parent[i]
        if p >= 0:
            d = max(d, far[p])
            e = max(e, step[p])
        far[i] = d
        step[i] = e
        r = d - grow[i]
        if keep:
            each[i] = r
        if r > m1:
            m2 = m1
            m1 = r
        elif r > m2:
            m2 = r
        r += e
        if r > f1:
            f2 = f1
            f1 = r
        elif r > f2:
            f2 = r
    return m1, m2, f1, f2


@njit(cache=True, fastmath=FASTMATH)
def _follow_lean(parent, pos, tip, ref_base, ref_tip):  # pragma: no cover - compiled
    """Turn a list's reference pose (``ref_*``) rigidly after the tree: the
    rotation about its root's base (which does not move) that turns the mean
    of the reference tips onto the mean of the tips now, both about that
    base. A rigid motion keeps every distance between
    the reference's segments, so the list stays exact against the moved
    reference, and how far a branch has moved since (``D_i``) no longer
    counts the lean of the whole tree: a swaying trunk carries the crown a
    few decimetres (the skin is 0.2 m) while the branches move little against
    each other. Only for one tree whose root is its first branch (a tree of
    several roots keeps its reference: the move of the other roots' bases
    would not be bounded by :func:`_max_moved2_tips`). Returns whether the
    reference moved."""
    n = parent.shape[0]
    if n < 2 or parent[0] >= 0:
        return False
    for i in range(1, n):
        if parent[i] < 0:
            return False
    cx = pos[0, 0]
    cy = pos[0, 1]
    cz = pos[0, 2]
    ox = ref_base[0, 0]
    oy = ref_base[0, 1]
    oz = ref_base[0, 2]
    if abs(cx - ox) + abs(cy - oy) + abs(cz - oz) > 1e-9:
        return False  # the root's base moved: a list not built yet (its reference is far away), or a free root
    ax = 0.0
    ay = 0.0
    az = 0.0
    bx = 0.0
    by = 0.0
    bz = 0.0
    for i in range(n):
        ax += ref_tip[i, 0] - ox
        ay += ref_tip[i, 1] - oy
        az += ref_tip[i, 2] - oz
        bx += tip[i, 0] - cx
        by += tip[i, 1] - cy
        bz += tip[i, 2] - cz
    na = math.sqrt(ax * ax + ay * ay + az * az)
    nb = math.sqrt(bx * bx + by * by + bz * bz)
    if na < 1e-12 * n or nb < 1e-12 * n:
        return False
    ax /= na
    ay /= na
    az /= na
    bx /= nb
    by /= nb
    bz /= nb
    # Rodrigues from a to b: R v = c v + k x v + k (k . v) / (1 + c), k = a x b, c = a . b
    kx = ay * bz - az * by
    ky = az * bx - ax * bz
    kz = ax * by - ay * bx
    c = ax * bx + ay * by + az * bz
    if c < 0.5:
        return False  # a turn of over 60 degrees is no lean: keep the reference
    if kx * kx + ky * ky + kz * kz < 1e-24:
        return False
    w = 1.0 / (1.0 + c)
    for i in range(n):
        for e in range(2):
            if e == 0:
                vx = ref_base[i, 0] - ox
                vy = ref_base[i, 1] - oy
                vz = ref_base[i, 2] - oz
            else:
                vx = ref_tip[i, 0] - ox
                vy = ref_tip[i, 1] - oy
                vz = ref_tip[i, 2] - oz
            kv = (kx * vx + ky * vy + kz * vz) * w
            rx = c * vx + (ky * vz - kz * vy) + kx * kv + cx
            ry = c * vy + (kz * vx - kx * vz) + ky * kv + cy
            rz = c * vz + (kx * vy - ky * vx) + kz * kv + cz
            if e == 0:
                ref_base[i, 0] = rx
                ref_base[i, 1] = ry
                ref_base[i, 2] = rz
            else:
                ref_tip[i, 0] = rx
                ref_tip[i, 1] = ry
                ref_tip[i, 2] = rz
    return True


@njit(cache=True, fastmath=FASTMATH)
def _max_moved(tips_only, st, mv, parent, each):  # pragma: no cover - compiled
    """:func:`_max_moved2_tips` where every branch starts on its parent's
    axis (``tips_only``, :func:`_on_axis`), else :func:`_max_moved2`: of the
    pose ``st`` against the moves ``mv`` (writes ``mv.step``, and each
    branch's move into ``each`` unless it is empty)."""
    if tips_only:
        return _max_moved2_tips(st.tip, mv.ref_tip, mv.prev_tip, parent, mv.grow, mv.step, each)
    return _max_moved2(st.pos, st.tip, mv.ref_base, mv.ref_tip, mv.prev_base, mv.prev_tip, mv.grow, mv.step, each)


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _axes_normal(base, tip, i, j):  # pragma: no cover - compiled
    """(axis of i) x (axis of j): the normal of the plane of the two axes."""
    ax = tip[i, 0] - base[i, 0]
    ay = tip[i, 1] - base[i, 1]
    az = tip[i, 2] - base[i, 2]
    bx = tip[j, 0] - base[j, 0]
    by = tip[j, 1] - base[j, 1]
    bz = tip[j, 2] - base[j, 2]
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@njit(cache=True, fastmath=FASTMATH)
def _axes_plane_cos(base, tip, prev_base, prev_tip, i, j):  # pragma: no cover - compiled
    """|cos| of the angle between the normals of the plane of the axes of i
    and j in two poses (0 when the axes are parallel in either)."""
    nx, ny, nz = _axes_normal(base, tip, i, j)
    mx, my, mz = _axes_normal(prev_base, prev_tip, i, j)
    den = math.sqrt((nx * nx + ny * ny + nz * nz) * (mx * mx + my * my + mz * mz))
    if den < 1e-30:
        return 0.0
    return abs(nx * mx + ny * my + nz * mz) / den


@njit(cache=True, fastmath=FASTMATH)
def _narrow(lst, base, tip, radius, step, prev_base, prev_tip, cross, only, restrict):  # pragma: no cover
    """Contacts among the candidates ``lst`` in the pose ``base``, ``tip``:
    the pairs closer than r_i + r_j + gap, and (with ``cross``) the pairs
    whose closest direction flipped since the previous pose ``prev_*`` (they
    passed through each other within the frame: such a pair is now, and was
    then, at most ``step[i] + step[j]`` farther apart than touching, the most
    two points of the two axes can have parted since they met when the ends
    moved straight). Per contact, in ``lst.c_*``: its candidate index, normal
    (from j to i, on the side the pair came from), ``err`` = signed distance
    along the normal minus the target ``r_i + r_j + gap / 2`` (negative: to be
    pushed apart) and the fractions s, t of the closest points. Returns the
    number of contacts and of crossings among them. ``lst.lower``: a lower
    bound of each pair's distance in the pose the last call left, from which
    an end of branch i has since moved ``step[i]`` (kept up to date: exact
    where computed, else lowered by ``step[i] + step[j]``; a pair whose bound
    keeps it out of reach is skipped). With ``restrict``, only the pairs with
    a branch marked in ``only`` (the ones the projection moved; ``step`` then
    holds how far the projection moved each of them, and the others count as
    still). (The pose's arrays it reads, not the groups: see the module
    docstring.)"""
    cand, cand_gap, lower = lst.cand, lst.gap, lst.lower
    c_pair, c_n, c_err, c_s, c_t = lst.c_pair, lst.c_n, lst.c_err, lst.c_s, lst.c_t
    v = np.empty(3)
    w = np.empty(3)
    n_c = 0
    n_cross = 0
    for p in range(cand.shape[0]):
        i = cand[p, 0]
        j = cand[p, 1]
        if restrict:
            if not (only[i] or only[j]):
                continue
            si = step[i] if only[i] else 0.0
            sj = step[j] if only[j] else 0.0
        else:
            si = step[i]
            sj = step[j]
        near = si + sj if cross else 0.0
        rr = radius[i] + radius[j]
        g = cand_gap[p]
        bound = lower[p] - si - sj  # segments whose ends moved <= s_i, s_j came <= s_i + s_j closer
        if bound >= rr + g + near:
            lower[p] = bound
            continue
        d, s, t = _closest(base, tip, i, j, v)
        lower[p] = d
        if d >= rr + g + near:
            continue
        crossed = False
        if 0.0 < s < 1.0 and 0.0 < t < 1.0:
            # passed through: the closest direction flipped between two poses in
            # which the closest points are inside both segments, the pair is
            # near, and the plane of the two axes turned by less than 37 degrees
            # (a pair that swings round in a gust can flip its closest
            # direction without passing through)
            dp, sp, tp = _closest(prev_base, prev_tip, i, j, w)
            if (0.0 < sp < 1.0 and 0.0 < tp < 1.0 and dp < rr + g + near
                    and w[0] * v[0] + w[1] * v[1] + w[2] * v[2] < 0.0
                    and _axes_plane_cos(base, tip, prev_base, prev_tip, i, j) > 0.8):
                crossed = True
        if not crossed and d >= rr + g:
            continue
        if n_c == c_pair.shape[0]:
            break  # the caller's buffers are sized for every candidate: not reached
        if crossed:
            nw = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
            for a in range(3):
                c_n[n_c, a] = w[a] / nw
            sd = v[0] * c_n[n_c, 0] + v[1] * c_n[n_c, 1] + v[2] * c_n[n_c, 2]  # < 0: on the far side
            n_cross += 1
        elif d > 1e-12:
            for a in range(3):
                c_n[n_c, a] = v[a] / d
            sd = d
        else:  # the axes meet: any direction across both
            ax = tip[i, 0] - base[i, 0]
            ay = tip[i, 1] - base[i, 1]
            az = tip[i, 2] - base[i, 2]
            bx = tip[j, 0] - base[j, 0]
            by = tip[j, 1] - base[j, 1]
            bz = tip[j, 2] - base[j, 2]
            cx = ay * bz - az * by
            cy = az * bx - ax * bz
            cz = ax * by - ay * bx
            cn = math.sqrt(cx * cx + cy * cy + cz * cz)
            if cn < 1e-12:
                cx, cy, cz = -ay, ax, 0.0
                cn = math.sqrt(cx * cx + cy * cy) + 1e-300
            c_n[n_c, 0] = cx / cn
            c_n[n_c, 1] = cy / cn
            c_n[n_c, 2] = cz / cn
            sd = 0.0
        c_pair[n_c] = p
        c_err[n_c] = sd - (rr + 0.5 * g)
        c_s[n_c] = s
        c_t[n_c] = t
        n_c += 1
    return n_c, n_cross


@njit(cache=True, fastmath=FASTMATH)
def _chain_rows(i, x, sign, stop, m_stop, parent, fixed_roots, br, st, rows_b, rows_j, k):  # pragma: no cover
    """Append the Jacobian rows of point ``x`` (on branch ``i``) for branch i
    and its ancestors below ``stop``, up to the first that carries more than
    ``m_stop`` kg of effective mass (a limb that heavy is an obstacle that does
    not give way to the branch in contact): ``J e = ((a x e) x (x - base)) / L``
    for each bending direction e (ex, ez) of each branch, times ``sign``
    (``parent``: the chain's, which may be a forest's where ``br.parent`` is
    each tree's own)."""
    rot, pos, ex, ez, length, eff_mass = st.rot, st.pos, st.ex, st.ez, br.length, br.eff_mass
    b = i
    while b >= 0 and b != stop and eff_mass[b] <= m_stop:
        if not (fixed_roots and br.held[b]):
            rx = x[0] - pos[b, 0]
            ry = x[1] - pos[b, 1]
            rz = x[2] - pos[b, 2]
            ax = rot[b, 0, 1]
            ay = rot[b, 1, 1]
            az = rot[b, 2, 1]
            inv = sign / length[b]
            for q in range(2):
                if q == 0:
                    ux, uy, uz = ex[b, 0], ex[b, 1], ex[b, 2]
                else:
                    ux, uy, uz = ez[b, 0], ez[b, 1], ez[b, 2]
                wx = ay * uz - az * uy  # w = a x e, the rotation axis
                wy = az * ux - ax * uz
                wz = ax * uy - ay * ux
                rows_j[k, q, 0] = (wy * rz - wz * ry) * inv  # (w x r) / L
                rows_j[k, q, 1] = (wz * rx - wx * rz) * inv
                rows_j[k, q, 2] = (wx * ry - wy * rx) * inv
            rows_b[k] = b
            k += 1
        b = parent[b]
    return k


@njit(cache=True, fastmath=FASTMATH)
def _solve(lst, n_c, st, br, parent, prm, velocities, max_rows, sc):  # pragma: no cover - compiled
    """Projection, then velocity correction (``velocities``), over the chains
    of the first ``n_c`` contacts of ``lst`` (see the module docstring);
    writes the new ``u`` and ``v`` of ``st`` and marks the branches whose
    ``u`` changed in ``sc.changed``. ``parent``: the chains' (a forest's for
    the pairs between trees). ``sc.du``: zeros, left zero."""
    cand, c_pair, c_n, c_err, c_s, c_t = lst.cand, lst.c_pair, lst.c_n, lst.c_err, lst.c_s, lst.c_t
    base, tip, u, v = st.pos, st.tip, st.u, st.v
    depth, length, eff_mass = br.depth, br.length, br.eff_mass
    fixed_roots, iterations, friction, mass_ratio = prm.fixed_roots, prm.iterations, prm.friction, prm.mass_ratio
    du, changed = sc.du, sc.changed
    rows_b = np.empty(n_c * max_rows, np.int64)
    rows_j = np.empty((n_c * max_rows, 2, 3))
    g_n = np.empty((n_c * max_rows, 2))  # each row along its contact's normal
    row_inv_m = np.empty(n_c * max_rows)
    start = np.empty(n_c + 1, np.int64)
    w_n = np.empty(n_c)
    x = np.empty(3)
    k = 0
    for c in range(n_c):
        start[c] = k
        i = cand[c_pair[c], 0]
        j = cand[c_pair[c], 1]
        # the fork both chains share: turning it or its ancestors moves both points alike
        a = i
        b = j
        while depth[a] > depth[b]:
            a = parent[a]
        while depth[b] > depth[a]:
            b = parent[b]
        while a != b and a >= 0 and b >= 0:
            a = parent[a]
            b = parent[b]
        stop = a if a == b else -1
        # (mass_ratio 0: whole chains, no branch below the fork is too heavy to give way)
        m_stop = mass_ratio * min(eff_mass[i], eff_mass[j]) if mass_ratio > 0.0 else _HIGH
        for q in range(3):
            x[q] = base[i, q] + c_s[c] * (tip[i, q] - base[i, q])
        k = _chain_rows(i, x, 1.0, stop, m_stop, parent, fixed_roots, br, st, rows_b, rows_j, k)
        for q in range(3):
            x[q] = base[j, q] + c_t[c] * (tip[j, q] - base[j, q])
        k = _chain_rows(j, x, -1.0, stop, m_stop, parent, fixed_roots, br, st, rows_b, rows_j, k)
        wsum = 0.0
        for r in range(start[c], k):
            inv_m = 1.0 / eff_mass[rows_b[r]]
            row_inv_m[r] = inv_m
            for q in range(2):
                g = rows_j[r, q, 0] * c_n[c, 0] + rows_j[r, q, 1] * c_n[c, 1] + rows_j[r, q, 2] * c_n[c, 2]
                g_n[r, q] = g
                wsum += g * g * inv_m
        w_n[c] = wsum
    start[n_c] = k

    # -- projection: move u until every pair is at its target distance (linearised);
    # sweeps stop early once none moves a pair by more than a micrometre (with whole
    # chains, whose contacts share their limbs and converge slowly, 10 micrometres)
    whole = mass_ratio <= 0.0
    settled = 1e-5 if whole else 1e-6
    for _ in range(iterations):
        worst = 0.0
        for c in range(n_c):
            if w_n[c] <= 0.0:
                continue
            e = c_err[c]
            for r in range(start[c], start[c + 1]):
                b = rows_b[r]
                e += g_n[r, 0] * du[b, 0] + g_n[r, 1] * du[b, 1]
            if e >= 0.0:
                continue
            worst = max(worst, -e)
            lam = -e / w_n[c]
            for r in range(start[c], start[c + 1]):
                b = rows_b[r]
                f = lam * row_inv_m[r]
                du[b, 0] += g_n[r, 0] * f
                du[b, 1] += g_n[r, 1] * f
        if worst < settled:
            break
    # a share under 10 micrometres (a heavy limb's) is dropped: it would
    # cost the pose of the limb's whole subtree and move nothing one can
    # see (the pass leaves pairs within a quarter of the gap, 0.5 mm); with
    # whole chains (mass_ratio 0) every limb down to the fork takes a share,
    # and one under 0.1 mm is dropped (at 10 micrometres the limbs' poses
    # cost a forest in full a fifth more)
    drop2 = 1e-8 if whole else 1e-10
    for r in range(k):
        b = rows_b[r]
        dd = du[b, 0] * du[b, 0] + du[b, 1] * du[b, 1]
        if dd > drop2:
            # and a turn of more than MAX_TURN * L in one round is cut to that:
            # the linearisation holds, and a pair that the wind drove deep in
            # one frame is pushed out over the next few
            lim = MAX_TURN * length[b]
            f = 1.0 if dd <= lim * lim else lim / math.sqrt(dd)
            u0 = u[b, 0] + f * du[b, 0]
            u1 = u[b, 1] + f * du[b, 1]
            r2 = (u0 * u0 + u1 * u1) / (length[b] * length[b])
            if r2 > prm.u_max2:
                # no further than the bend limit, which the dynamics keep too (their stiffening has
                # its pole just beyond it): a joint pushed there stops, its outward rate removed
                sh = math.sqrt(prm.u_max2 / r2)
                u0 *= sh
                u1 *= sh
                out = (v[b, 0] * u0 + v[b, 1] * u1) / (u0 * u0 + u1 * u1)
                if out > 0.0:
                    v[b, 0] -= out * u0
                    v[b, 1] -= out * u1
            u[b, 0] = u0
            u[b, 1] = u1
            changed[b] = True
        du[b, 0] = 0.0
        du[b, 1] = 0.0
    if not velocities:
        return

    # -- velocity: sequential impulses, no approach along the normal, Coulomb friction across it
    # (with whole chains the friction's compliance along the sliding direction comes from each
    # contact's 3 x 3 compliance, summed once over its rows; a paper-model chain sums it each sweep)
    comp = np.zeros((n_c if whole else 0, 6))
    if whole:
        for c in range(n_c):
            for r in range(start[c], start[c + 1]):
                inv_m = row_inv_m[r]
                for q in range(2):
                    wx = rows_j[r, q, 0]
                    wy = rows_j[r, q, 1]
                    wz = rows_j[r, q, 2]
                    comp[c, 0] += wx * wx * inv_m
                    comp[c, 1] += wx * wy * inv_m
                    comp[c, 2] += wx * wz * inv_m
                    comp[c, 3] += wy * wy * inv_m
                    comp[c, 4] += wy * wz * inv_m
                    comp[c, 5] += wz * wz * inv_m
    p_n = np.zeros(n_c)
    p_t = np.zeros((n_c, 3))
    vr = np.empty(3)
    for _ in range(iterations):
        biggest = 0.0  # the largest change of a contact's speed in this sweep, m/s
        for c in range(n_c):
            if w_n[c] <= 0.0:
                continue
            for q in range(3):
                vr[q] = 0.0
            for r in range(start[c], start[c + 1]):
                b = rows_b[r]
                for q in range(3):
                    vr[q] += rows_j[r, 0, q] * v[b, 0] + rows_j[r, 1, q] * v[b, 1]
            vn = vr[0] * c_n[c, 0] + vr[1] * c_n[c, 1] + vr[2] * c_n[c, 2]
            new = max(p_n[c] - vn / w_n[c], 0.0)
            dp = new - p_n[c]
            p_n[c] = new
            # friction: the impulse that stops the sliding, within the cone mu p_n
            tx = vr[0] - vn * c_n[c, 0]
            ty = vr[1] - vn * c_n[c, 1]
            tz = vr[2] - vn * c_n[c, 2]
            ts = math.sqrt(tx * tx + ty * ty + tz * tz)
            ox = p_t[c, 0]
            oy = p_t[c, 1]
            oz = p_t[c, 2]
            if friction > 0.0 and ts > 1e-12:
                tx /= ts
                ty /= ts
                tz /= ts
                wt = 0.0
                if whole:
                    wt = (comp[c, 0] * tx * tx + comp[c, 3] * ty * ty + comp[c, 5] * tz * tz
                          + 2.0 * (comp[c, 1] * tx * ty + comp[c, 2] * tx * tz + comp[c, 4] * ty * tz))
                else:
                    for r in range(start[c], start[c + 1]):
                        inv_m = row_inv_m[r]
                        for q in range(2):
                            g = rows_j[r, q, 0] * tx + rows_j[r, q, 1] * ty + rows_j[r, q, 2] * tz
                            wt += g * g * inv_m
                if wt > 0.0:
                    stop_t = ts / wt
                    nx = ox - stop_t * tx
                    ny = oy - stop_t * ty
                    nz = oz - stop_t * tz
                    lim = friction * p_n[c]
                    mag = math.sqrt(nx * nx + ny * ny + nz * nz)
                    if mag > lim:
                        sc = lim / mag
                        nx *= sc
                        ny *= sc
                        nz *= sc
                    p_t[c, 0] = nx
                    p_t[c, 1] = ny
                    p_t[c, 2] = nz
            elif friction > 0.0:
                lim = friction * p_n[c]
                mag = math.sqrt(ox * ox + oy * oy + oz * oz)
                if mag > lim:
                    sc = lim / mag
                    p_t[c, 0] = ox * sc
                    p_t[c, 1] = oy * sc
                    p_t[c, 2] = oz * sc
            jx = dp * c_n[c, 0] + p_t[c, 0] - ox  # this sweep's impulse, world, on i (and -on j)
            jy = dp * c_n[c, 1] + p_t[c, 1] - oy
            jz = dp * c_n[c, 2] + p_t[c, 2] - oz
            if jx == 0.0 and jy == 0.0 and jz == 0.0:
                continue
            biggest = max(biggest, (abs(jx) + abs(jy) + abs(jz)) * w_n[c])
            for r in range(start[c], start[c + 1]):
                b = rows_b[r]
                inv_m = row_inv_m[r]
                for q in range(2):
                    v[b, q] += (rows_j[r, q, 0] * jx + rows_j[r, q, 1] * jy + rows_j[r, q, 2] * jz) * inv_m
        if biggest < (1e-5 if whole else 1e-7):
            break  # no contact's speed changed by more than 0.1 micrometre per second (whole chains: 10)


@njit(cache=True, fastmath=FASTMATH)
def _pose_changed(parent, rel_rot, attach, length, u, changed, rot, pos, tip, ex, ez,
                  ref_base, ref_tip, grow, step, stop):  # pragma: no cover - compiled
    """The pose (Fig. 5) of the branches whose ``u`` changed and of their
    subtrees, trunk -> tips: the same arithmetic as
    ``dynamics.kernels.kinematics``, restricted to those branches (kept here:
    numba's cache does not follow jitted helpers into other files; the two
    give the same bits, tests/test_contact_pose_copy.py). Marks the
    subtrees in ``changed`` too (the caller clears it), writes in ``step[i]``
    how far an end of each recomputed branch moved, and returns the number of
    recomputed branches and the largest and second largest over them of
    ``D_i - grow_i``, ``D_i`` being how far an end of branch i now is from
    ``ref_base`` / ``ref_tip``, m. Branches from ``stop`` on are not looked at
    (none of them descends from a changed branch). (The arrays it reads, not
    the groups: passing the groups' other arrays costs a few per cent of a
    pass, see the module docstring.)"""
    n = stop
    first = n
    for i in range(n):
        if changed[i]:
            first = i
            break
    pre = np.empty((3, 3))
    far = _LOW
    far2 = _LOW
    n_posed = 0
    for i in range(first, n):
        p = parent[i]
        if not changed[i]:
            if p < 0 or not changed[p]:
                continue
            changed[i] = True  # a descendant of a moved branch
        ob0, ob1, ob2 = pos[i, 0], pos[i, 1], pos[i, 2]
        ot0, ot1, ot2 = tip[i, 0], tip[i, 1], tip[i, 2]
        if p < 0:
            for a in range(3):
                pos[i, a] = attach[i, a]
                for b in range(3):
                    pre[a, b] = rel_rot[i, a, b]
        else:
            for a in range(3):
                pos[i, a] = (pos[p, a] + rot[p, a, 0] * attach[i, 0]
                             + rot[p, a, 1] * attach[i, 1] + rot[p, a, 2] * attach[i, 2])
                for b in range(3):
                    pre[a, b] = (rot[p, a, 0] * rel_rot[i, 0, b] + rot[p, a, 1] * rel_rot[i, 1, b]
                                 + rot[p, a, 2] * rel_rot[i, 2, b])
        # swing taking +Y to normalize(u_x, L, u_z): dynamics/kernels.py's _swing_pose, operation for
        # operation (tests/test_contact_pose_copy.py holds the two to the same bits)
        li = length[i]
        ux = u[i, 0]
        uz = u[i, 1]
        inv = 1.0 / math.sqrt(ux * ux + li * li + uz * uz)
        tx = ux * inv
        ty = li * inv
        tz = uz * inv
        kk = 1.0 / (1.0 + ty)
        s00 = 1.0 - kk * tx * tx
        s02 = -kk * tx * tz
        s22 = 1.0 - kk * tz * tz
        for a in range(3):
            c0 = pre[a, 0]
            c1 = pre[a, 1]
            c2 = pre[a, 2]
            ex[i, a] = c0
            ez[i, a] = c2
            rot[i, a, 0] = c0 * s00 - c1 * tx + c2 * s02
            y = c0 * tx + c1 * ty + c2 * tz
            rot[i, a, 1] = y
            rot[i, a, 2] = c0 * s02 - c1 * tz + c2 * s22
            tip[i, a] = pos[i, a] + li * y
        mb = (pos[i, 0] - ob0) ** 2 + (pos[i, 1] - ob1) ** 2 + (pos[i, 2] - ob2) ** 2
        mt = (tip[i, 0] - ot0) ** 2 + (tip[i, 1] - ot1) ** 2 + (tip[i, 2] - ot2) ** 2
        step[i] = math.sqrt(max(mb, mt))
        n_posed += 1
        db = 0.0
        dt = 0.0
        for a in range(3):
            db += (pos[i, a] - ref_base[i, a]) ** 2
            dt += (tip[i, a] - ref_tip[i, a]) ** 2
        r = math.sqrt(max(db, dt)) - grow[i]
        if r > far:
            far2 = far
            far = r
        elif r > far2:
            far2 = r
    return n_posed, far, far2


@njit(cache=True, fastmath=FASTMATH)
def _round_narrow(rnd, first, lst, pos, tip, radius, step, prev_base, prev_tip, changed):  # pragma: no cover
    """Round ``rnd``'s narrow phase of a contact pass (:func:`_contact_pass`,
    :func:`_between_pass`): after the first round only the pairs with a
    branch that the projection moved (``changed``) can have changed; the
    frame's first round also looks for pairs that passed through each other
    and records its contacts in ``lst.found``. Returns ``(contacts, crossings,
    worst)``, ``worst`` < 0 when some pair is closer than a quarter gap to
    its target."""
    n_c, n_x = _narrow(lst, pos, tip, radius, step, prev_base, prev_tip, first and rnd == 0, changed, rnd > 0)
    if first and rnd == 0:
        lst.found[:n_c] = lst.c_pair[:n_c]
    worst = 0.0
    for c in range(n_c):
        worst = min(worst, lst.c_err[c] + 0.25 * lst.gap[lst.c_pair[c]] + 1e-9)
    return n_c, n_x, worst


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _two_largest(top1, top2, far, far2):  # pragma: no cover - compiled
    """The two largest moves of ``top1 >= top2`` and the new ``far >= far2``."""
    if far > top1:
        return far, max(top1, far2)
    return top1, max(top2, far)


@njit(cache=True, fastmath=FASTMATH)
def _lower_by_moves(cand, changed, step, lower):  # pragma: no cover - compiled
    """The lower bounds of the candidates that the last round's moves
    (``changed`` branches, each by its ``step``) touch come down by them."""
    for p in range(cand.shape[0]):
        i = cand[p, 0]
        j = cand[p, 1]
        if changed[i] or changed[j]:
            lower[p] -= (step[i] if changed[i] else 0.0) + (step[j] if changed[j] else 0.0)


@njit(cache=True)
def _tree_build(pos, tip, radius, parent, reach, cell, grow, base0, tip0, gap):  # pragma: no cover - compiled
    """One tree's candidate list, its gaps and lower bounds: grid, then filter
    (``Contacts._rebuild``, and each tree of a forest)."""
    raw = _grid_pairs(pos, tip, radius, parent, reach, cell, grow)
    return _filter_pairs(raw, pos, tip, radius, reach, grow, base0, tip0, gap)


@njit(cache=True, fastmath=FASTMATH)
def _contact_pass(lst, mv, br, prm, st, sc, velocities, first):  # pragma: no cover - compiled
    """One frame's contact pass in one call, of the list ``lst`` on the pose
    ``st``: up to four rounds of narrow phase, projection and pose. The
    candidate list holds the pairs within ``r_i + r_j + gap + skin + grow_i +
    grow_j`` of each other when it was built (``mv.grow``: each branch's step
    in that frame), so a pair not in it is in reach only if ``D_i + D_j > skin
    + grow_i + grow_j`` (``D``: how far a branch has moved since the build,
    ``mv.ref_*``; skin = ``2 prm.half_skin``), and may have passed through
    each other in this frame only if ``D_i + D_j + step_i + step_j`` exceeds
    that (``mv.step``: since the last pass, ``mv.prev_*``). Returns -1 (and
    changes nothing) when this may be so for some pair (the caller rebuilds
    the list and calls again), else the number of contacts of the first
    round. ``first``: the frame's first call (it looks for pairs that passed
    through each other and corrects velocities, with ``velocities``); a later
    call, after the projection itself moved a branch past the skin and the
    list was rebuilt, only projects. ``lst.stats``: [contacts, crossings,
    projection rounds (accumulated), 1 if the projection moved a branch past
    the skin (rebuild and call again)]; ``lst.found``: the candidate index of
    each contact of the first call's first round; ``lst.c_*``: work buffers
    of at least one entry per candidate. ``prm.tips_only``: how far the
    branches moved from their tips alone (:func:`_max_moved2_tips`; the
    model's branches all start on their parent's axis, :func:`_on_axis`)."""
    lst, mv, br, prm, st, sc = Pairs(*lst), Moves(*mv), Branches(*br), Params(*prm), Pose(*st), Scratch(*sc)
    stats, changed = lst.stats, sc.changed
    if first and prm.follow_lean:
        _follow_lean(br.parent, st.pos, st.tip, mv.ref_base, mv.ref_tip)
    top1, top2, f1, f2 = _max_moved(prm.tips_only, st, mv, br.parent, sc.still[:0])  # (no branch's own)
    moved = top1 + top2  # no pair of branches came more than this closer since the build than its grow allows
    # a pair that passed through each other in this frame is now within step_i + step_j of touching
    if (f1 + f2 if first else moved) > 2.0 * prm.half_skin:
        return -1
    max_rows = 2 * (int(br.depth.max()) + 1)
    n_total = 0
    n_cross = 0
    stale = False  # the last projection moved branches that no narrow phase has looked at since
    for rnd in range(4):
        n_c, n_x, worst = _round_narrow(rnd, first, lst, st.pos, st.tip, br.radius, mv.step, mv.prev_base,
                                        mv.prev_tip, changed)
        stale = False
        if rnd == 0:
            n_total = n_c
            n_cross = n_x
        correct_v = velocities and first and rnd == 0
        if n_c == 0 or (worst >= 0.0 and not correct_v):
            break  # every pair is within a quarter gap of its target: none overlaps
        stats[2] += 1
        for i in range(changed.shape[0]):
            changed[i] = False
        _solve(lst, n_c, st, br, br.parent, prm, correct_v, max_rows, sc)
        n_posed, far, far2 = _pose_changed(br.parent, br.rel_rot, br.attach, br.length, st.u, changed, st.rot,
                                           st.pos, st.tip, st.ex, st.ez, mv.ref_base, mv.ref_tip, mv.grow, mv.step,
                                           br.parent.shape[0])
        stale = True
        # the two largest of the moved branches' and the others' distances bound the new pair
        top1, top2 = _two_largest(top1, top2, far, far2)
        moved = top1 + top2
        if worst >= 0.0 and n_posed == 0:
            break  # no pair was too close and nothing moved: this round corrected velocities only
        # else the next round looks again at the pairs of the branches that moved (and their distances)
    if stale:
        _lower_by_moves(lst.cand, changed, mv.step, lst.lower)
    for i in range(changed.shape[0]):
        changed[i] = False
    mv.prev_base[:] = st.pos
    mv.prev_tip[:] = st.tip
    if first:
        stats[0] = n_total
        stats[1] = n_cross
    stats[3] = 1 if moved > 2.0 * prm.half_skin else 0
    return n_total



@njit(cache=True)
def _closest_many(pairs, base, tip):  # pragma: no cover - compiled
    n = pairs.shape[0]
    d = np.empty(n)
    vec = np.empty((n, 3))
    s = np.empty(n)
    t = np.empty(n)
    for p in range(n):
        d[p], s[p], t[p] = _closest(base, tip, pairs[p, 0], pairs[p, 1], vec[p])
    return d, vec, s, t


@njit(cache=True, fastmath=FASTMATH)
def _tree_resolve(t, slots, lst, mv, br, trees, prm, st, sc, bm, velocities):  # pragma: no cover - compiled
    """Tree ``t``'s contact pass (what :meth:`Contacts.resolve` does for one
    model) on its slice of the forest's arrays, its candidate list in its
    slot of ``lst`` (:class:`Slots`). Sets ``slots.phase[t]`` to 0 when
    done; to 1 (before the frame's first pass could run) or 2 (after it)
    when a rebuilt list did not fit its slot (``slots.need[t]`` pairs): the
    caller grows the slots and calls again with ``slots.first[t] = (phase ==
    1)``. Then, for the list between trees (a forest of more than one tree):
    how far each branch has moved since that list's last pass
    (``bm.step``), the two largest moves since its build in ``bm.top[t]``
    (``_max_moved2``) and each branch's in ``bm.moved``, and this pose in
    ``bm.snap_*``."""
    slots, lst, mv, br, trees, prm, st, sc, bm = Slots(*slots), Pairs(*lst), Moves(*mv), Branches(*br), \
        Trees(*trees), Params(*prm), Pose(*st), Scratch(*sc), Between(*bm)
    b0 = trees.start[t]
    b1 = trees.start[t + 1]
    s0 = slots.start[t]
    k = slots.cap[t]
    mv_t = Moves(mv.ref_base[b0:b1], mv.ref_tip[b0:b1], mv.prev_base[b0:b1], mv.prev_tip[b0:b1], mv.grow[b0:b1],
                 mv.step[b0:b1])
    br_t = Branches(br.parent[b0:b1], br.depth[b0:b1], br.rel_rot[b0:b1], br.attach[b0:b1], br.length[b0:b1],
                    br.radius[b0:b1], br.eff_mass[b0:b1], br.base0[b0:b1], br.tip0[b0:b1], br.held[b0:b1])
    st_t = Pose(st.u[b0:b1], st.v[b0:b1], st.rot[b0:b1], st.pos[b0:b1], st.tip[b0:b1], st.ex[b0:b1], st.ez[b0:b1])
    sc_t = Scratch(sc.du[b0:b1], sc.changed[b0:b1], sc.still[b0:b1])
    cand, found, found_pairs = lst.cand, lst.found, slots.found_pairs
    first = slots.first[t]
    for _ in range(6):
        m = slots.used[t]
        lst_t = Pairs(cand[s0:s0 + m], lst.gap[s0:s0 + m], lst.lower[s0:s0 + m], lst.stats[t], found[s0:s0 + k],
                      lst.c_pair[s0:s0 + k], lst.c_n[s0:s0 + k], lst.c_err[s0:s0 + k], lst.c_s[s0:s0 + k],
                      lst.c_t[s0:s0 + k])
        n = _contact_pass(lst_t, mv_t, br_t, prm, st_t, sc_t, velocities, first)
        if n >= 0:
            if first:  # the pairs in contact, as forest indices (the list may be rebuilt below)
                slots.n_found[t] = n
                for q in range(n):
                    found_pairs[s0 + q, 0] = cand[s0 + found[s0 + q], 0] + b0
                    found_pairs[s0 + q, 1] = cand[s0 + found[s0 + q], 1] + b0
            first = False
            if lst.stats[t, 3] == 0:
                break
        # a rebuild before the frame's first pass covers this frame's steps; after it, the projection's only
        g = mv_t.step if first else sc_t.still
        c2, g2, l2 = _tree_build(st_t.pos, st_t.tip, br_t.radius, br_t.parent, prm.reach, slots.cell[t], g,
                                 br_t.base0, br_t.tip0, prm.gap)
        m = c2.shape[0]
        if m > k:
            slots.need[t] = m
            slots.phase[t] = 1 if first else 2
            return
        cand[s0:s0 + m] = c2
        lst.gap[s0:s0 + m] = g2
        lst.lower[s0:s0 + m] = l2
        slots.used[t] = m
        mv_t.ref_base[:] = st_t.pos
        mv_t.ref_tip[:] = st_t.tip
        mv_t.grow[:] = g
        slots.rebuilds[t] += 1
    slots.phase[t] = 0
    if trees.start.shape[0] <= 2:
        return  # one tree: no list between trees
    b_mv = Moves(bm.ref_base[b0:b1], bm.ref_tip[b0:b1], bm.prev_base[b0:b1], bm.prev_tip[b0:b1], bm.grow[b0:b1],
                 bm.step[b0:b1])
    m1, m2, f1, f2 = _max_moved(prm.tips_only, st_t, b_mv, br_t.parent, bm.moved[b0:b1])
    bm.top[t, 0] = m1
    bm.top[t, 1] = m2
    bm.top[t, 2] = f1
    bm.top[t, 3] = f2
    bm.snap_base[b0:b1] = st_t.pos
    bm.snap_tip[b0:b1] = st_t.tip


@njit(cache=True, fastmath=FASTMATH, parallel=True)
def _forest_resolve(todo, slots, lst, mv, br, trees, prm, st, sc, bm, velocities):  # pragma: no cover - compiled
    """The trees ``todo``, in parallel (each writes only its own slices).
    (It hands the groups on as they came: :func:`_tree_resolve` names them;
    a parallel kernel that names them itself does not compile in numba 0.68.)"""
    for q in prange(todo.shape[0]):
        _tree_resolve(todo[q], slots, lst, mv, br, trees, prm, st, sc, bm, velocities)



@njit(cache=True)
def _between_cells(r0, n_out, s_key, s_own, e_tree, run_end, box, c0, query, out_i, out_j):  # pragma: no cover
    """:func:`_grid_pairs_between`'s pair loop, from the cell that starts at
    entry ``r0``, appending to ``out_*[n_out:]``. Returns (pairs now, the
    entry to go on from: ``total`` when done, else the first cell whose
    pairs might not fit, pairs that cell may add). (The buffers are grown by
    the caller: an array assigned anew inside this loop cost numba reference
    counting on every iteration, three quarters of the query's time.)"""
    total = s_key.shape[0]
    cap = out_i.shape[0]
    while r0 < total:
        key = s_key[r0]
        r1 = r0 + 1
        while r1 < total and s_key[r1] == key:
            r1 += 1
        if run_end[r0] < r1:  # two trees or more in the cell
            k = r1 - r0
            if n_out + k * (k - 1) // 2 > cap:
                return n_out, r0, k * (k - 1) // 2
            for p in range(r0, r1):
                lx = box[p, 0]
                ly = box[p, 1]
                lz = box[p, 2]
                hx = box[p, 3]
                hy = box[p, 4]
                hz = box[p, 5]
                i = s_own[p]
                qp = query[e_tree[p]]
                q = run_end[p]
                while q < r1:
                    if not (qp or query[e_tree[q]]):
                        q = run_end[q]
                        continue
                    if (lx > box[q, 3] or box[q, 0] > hx or ly > box[q, 4] or box[q, 1] > hy
                            or lz > box[q, 5] or box[q, 2] > hz):
                        q += 1
                        continue
                    j = s_own[q]
                    q += 1
                    if ((max(c0[i, 0], c0[j, 0]) << 42) | (max(c0[i, 1], c0[j, 1]) << 21)
                            | max(c0[i, 2], c0[j, 2])) != key:
                        continue
                    out_i[n_out] = i
                    out_j[n_out] = j
                    n_out += 1
        r0 = r1
    return n_out, total, 0


@njit(cache=True)
def _grid_pairs_between(base, tip, radius, tree_of, query, reach, cell, grow):  # pragma: no cover - compiled
    """:func:`_grid_pairs` for the pairs of two different trees, one of them
    marked in ``query`` (``tree_of``: each capsule's tree, ascending with the
    capsule's index, as in a forest): the same boxes, cells and pairs, but a
    cell's entries of one tree are never tested against each other, nor two
    entries of trees not queried. The entries of a cell lie in capsule
    order, so each tree's are a run: a run is skipped whole. (In 100 paper
    trees swaying in ``full``, four fifths of the box tests of
    :func:`_grid_pairs` over the same entries were pairs of one tree or of
    two trees not queried.)"""
    n = base.shape[0]
    lo, hi, c0, c1, s_key, s_own, box = _grid_entries(base, tip, radius, reach, cell, grow)
    total = s_key.shape[0]
    e_tree = np.empty(total, np.int64)
    for p in range(total):
        e_tree[p] = tree_of[s_own[p]]
    # the end of each entry's run of one tree within its cell (entries of a cell are in branch order, so by tree)
    run_end = np.empty(total, np.int64)
    for p in range(total - 1, -1, -1):
        if p + 1 < total and s_key[p + 1] == s_key[p] and e_tree[p + 1] == e_tree[p]:
            run_end[p] = run_end[p + 1]
        else:
            run_end[p] = p + 1
    out_i = np.empty(max(16, 4 * n), np.int64)
    out_j = np.empty(max(16, 4 * n), np.int64)
    n_out, r0, need = _between_cells(0, 0, s_key, s_own, e_tree, run_end, box, c0, query, out_i, out_j)
    while r0 < total:  # the buffers filled up at the cell from r0: larger ones, and on from there
        room = max(2 * out_i.shape[0], n_out + need)
        grown = np.empty(room, np.int64)
        grown[:n_out] = out_i[:n_out]
        out_i = grown
        grown = np.empty(room, np.int64)
        grown[:n_out] = out_j[:n_out]
        out_j = grown
        n_out, r0, need = _between_cells(r0, n_out, s_key, s_own, e_tree, run_end, box, c0, query, out_i, out_j)
    return _sorted_pairs(out_i, out_j, n_out, n)


@njit(cache=True, parallel=True)
def _between_query(pos, tip, radius, tree_of, bs, query, reach, cell, g, base0, tip0, gap):  # pragma: no cover
    """The pairs between trees that involve a tree marked in ``query``
    (global indices, sorted), within ``r_i + r_j + reach + g_i + g_j``.
    Each tree's box is its capsules' boxes grown by the radius, ``reach / 2``
    and ``g``. Then, for each queried tree ``t`` in parallel (``prange``,
    one tree at a time): its branches whose box meets the box of a
    neighbour ``w`` (a tree whose box meets its own, not queried or after
    ``t``: a pair of two queried trees is the earlier one's) and those
    neighbours' branches whose box meets ``t``'s, the grid over them
    (:func:`_grid_pairs_between`, testing only the pairs with ``t``) and the
    filter. Each tree's pairs go to its own slot; the slots are merged and
    sorted at the end, so the list does not depend on the thread count.
    (Serial, this query took 0.8 ms for each tree of 1,160 branches queried
    in the 100-tree forest, most frames a few trees.)"""
    n_tree = bs.shape[0] - 1
    n = pos.shape[0]
    tlo = np.empty((n_tree, 3))
    thi = np.empty((n_tree, 3))
    for t in prange(n_tree):
        for a in range(3):
            tlo[t, a] = 1e300
            thi[t, a] = -1e300
        for i in range(bs[t], bs[t + 1]):
            w = radius[i] + 0.5 * reach + g[i]
            for a in range(3):
                tlo[t, a] = min(tlo[t, a], min(pos[i, a], tip[i, a]) - w)
                thi[t, a] = max(thi[t, a], max(pos[i, a], tip[i, a]) + w)
    n_q = 0
    for t in range(n_tree):
        if query[t]:
            n_q += 1
    tasks = np.empty(n_q, np.int64)
    k = 0
    for t in range(n_tree):
        if query[t]:
            tasks[k] = t
            k += 1
    cap = 64
    for q in range(n_q):
        cap = max(cap, 2 * (bs[tasks[q] + 1] - bs[tasks[q]]))
    todo = tasks.copy()
    slot_of = np.arange(n_q)
    found = np.zeros(n_q, np.int64)
    out = np.empty((n_q, cap, 2), np.int64)
    out_gap = np.empty((n_q, cap))
    out_low = np.empty((n_q, cap))
    while todo.shape[0] > 0:
        for q in prange(todo.shape[0]):
            slot = slot_of[q]
            pairs, pg, pl = _between_query_tree(todo[q], pos, tip, radius, tree_of, bs, query, reach, cell, g, base0,
                                                tip0, gap, tlo, thi)
            m = pairs.shape[0]
            found[slot] = m
            if m <= out.shape[1]:
                for p in range(m):
                    out[slot, p, 0] = pairs[p, 0]
                    out[slot, p, 1] = pairs[p, 1]
                    out_gap[slot, p] = pg[p]
                    out_low[slot, p] = pl[p]
        # a slot too small (rare): every slot larger, and those trees again
        need = 0
        for q in range(n_q):
            need = max(need, found[q])
        if need <= out.shape[1]:
            break
        over = 0
        for q in range(n_q):
            if found[q] > out.shape[1]:
                over += 1
        grown = np.empty((n_q, 2 * need, 2), np.int64)
        grown_gap = np.empty((n_q, 2 * need))
        grown_low = np.empty((n_q, 2 * need))
        for q in range(n_q):
            for p in range(min(found[q], out.shape[1])):
                grown[q, p, 0] = out[q, p, 0]
                grown[q, p, 1] = out[q, p, 1]
                grown_gap[q, p] = out_gap[q, p]
                grown_low[q, p] = out_low[q, p]
        todo = np.empty(over, np.int64)
        slot_of = np.empty(over, np.int64)
        k = 0
        for q in range(n_q):
            if found[q] > out.shape[1]:
                todo[k] = tasks[q]
                slot_of[k] = q
                k += 1
        out, out_gap, out_low = grown, grown_gap, grown_low
    total = 0
    for q in range(n_q):
        total += found[q]
    flat = np.empty((total, 2), np.int64)
    flat_gap = np.empty(total)
    flat_low = np.empty(total)
    key = np.empty(total, np.int64)
    k = 0
    for q in range(n_q):
        for p in range(found[q]):
            flat[k, 0] = out[q, p, 0]
            flat[k, 1] = out[q, p, 1]
            flat_gap[k] = out_gap[q, p]
            flat_low[k] = out_low[q, p]
            key[k] = out[q, p, 0] * n + out[q, p, 1]
            k += 1
    order = np.argsort(key)  # the pairs are distinct: one order for any thread count
    res = np.empty((total, 2), np.int64)
    res_gap = np.empty(total)
    res_low = np.empty(total)
    for r in range(total):
        e = order[r]
        res[r, 0] = flat[e, 0]
        res[r, 1] = flat[e, 1]
        res_gap[r] = flat_gap[e]
        res_low[r] = flat_low[e]
    return res, res_gap, res_low


@njit(cache=True)
def _between_query_tree(t, pos, tip, radius, tree_of, bs, query, reach, cell, g, base0, tip0, gap, tlo,
                        thi):  # pragma: no cover - compiled
    """:func:`_between_query`'s work for the queried tree ``t``: its pairs
    with the trees whose boxes meet its own (not queried, or after ``t``),
    global indices, sorted, with their gaps and distances (:func:`_filter_pairs`)."""
    n_tree = bs.shape[0] - 1
    nb = np.empty(n_tree, np.int64)
    n_nb = 0
    for w in range(n_tree):
        if w == t or (query[w] and w < t):
            continue
        if (tlo[t, 0] > thi[w, 0] or tlo[w, 0] > thi[t, 0] or tlo[t, 1] > thi[w, 1]
                or tlo[w, 1] > thi[t, 1] or tlo[t, 2] > thi[w, 2] or tlo[w, 2] > thi[t, 2]):
            continue
        nb[n_nb] = w
        n_nb += 1
    mine = np.zeros(n_tree, np.bool_)
    mine[t] = True
    self_list = np.empty(1, np.int64)
    self_list[0] = t
    if n_nb == 0:
        return np.empty((0, 2), np.int64), np.empty(0), np.empty(0)
    # the branches near the other side, in index order (so each tree's are a run, as the grid needs): the
    # neighbours (ascending) with t's own in its place among them, each branch tested once
    room = bs[t + 1] - bs[t]
    for q in range(n_nb):
        room += bs[nb[q] + 1] - bs[nb[q]]
    idx = np.empty(room, np.int64)
    m = 0
    q = 0
    own_done = False
    while q < n_nb or not own_done:
        if not own_done and (q == n_nb or t < nb[q]):
            for i in range(bs[t], bs[t + 1]):
                if _box_meets_trees(i, pos, tip, radius, reach, g, tlo, thi, nb, n_nb):
                    idx[m] = i
                    m += 1
            own_done = True
        else:
            w = nb[q]
            for i in range(bs[w], bs[w + 1]):
                if _box_meets_trees(i, pos, tip, radius, reach, g, tlo, thi, self_list, 1):
                    idx[m] = i
                    m += 1
            q += 1
    sub_pos = np.empty((m, 3))
    sub_tip = np.empty((m, 3))
    sub_r = np.empty(m)
    sub_g = np.empty(m)
    sub_tree = np.empty(m, np.int64)
    for q in range(m):
        i = idx[q]
        for a in range(3):
            sub_pos[q, a] = pos[i, a]
            sub_tip[q, a] = tip[i, a]
        sub_r[q] = radius[i]
        sub_g[q] = g[i]
        sub_tree[q] = tree_of[i]
    raw = _grid_pairs_between(sub_pos, sub_tip, sub_r, sub_tree, mine, reach, cell, sub_g)
    pairs = np.empty((raw.shape[0], 2), np.int64)
    for p in range(raw.shape[0]):
        pairs[p, 0] = idx[raw[p, 0]]
        pairs[p, 1] = idx[raw[p, 1]]
    return _filter_pairs(pairs, pos, tip, radius, reach, g, base0, tip0, gap)


@njit(cache=True)
def _box_meets_trees(i, pos, tip, radius, reach, g, tlo, thi, trees, n_trees):  # pragma: no cover - compiled
    """Whether branch ``i``'s box (grown by its radius, ``reach / 2`` and
    ``g[i]``) meets the box of any of the first ``n_trees`` of ``trees``."""
    w = radius[i] + 0.5 * reach + g[i]
    lx = min(pos[i, 0], tip[i, 0]) - w
    ly = min(pos[i, 1], tip[i, 1]) - w
    lz = min(pos[i, 2], tip[i, 2]) - w
    hx = max(pos[i, 0], tip[i, 0]) + w
    hy = max(pos[i, 1], tip[i, 1]) + w
    hz = max(pos[i, 2], tip[i, 2]) + w
    for q in range(n_trees):
        u = trees[q]
        if not (lx > thi[u, 0] or tlo[u, 0] > hx or ly > thi[u, 1] or tlo[u, 1] > hy
                or lz > thi[u, 2] or tlo[u, 2] > hz):
            return True
    return False


@njit(cache=True, fastmath=FASTMATH)
def _pose_tree(q, touched_list, trees, br, st, bm, changed, posed, far_of):  # pragma: no cover - compiled
    """Pose the changed branches of tree ``touched_list[q]`` (``_pose_changed``
    on its slice, with the moves of the list between trees ``bm``) and copy
    their poses into ``bm.snap_*``."""
    t = touched_list[q]
    b0 = trees.start[t]
    b1 = trees.start[t + 1]
    br_t = Branches(br.parent[b0:b1], br.depth[b0:b1], br.rel_rot[b0:b1], br.attach[b0:b1], br.length[b0:b1],
                    br.radius[b0:b1], br.eff_mass[b0:b1], br.base0[b0:b1], br.tip0[b0:b1], br.held[b0:b1])
    st_t = Pose(st.u[b0:b1], st.v[b0:b1], st.rot[b0:b1], st.pos[b0:b1], st.tip[b0:b1], st.ex[b0:b1], st.ez[b0:b1])
    mv_t = Moves(bm.ref_base[b0:b1], bm.ref_tip[b0:b1], bm.prev_base[b0:b1], bm.prev_tip[b0:b1], bm.grow[b0:b1],
                 bm.step[b0:b1])
    k, f, f2 = _pose_changed(br_t.parent, br_t.rel_rot, br_t.attach, br_t.length, st_t.u, changed[b0:b1], st_t.rot,
                             st_t.pos, st_t.tip, st_t.ex, st_t.ez, mv_t.ref_base, mv_t.ref_tip, mv_t.grow,
                             mv_t.step, b1 - b0)
    posed[q] = k
    far_of[q, 0] = f
    far_of[q, 1] = f2
    pos, tip, snap_base, snap_tip = st.pos, st.tip, bm.snap_base, bm.snap_tip
    for i in range(b0, b1):
        if changed[i]:
            for a in range(3):
                snap_base[i, a] = pos[i, a]
                snap_tip[i, a] = tip[i, a]


@njit(cache=True, fastmath=FASTMATH)
def _between_pass(lst, bm, br, trees, prm, st, sc, top1, top2, velocities, first):  # pragma: no cover - compiled
    """:func:`_contact_pass` for the list of pairs between trees ``lst``, on
    the whole forest's arrays (``br.parent``: each tree's own, ``trees.parent``:
    the forest's), with the moves ``bm``. ``top1``, ``top2``: the two largest
    moves of two trees since their last query (``ForestContacts.resolve`` has
    checked that they stay within the skin). Every branch this pass poses
    gets its new pose in ``bm.snap_*`` too (the caller's next ``prev``).
    Returns the number of contacts of the first round (also in
    ``lst.stats[0]`` when ``first``)."""
    lst, bm, br, trees, prm, st, sc = Pairs(*lst), Between(*bm), Branches(*br), Trees(*trees), Params(*prm), \
        Pose(*st), Scratch(*sc)
    mv = Moves(bm.ref_base, bm.ref_tip, bm.prev_base, bm.prev_tip, bm.grow, bm.step)
    cand, c_pair, stats, changed, bs, tree_of = lst.cand, lst.c_pair, lst.stats, sc.changed, trees.start, \
        trees.tree_of
    moved = top1 + top2
    max_rows = 2 * (int(br.depth.max()) + 1)
    n_total = 0
    n_cross = 0
    stale = False
    n_tree = bs.shape[0] - 1
    touched = np.zeros(n_tree, np.bool_)
    touched_list = np.zeros(n_tree, np.int64)  # the trees the last round posed
    n_touched = 0
    posed = np.zeros(n_tree, np.int64)
    far_of = np.zeros((n_tree, 2))
    for rnd in range(BETWEEN_ROUNDS):
        n_c, n_x, worst = _round_narrow(rnd, first, lst, st.pos, st.tip, br.radius, mv.step, mv.prev_base,
                                        mv.prev_tip, changed)
        stale = False
        if rnd == 0:
            n_total = n_c
            n_cross = n_x
        correct_v = velocities and first and rnd == 0
        if n_c == 0 or (worst >= 0.0 and not correct_v):
            break
        stats[2] += 1
        for q in range(n_touched):  # the last round's marks
            t = touched_list[q]
            for i in range(bs[t], bs[t + 1]):
                changed[i] = False
        # a contact's chains stay in the two trees of its pair: those trees are posed again
        for t in range(n_tree):
            touched[t] = False
        for c in range(n_c):
            touched[tree_of[cand[c_pair[c], 0]]] = True
            touched[tree_of[cand[c_pair[c], 1]]] = True
        n_touched = 0
        for t in range(n_tree):
            if touched[t]:
                touched_list[n_touched] = t
                n_touched += 1
        _solve(lst, n_c, st, br, trees.parent, prm, correct_v, max_rows, sc)
        for q in range(n_touched):
            _pose_tree(q, touched_list, trees, br, st, bm, changed, posed, far_of)
        n_posed = 0
        far = _LOW
        far2 = _LOW
        for q in range(n_touched):
            n_posed += posed[q]
            far, far2 = _two_largest(far, far2, far_of[q, 0], _LOW)
            far, far2 = _two_largest(far, far2, far_of[q, 1], _LOW)
        stale = True
        top1, top2 = _two_largest(top1, top2, far, far2)
        moved = top1 + top2
        if worst >= 0.0 and n_posed == 0:
            break
    if stale:
        _lower_by_moves(cand, changed, mv.step, lst.lower)
    for q in range(n_touched):
        t = touched_list[q]
        for i in range(bs[t], bs[t + 1]):
            changed[i] = False
    if first:
        stats[0] = n_total
        stats[1] = n_cross
    stats[3] = 1 if moved > 2.0 * prm.half_skin else 0
    return n_total


@njit(cache=True)
def _query_merge(old, old_gap, old_lower, new, new_gap, new_lower, query, tree_of):  # pragma: no cover
    """The list between trees after a query: the old pairs of trees not
    queried and the new pairs, merged in (i, j) order (both are sorted)."""
    n_old = 0
    for p in range(old.shape[0]):
        if not (query[tree_of[old[p, 0]]] or query[tree_of[old[p, 1]]]):
            n_old += 1
    m = n_old + new.shape[0]
    out = np.empty((m, 2), np.int64)
    gap = np.empty(m)
    lower = np.empty(m)
    p = 0
    q = 0
    for k in range(m):
        while p < old.shape[0] and (query[tree_of[old[p, 0]]] or query[tree_of[old[p, 1]]]):
            p += 1
        take_old = q >= new.shape[0] or (p < old.shape[0] and (
            old[p, 0] < new[q, 0] or (old[p, 0] == new[q, 0] and old[p, 1] < new[q, 1])))
        if take_old:
            out[k, 0] = old[p, 0]
            out[k, 1] = old[p, 1]
            gap[k] = old_gap[p]
            lower[k] = old_lower[p]
            p += 1
        else:
            out[k, 0] = new[q, 0]
            out[k, 1] = new[q, 1]
            gap[k] = new_gap[q]
            lower[k] = new_lower[q]
            q += 1
    return out, gap, lower


@njit(cache=True)
def _query_prepare(query, first, step, moved, bs, pos, tip, ref_base, ref_tip, g):  # pragma: no cover
    """Before a query: each branch's growth ``g`` (its frame step before the
    frame's first pass; for the branches of the trees not queried, plus how
    far each has moved since its tree's query, ``moved``: a pair not listed
    is then the skin away less the two branches' own moves since their
    trees' queries); the queried trees' moves count from this pose
    (``ref_*``). (Each branch's own move, not its tree's largest: in a
    swaying tree the branches low in the crown move less than its top, and
    the boxes, and the pairs listed, grow by less.)"""
    for t in range(bs.shape[0] - 1):
        for i in range(bs[t], bs[t + 1]):
            g[i] = (step[i] if first else 0.0) + (0.0 if query[t] else max(moved[i], 0.0))
        if query[t]:
            for i in range(bs[t], bs[t + 1]):
                for a in range(3):
                    ref_base[i, a] = pos[i, a]
                    ref_tip[i, a] = tip[i, a]


@njit(cache=True, fastmath=FASTMATH, parallel=True)
def _between_halves(west, east, bm, br, trees, prm, st, sc, top1, top2, velocities, first):  # pragma: no cover
    """:func:`_between_pass` for the pairs inside each half of the forest
    (``west``, ``east``), the two halves in parallel (their trees are
    disjoint); the contacts of each in its ``stats[0]`` when ``first``.
    (It hands the groups on as they came: :func:`_between_pass` names them;
    a parallel kernel that names them itself does not compile in numba 0.68.)"""
    for q in prange(2):
        if q == 0:
            _between_pass(west, bm, br, trees, prm, st, sc, top1, top2, velocities, first)
        else:
            _between_pass(east, bm, br, trees, prm, st, sc, top1, top2, velocities, first)
