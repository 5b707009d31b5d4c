"""Branch-branch contact (treesway.contacts): capsules that touch separate and
stop, a tree at rest stays at rest, no energy gain, contacts across the trees
of a forest, the broad phase against every pair, no overlaps at rest for any
preset, and --collisions off gives the motion without the contact pass."""

import numpy as np
import pytest

from treesway.contacts import (
    ContactParams,
    Contacts,
    ForestContacts,
    capsule_pairs,
    closest_points,
    contact_pairs_reference,
    rest_overlaps,
    segment_distances,
)
from treesway.dynamics import DynamicsParams, Simulator
from treesway.model import Materials, build_model, forest
from treesway.trees.presets import PRESET_PARAMS
from treesway.trees.presets import make_tree as preset
from treesway.validate import ParameterError
from treesway.wind import WindField, WindParams, named_wind

CALM = WindParams(speed=0.0, turbulence=0.0)
R = 0.01  # limb radius, m
GAP = 0.03  # surface gap of the crossing limbs at rest, m


def crossing_limbs(gap: float = GAP, damping_ratio: float = 0.04):
    """Two trees: fixed trunks, each with one horizontal limb 1 m long; limb 1
    (along +X) passes under limb 3 (along +Z) at their midpoints, ``gap`` m
    apart surface to surface."""
    h = 1.0
    top = h + 2 * R + gap
    base = np.array([[0.0, 0, 0], [0, h, 0], [0.5, 0, -0.5], [0.5, top, -0.5]])
    axis = np.array([[0.0, 1, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    return build_model(np.array([-1, 0, -1, 2]), base, axis, np.array([h, 1.0, top, 1.0]),
                       np.array([0.05, R, 0.05, R]), materials=Materials(damping_ratio=damping_ratio))


def limb_distance(st) -> float:
    return float(segment_distances(np.array([[1, 3]]), st.pos, st.tip)[0])


def energy(model, st) -> float:
    """Kinetic + spring energy of every bending direction that moves, J."""
    free = model.branch_parent >= 0
    m, k = model.branch_eff_mass[free, None], model.branch_stiffness[free, None]
    return float(np.sum(0.5 * m * st.v[free] ** 2 + 0.5 * k * st.u[free] ** 2))


def _sim(model, wind=CALM, **dyn):
    """The paper's model: each branch's energy on its own spring is the energy of :func:`energy`."""
    return Simulator(model, WindField(wind), DynamicsParams(**{"model": "paper", **dyn}))


# ---- two capsules ------------------------------------------------------------------


def test_two_capsules_pushed_together_stay_apart_then_separate_and_stop():
    m = crossing_limbs()
    k = float(m.branch_stiffness[1])
    push = np.array([0.0, 0.15 * k, 0.0])  # lifts limb 1's tip 15 cm: 7.5 cm at the crossing, 3 cm away
    runs = {}
    for on in (False, True):
        sim = _sim(m, collisions=on)
        sim.state.force_ext[1] = push
        d_push = []
        for _ in range(72):  # 3 s pushed
            sim.step(1 / 24)
            d_push.append(limb_distance(sim.state))
        sim.state.force_ext[1] = 0.0
        d_free = []
        for _ in range(240):  # 10 s released
            sim.step(1 / 24)
            d_free.append(limb_distance(sim.state))
        runs[on] = (np.array(d_push), np.array(d_free), sim)
    assert runs[False][0].min() < 2 * R - 0.01  # without contact limb 1 passes through limb 3
    d_push, d_free, sim = runs[True]
    assert d_push.min() >= 2 * R  # with contact: never overlapping, in any frame
    assert d_free.min() >= 2 * R
    assert sim.contacts.total_contacts > 0
    assert sim.state.u[3, :].any()  # limb 3 was pushed up by limb 1 (and the trunks held)
    # released, both ring down to rest: they separate and stop
    assert d_free[-1] == pytest.approx(2 * R + GAP, abs=2e-3)
    assert np.abs(sim.state.v).max() < 5e-3
    assert sim.contacts.n_contacts == 0


def test_two_capsules_started_overlapping_are_pushed_apart_and_come_to_rest():
    m = crossing_limbs()
    from treesway.dynamics.kernels import kinematics
    from treesway.dynamics.pack import pack_branches

    sim = _sim(m)
    st = sim.state
    up = np.array([0.0, 1.0, 0.0])
    # limb 1's tip lifted 9 cm: 4.5 cm at the crossing, 1.5 cm into limb 3 (less than its radius past the axis)
    st.u[1] = (0.09 * (st.ex[1] @ up), 0.09 * (st.ez[1] @ up))
    kinematics(pack_branches(m), st.arrays())
    assert limb_distance(st) < 2 * R - 0.01
    d = []
    e = []
    for _ in range(24 * 12):
        sim.step(1 / 24)
        d.append(limb_distance(sim.state))
        e.append(energy(m, sim.state))
    assert min(d) >= 2 * R  # apart from the first frame on
    assert e[-1] < 1e-3 * max(e)  # and at rest
    assert np.abs(sim.state.v).max() < 1e-3


# ---- no jitter, no energy gain -----------------------------------------------------------


def test_a_resting_tree_in_calm_air_stays_exactly_at_rest():
    """Pairs that nearly touch at rest (1 mm, inside the contact gap) and a
    pair that overlaps at rest get no push: nothing moves."""
    near = crossing_limbs(gap=0.001)
    over = crossing_limbs(gap=-0.005)
    assert rest_overlaps(near).size == 0 and rest_overlaps(over).tolist() == [[1, 3]]
    small = preset("small")
    for m in (near, over, small):
        sim = _sim(m)
        assert sim.contacts is not None
        for _ in range(120):
            sim.step(1 / 24)
        assert not sim.state.u.any() and not sim.state.v.any(), m.name
        assert sim.contacts.total_contacts == 0
    assert Contacts(over).rest_overlaps.tolist() == [[1, 3]]


def test_info_says_which_pairs_overlap_at_rest():
    from treesway.trees.info import tree_info

    info = tree_info(crossing_limbs(gap=-0.005))  # the two crossing limbs are two trees' limbs
    assert info["overlapping_pairs_at_rest"] == 1 and info["overlapping_pairs_between_trees_at_rest"] == 1
    assert tree_info(crossing_limbs())["overlapping_pairs_at_rest"] == 0
    info = tree_info(preset("small"))  # one tree: nothing between trees
    assert info["overlapping_pairs_between_trees_at_rest"] == 0
    # two copies of a tree 0.2 m apart: their crowns interlock, and every overlap is between them
    small = preset("small")
    two = forest([small, small], np.array([[0.0, 0, 0], [0.2, 0, 0]]))
    info = tree_info(two)
    assert info["overlapping_pairs_at_rest"] > 0
    assert info["overlapping_pairs_between_trees_at_rest"] == info["overlapping_pairs_at_rest"]


def test_contact_never_adds_energy():
    """Undamped limbs (no structural damping, no air drag): limb 1 is thrown
    up into limb 3. Without contact the energy stays what it was; with contact
    it never rises above that, and the inelastic impacts take some away."""
    m = crossing_limbs(damping_ratio=0.0)
    e = {}
    for on in (False, True):
        sim = _sim(m, collisions=on, wood_drag_cd=0.0)
        st = sim.state
        up = np.array([0.0, 1.0, 0.0])
        st.v[1] = (2.0 * (st.ex[1] @ up), 2.0 * (st.ez[1] @ up))  # 2 m/s up: 10 cm at the tip, 3 cm gap at mid
        e0 = energy(m, st)
        series = []
        for _ in range(24 * 8):
            sim.step(1 / 24)
            series.append(energy(m, sim.state))
        e[on] = (e0, np.array(series), sim)
    e0, off, _ = e[False]
    _, on, sim = e[True]
    assert sim.contacts.total_contacts > 0
    bound = max(e0, off.max())
    assert on.max() <= bound * (1 + 1e-3)
    assert on[-1] < 0.9 * off[-1]


@pytest.fixture(scope="module")
def two_small_trees():
    """Two small trees 0.6 m apart, the second turned 2 rad: their crowns
    interleave (no pair overlapping at rest)."""
    s = preset("small")
    return forest([s, s], np.array([[0.0, 0, 0], [0.6, 0, 0]]), yaw=np.array([0.0, 2.0]))


@pytest.mark.parametrize("model, most", [("paper", 0), ("full", 2)])
def test_forest_contacts_across_trees(two_small_trees, model, most):
    """Branches of two trees stay apart in a storm. The paper's model (trunks
    held): no pair overlaps after the pass. The full model (the default,
    trunks swaying): measured one pair in one frame of 192, 0.23 mm deep (a
    free trunk's fast approach that the pass's iterations do not quite close;
    1.1 mm before the chains ran to the fork)."""
    f = two_small_trees
    assert rest_overlaps(f).size == 0
    storm = WindField(named_wind("storm", model="paper"))
    overlaps_between = {}
    contacts_between = 0
    for on in (False, True):
        sim = Simulator(f, storm, DynamicsParams(model=model, collisions=on))
        overlaps_between[on] = 0
        for _ in range(24 * 8):
            sim.step(1 / 24)
            st = sim.state
            over = capsule_pairs(st.pos, st.tip, f.branch_radius, f.branch_parent)
            overlaps_between[on] += int(np.sum(f.branch_tree[over[:, 0]] != f.branch_tree[over[:, 1]]))
            if on:
                pairs = sim.contacts.pairs
                contacts_between += int(np.sum(f.branch_tree[pairs[:, 0]] != f.branch_tree[pairs[:, 1]]))
    assert overlaps_between[False] > 5  # without contact, branches of one tree pass through the other's
    assert overlaps_between[True] <= most
    assert contacts_between > 5


def _storm_state(f, frames: int):
    """A state of forest ``f`` after ``frames`` frames of a storm without contact (crowns overlapping)."""
    sim = Simulator(f, WindField(named_wind("storm", model="paper")), DynamicsParams(collisions=False))
    for _ in range(frames):
        sim.step(1 / 24)
    return sim.state


def test_forest_pass_finds_the_pairs_the_single_list_finds():
    """A forest's pass (each tree's own list, then the list between trees)
    finds, in bent poses, the pairs in contact inside each tree that one list
    over the whole forest finds, and its list between trees holds every pair
    of two trees that the single list finds in contact (a wide contact gap,
    so that there are many; the pairs between trees are looked at after the
    trees' own projections, which move them a little)."""
    from treesway.dynamics import kernels
    from treesway.dynamics.pack import pack_branches

    pt = preset("paper")
    f = forest([pt, pt], np.array([[0.0, 0, 0], [4.0, 0, 0.5]]), yaw=np.array([0.0, 2.0]))
    tree = f.branch_tree
    inside = between = 0
    rng = np.random.default_rng(5)
    for frames in (30, 60):
        st = _storm_state(f, frames)
        st.u += 0.1 * f.branch_length[:, None] * rng.normal(size=st.u.shape)  # bent every which way
        kernels.kinematics(pack_branches(f), st.arrays())
        wide = ContactParams(gap_m=0.08)
        one, two = Contacts(f, wide), ForestContacts(f, wide)
        one.resolve(st.copy())
        two.resolve(st.copy())
        p1, p2 = one.pairs, two.pairs
        same1, same2 = tree[p1[:, 0]] == tree[p1[:, 1]], tree[p2[:, 0]] == tree[p2[:, 1]]
        assert set(map(tuple, p1[same1].tolist())) == set(map(tuple, p2[same2].tolist()))
        listed = set(map(tuple, two.between_candidates.tolist()))
        assert set(map(tuple, p1[~same1].tolist())) <= listed
        inside += int(same1.sum())
        between += int((~same1).sum())
    assert inside > 100 and between > 20


def test_list_between_trees_holds_the_pairs_every_pair_finds(two_small_trees):
    from treesway.contacts import _between_query

    m = forest([two_small_trees, preset("small")], np.array([[0.0, 0, 0], [0.5, 0, 0.4]]))
    rng = np.random.default_rng(7)
    found = 0
    for scale in (0.2, 0.5):
        base = m.branch_base + scale * rng.normal(size=(m.n_branch, 3))
        tip = m.branch_tip + scale * rng.normal(size=(m.n_branch, 3))
        want = {p for p in contact_pairs_reference(m, base, tip, reach=0.1)
                if m.branch_tree[p[0]] != m.branch_tree[p[1]]}
        got, _gap, _lower = _between_query(base, tip, m.branch_radius, m.branch_tree.astype(np.int64),
                                           m.tree_branch_start.astype(np.int64), np.ones(m.n_tree, np.bool_),
                                           0.1, 0.3, np.zeros(m.n_branch), m.branch_base, m.branch_tip, 0.0)
        assert set(map(tuple, got.tolist())) == want
        found += len(want)
    assert found > 10


def test_query_between_trees_is_the_filter_over_every_pair_of_the_queried_trees():
    """The query between trees (the grid that tests only the entries of two
    different trees, one queried) lists exactly the pairs, gaps and
    distances that the filter gives over every pair of two trees with one
    queried, each box grown by its own ``g``."""
    from treesway.contacts import _between_query
    from treesway.contacts.kernels import _filter_pairs

    s = preset("small")
    m = forest([s, s, s, s], np.array([[0.0, 0, 0], [0.6, 0, 0], [0.0, 0, 0.7], [0.7, 0, 0.6]]),
               yaw=np.array([0.0, 2.0, 4.0, 1.0]))
    tree = m.branch_tree.astype(np.int64)
    rng = np.random.default_rng(11)
    i, j = np.triu_indices(m.n_branch, 1)
    across = tree[i] != tree[j]
    i, j = i[across], j[across]
    found = 0
    for scale, query in ((0.05, [True, False, False, True]), (0.2, [False, True, False, False]),
                         (0.1, [True, True, True, True])):
        query = np.array(query)
        base = m.branch_base + scale * rng.normal(size=(m.n_branch, 3))
        tip = m.branch_tip + scale * rng.normal(size=(m.n_branch, 3))
        g = 0.05 * rng.random(m.n_branch)
        args = (m.branch_radius, 0.1, g, m.branch_base, m.branch_tip, 0.002)
        mine = query[tree[i]] | query[tree[j]]
        every = np.ascontiguousarray(np.stack([i[mine], j[mine]], axis=1), np.int64)
        want = _filter_pairs(every, base, tip, args[0], args[1], g, args[3], args[4], args[5])
        got = _between_query(base, tip, m.branch_radius, tree, m.tree_branch_start.astype(np.int64), query, 0.1,
                             0.3, g, m.branch_base, m.branch_tip, 0.002)
        for a, b in zip(got, want):
            np.testing.assert_array_equal(a, b)
        found += len(want[0])
    assert found > 100


def test_query_between_trees_that_outgrows_its_slots_lists_the_same_pairs():
    """Each queried tree's pairs go to a slot sized from its branch count;
    a tree blown into its neighbour's crown (3 m apart at rest, 5 cm in this
    pose) has many more pairs than that, and the query, rerun in larger
    slots, still lists exactly the filter's pairs over every pair of the two."""
    from treesway.contacts import _between_query
    from treesway.contacts.kernels import _filter_pairs

    s = preset("small")
    m = forest([s, s, s], np.array([[0.0, 0, 0], [3.0, 0, 0], [30.0, 0, 0]]))
    tree = m.branch_tree.astype(np.int64)
    base, tip = m.branch_base.copy(), m.branch_tip.copy()
    base[tree == 1, 0] -= 2.95
    tip[tree == 1, 0] -= 2.95
    i, j = np.triu_indices(m.n_branch, 1)
    keep = (tree[i] != tree[j]) & ((tree[i] == 0) | (tree[j] == 0))
    every = np.ascontiguousarray(np.stack([i[keep], j[keep]], axis=1), np.int64)
    g = np.zeros(m.n_branch)
    want = _filter_pairs(every, base, tip, m.branch_radius, 0.3, g, m.branch_base, m.branch_tip, 0.002)
    assert len(want[0]) > 4 * s.n_branch  # more than twice the first slot (2 pairs a branch)
    got = _between_query(base, tip, m.branch_radius, tree, m.tree_branch_start.astype(np.int64),
                         np.array([True, False, False]), 0.3, 0.6, g, m.branch_base, m.branch_tip, 0.002)
    for a, b in zip(got, want):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("spread, cell", [(0.05, 1.0), (0.6, 0.25)])
def test_grid_between_trees_with_crowded_cells_lists_every_overlapping_box(spread, cell):
    """The grid between trees writes its pairs into buffers of 4 pairs a
    capsule and, when a cell's pairs might not fit, grows them and goes on
    from that cell: capsules crowded into one cell (spread 5 cm) or a few
    (60 cm, 25 cm cells), far more pairs than the first buffers hold, still
    give exactly the boxes that overlap, two different trees, one queried."""
    from treesway.contacts.kernels import _grid_pairs_between

    rng = np.random.default_rng(5)
    n_tree, each = 3, 40
    n = n_tree * each
    base = spread * rng.random((n, 3))
    tip = base + 0.05 * rng.normal(size=(n, 3))
    radius = 0.01 + 0.01 * rng.random(n)
    grow = 0.02 * rng.random(n)
    tree = np.repeat(np.arange(n_tree), each).astype(np.int64)
    query = np.array([True, False, True])
    reach = 0.1
    w = (radius + 0.5 * reach + grow)[:, None]
    lo, hi = np.minimum(base, tip) - w, np.maximum(base, tip) + w
    i, j = np.triu_indices(n, 1)
    meets = ~((lo[i] > hi[j]) | (lo[j] > hi[i])).any(axis=1)
    keep = meets & (tree[i] != tree[j]) & (query[tree[i]] | query[tree[j]])
    want = {(int(a), int(b)) for a, b in zip(i[keep], j[keep])}
    assert len(want) > 4 * n  # more than the first buffers hold
    got = _grid_pairs_between(base, tip, radius, tree, query, reach, cell, grow)
    assert got.tolist() == [list(p) for p in sorted(want)]


def test_query_grown_by_each_branch_gives_the_motion_of_the_query_grown_by_its_tree(monkeypatch):
    """A query grows the other trees' boxes by each branch's own move since
    its tree's query (it was each tree's largest move): fewer pairs between
    trees, and the same contacts and the same motion, bit for bit."""
    from treesway.contacts import forest as forest_pass

    s = preset("small")
    f = forest([s, s, s], np.array([[0.0, 0, 0], [0.6, 0, 0], [0.3, 0, 0.5]]), yaw=np.array([0.0, 2.0, 4.0]))
    prepare = forest_pass._query_prepare

    def by_tree(query, first, step, moved, bs, *rest):
        largest = np.repeat(np.maximum.reduceat(moved, bs[:-1]), np.diff(bs))
        prepare(query, first, step, largest, bs, *rest)

    runs = []
    for grown_by_tree in (False, True):
        if grown_by_tree:
            monkeypatch.setattr(forest_pass, "_query_prepare", by_tree)
        sim = Simulator(f, WindField(named_wind("storm", model="paper")), DynamicsParams(fix_roots=False))
        c = sim.contacts
        pairs, listed = [], []
        for _ in range(24 * 3):
            sim.step(1 / 24)
            pairs.append(c.pairs.tolist())
            listed.append(len(c.between_candidates))
        assert c._b_rebuilds > 10 and c.n_contacts_between >= 0
        runs.append((sim.state.u.copy(), sim.state.v.copy(), pairs, np.array(listed)))
    (u, v, pairs, listed), (u2, v2, pairs2, listed2) = runs
    assert pairs == pairs2 and sum(map(len, pairs)) > 100
    np.testing.assert_array_equal(u, u2)
    np.testing.assert_array_equal(v, v2)
    assert (listed <= listed2).all() and listed.sum() < listed2.sum()


def test_forest_pass_is_the_same_for_any_thread_count(two_small_trees):
    from treesway.dynamics import set_threads

    f = forest([two_small_trees, two_small_trees], np.array([[0.0, 0, 0], [0.9, 0, 0.3]]))
    out = []
    for n in (1, 2):
        set_threads(n)
        try:
            sim = Simulator(f, WindField(named_wind("storm", model="paper")), DynamicsParams())
            for _ in range(24 * 3):
                sim.step(1 / 24)
        finally:
            set_threads(None)
        assert sim.contacts.total_contacts > 50
        out.append((sim.state.u.copy(), sim.state.v.copy()))
    np.testing.assert_array_equal(out[0][0], out[1][0])
    np.testing.assert_array_equal(out[0][1], out[1][1])


def test_forest_pass_lists_that_outgrow_their_room_give_the_same_motion(two_small_trees):
    """Each tree's candidate list lives in a slot of the forest's arrays; a
    rebuilt list that does not fit is built again in a larger slot, before or
    after the frame's first pass. Slots cut to the lists' lengths every frame
    (so that any longer list overflows) give the same motion, bit for bit."""
    f = two_small_trees
    runs = []
    for tight in (False, True):
        sim = Simulator(f, WindField(named_wind("storm", model="paper")), DynamicsParams())
        c = sim.contacts
        for _ in range(24 * 3):
            sim.step(1 / 24)
            if tight:
                c._slots(c._count.copy())
        runs.append(sim.state.u.copy())
        assert c.rebuilds > 3
    np.testing.assert_array_equal(runs[0], runs[1])


def test_moves_told_from_the_tips_give_the_same_motion():
    """A generated tree's branches start on their parent's axis, so the pass
    tells how far they moved from their tips alone (half the arrays read);
    the bound is looser only where a base is concerned, so the lists are
    rebuilt at other frames but the contacts, and the motion, are the same."""
    assert Simulator(preset("paper"), WindField(CALM), DynamicsParams()).contacts.tips_only  # generated: on the axis
    runs = [_paper_tree_with("tips_only", tips, named_wind("storm", model="paper"), DynamicsParams(), 36, 1 / 24)[0]
            for tips in (True, False)]
    np.testing.assert_array_equal(runs[0], runs[1])


def _paper_tree_with(setting: str, value, wind, dyn, frames: int, dt: float):
    """The paper tree's motion with one setting of its contact pass changed:
    its ``u`` after ``frames`` frames of ``dt`` s and the lists it built."""
    sim = Simulator(preset("paper"), WindField(wind), dyn)
    setattr(sim.contacts, setting, value)
    sim.contacts._arguments()
    for _ in range(frames):
        sim.step(dt)
    assert sim.contacts.total_contacts > 100
    return sim.state.u.copy(), sim.contacts.rebuilds


def test_the_reference_of_a_list_turns_after_a_tree_turned_whole_about_its_base():
    """A rotation about the root's base moves every branch but no distance
    between two: the list's reference pose turns with it (so it needs no
    rebuild), onto the turned pose (to a hundredth of the move) and rigidly
    (its distances kept); not when the root's base itself moved
    (a list not built yet) nor for a model of two roots."""
    from treesway.contacts.kernels import _follow_lean

    m = preset("sapling")
    base0, tip0 = m.branch_base.copy(), m.branch_tip.copy()
    o = base0[0]
    a = np.deg2rad(4.0)
    turn = np.array([[1.0, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    base, tip = o + (base0 - o) @ turn.T, o + (tip0 - o) @ turn.T
    assert np.abs(tip - tip0).max() > 0.1  # further than the skin: a fixed reference would rebuild
    parent = np.ascontiguousarray(m.branch_parent, np.int64)
    rb, rt = base0.copy(), tip0.copy()
    assert _follow_lean(parent, base, tip, rb, rt)
    # (the turn that takes the mean tip onto its new place is this one but for a twist about the mean)
    moved = np.abs(tip - tip0).max()
    assert np.abs(rt - tip).max() < 0.01 * moved and np.abs(rb - base).max() < 0.01 * moved
    d0 = segment_distances(np.array([[3, 40], [10, 90]]), base0, tip0)
    np.testing.assert_allclose(segment_distances(np.array([[3, 40], [10, 90]]), rb, rt), d0, rtol=1e-12)
    rb, rt = base0 + 1e6, tip0 + 1e6  # a list not built yet: its reference is far away
    assert not _follow_lean(parent, base, tip, rb, rt)
    np.testing.assert_array_equal(rt, tip0 + 1e6)
    two = parent.copy()
    two[5] = -1
    rb, rt = base0.copy(), tip0.copy()
    assert not _follow_lean(two, base, tip, rb, rt)
    np.testing.assert_array_equal(rt, tip0)


def test_a_list_that_turns_after_the_swaying_tree_gives_the_same_motion_with_fewer_rebuilds():
    """The full model's trunk sways and carries the crown; the list's
    reference turns after it, so the list is rebuilt less often, and as the
    list stays exact the contacts and the motion are the same, bit for bit."""
    (u_on, n_on), (u_off, n_off) = (_paper_tree_with("follow_lean", follow, named_wind("fresh-breeze"),
                                                     DynamicsParams(model="full"), 60, 1 / 30)
                                    for follow in (True, False))
    np.testing.assert_array_equal(u_on, u_off)
    assert n_on < n_off


def test_a_storm_of_ten_minutes_stays_finite(two_small_trees):
    """Ten simulated minutes of a storm (Beaufort 10, 26 m/s) with branches of
    two trees knocking together: finite, no branch folded over."""
    f = two_small_trees
    sim = Simulator(f, WindField(named_wind("storm", model="paper")), DynamicsParams())
    worst = 0.0
    for _ in range(24 * 600):
        sim.step(1 / 24)
        worst = max(worst, float((np.linalg.norm(sim.state.u, axis=1) / f.branch_length).max()))
    assert np.isfinite(sim.state.u).all() and np.isfinite(sim.state.v).all()
    assert worst < 1.0  # swings stay below 45 degrees
    assert sim.contacts.total_contacts > 100


@pytest.mark.parametrize("model", ["paper", pytest.param("full", marks=pytest.mark.xfail(
    strict=True, reason="open: in the full model, trunk swaying, the contact pass swings the worst branch 35 % "
                        "further than the wind does (0.57 against 0.42 of its length; 0.66 before the chains ran "
                        "to the fork; trunk held 0.44 against 0.40): a light branch caught between two stems "
                        "that swing into each other at 1.5-2 m/s is pushed aside (docs/physics.md, section 6)"))])
def test_a_storm_hitting_the_paper_tree_at_rest_swings_no_branch_further(model):
    """The first frames of a storm move twigs most of a metre in 1/24 s and
    knock many together; the contact pass must not throw any branch further
    than the wind does (a projection that outgrew its linearisation once
    swung a twig to 80 degrees here)."""
    m = preset("paper")
    worst = {}
    for on in (False, True):
        sim = Simulator(m, WindField(named_wind("storm", model="paper")), DynamicsParams(model=model, collisions=on))
        worst[on] = 0.0
        for _ in range(48):
            sim.step(1 / 24)
            worst[on] = max(worst[on], float((np.linalg.norm(sim.state.u, axis=1) / m.branch_length).max()))
        if on:
            assert sim.contacts.total_contacts > 100
    assert worst[True] <= 1.1 * worst[False]


def _storm_swings(fix_roots: bool, dt: float, collisions: bool):
    """Each branch's largest swing |u| / L over the first 2 s of a storm
    hitting the paper tree at rest, in the full model, and the Simulator."""
    m = preset("paper")
    sim = Simulator(m, WindField(named_wind("storm", model="paper")),
                    DynamicsParams(model="full", fix_roots=fix_roots, collisions=collisions))
    most = np.zeros(m.n_branch)
    for _ in range(int(round(2.0 / dt))):
        sim.step(dt)
        most = np.maximum(most, np.linalg.norm(sim.state.u, axis=1) / m.branch_length)
    return most, sim


@pytest.mark.parametrize("fix_roots", [True, False], ids=["trunk-held", "trunk-swaying"])
@pytest.mark.parametrize("dt", [1 / 24, 1 / 60], ids=["24fps", "60fps"])
def test_full_model_contact_swings_few_branches_further_than_the_wind(fix_roots, dt):
    """In the full model every contact moves the two chains to the fork they
    share: a limb past the paper model's chain cut (CHAIN_MASS_RATIO, tip
    masses) still carries, through its lever arm, a third of the contact
    point's compliance. With the cut the storm swung 41-91 of the paper
    tree's 1160 branches more than a tenth of their length further than the
    wind alone does (the worst 1.07 of its length at 1/60 s against 0.41);
    with whole chains 9-15, at either frame step, trunk held or swaying."""
    off, _ = _storm_swings(fix_roots, dt, collisions=False)
    on, sim = _storm_swings(fix_roots, dt, collisions=True)
    assert sim.contacts.whole_chains and sim.contacts.total_contacts > 100
    assert int(np.sum(on > off + 0.1)) <= 25
    assert on.max() < 1.5 * off.max()


def test_full_model_contact_stops_the_approach_of_the_whole_chains():
    """After each frame's contact pass in the full model, the two points of a
    pair in contact no longer approach each other, counting the rates of every
    branch below their fork: in the storm on the paper tree (trunk held) at
    most a tenth of the contacts still approach faster than 0.1 m/s
    (measured 3 %; with the chain cut 52 %, up to 3.7 m/s: the limbs past
    the cut kept their approach, and the twigs in front took it)."""
    m = preset("paper")
    parent, length = m.branch_parent, m.branch_length
    sim = Simulator(m, WindField(named_wind("storm", model="paper")), DynamicsParams(model="full", fix_roots=True))
    assert sim.contacts.whole_chains

    def ancestors(b):
        out = []
        while b >= 0:
            out.append(int(b))
            b = parent[b]
        return out

    def velocity(st, b, x, fork):
        """The world velocity of point x of branch b from the rates of b and its ancestors below ``fork``."""
        v = np.zeros(3)
        for a in ancestors(b):
            if a == fork:
                break
            if parent[a] >= 0:  # (the trunk is held)
                axis = st.rot[a][:, 1]
                for q, e in enumerate((st.ex[a], st.ez[a])):
                    v += np.cross(np.cross(axis, e), x - st.pos[a]) / length[a] * st.v[a, q]
        return v

    approach = []
    for _ in range(48):
        sim.step(1 / 24)
        st = sim.state
        pairs = sim.contacts.pairs
        d, vec, s, t = closest_points(pairs, st.pos, st.tip)
        for (i, j), d_, n, s_, t_ in zip(pairs.tolist(), d, vec, s, t):
            xi = st.pos[i] + s_ * (st.tip[i] - st.pos[i])
            xj = st.pos[j] + t_ * (st.tip[j] - st.pos[j])
            fork = next(a for a in ancestors(j) if a in ancestors(i))
            approach.append(-float((velocity(st, i, xi, fork) - velocity(st, j, xj, fork)) @ n) / d_)
    approach = np.array(approach)
    assert approach.size > 1000
    assert np.mean(approach > 0.1) < 0.1


# ---- broad phase --------------------------------------------------------------------


@pytest.mark.parametrize("which", ["small", "forest"])
def test_broad_phase_finds_the_pairs_every_pair_finds(which, two_small_trees):
    m = preset("small") if which == "small" else two_small_trees
    rng = np.random.default_rng(3)
    found = 0
    for scale in (0.2, 0.5, 1.0):
        base = m.branch_base + scale * rng.normal(size=(m.n_branch, 3))
        tip = m.branch_tip + scale * rng.normal(size=(m.n_branch, 3))
        want = contact_pairs_reference(m, base, tip, reach=0.1)
        got = capsule_pairs(base, tip, m.branch_radius, m.branch_parent, 0.1)
        keep = segment_distances(got, m.branch_base, m.branch_tip) >= (
            m.branch_radius[got[:, 0]] + m.branch_radius[got[:, 1]])
        assert set(map(tuple, got[keep].tolist())) == want
        found += len(want)
    assert found > 10  # the test has pairs to find


@pytest.mark.parametrize("name", list(PRESET_PARAMS))
def test_no_preset_has_branches_overlapping_at_rest(name):
    """The generator turns branches apart (the paper tree had 13 pairs)."""
    from treesway.analysis.contacts import Interpenetration

    for tree_seed in (0, 1):
        m = preset(name, seed=tree_seed)
        assert rest_overlaps(m).size == 0, (name, tree_seed)
        assert Interpenetration(m).overlapping_at_rest == 0  # the analysis' own count agrees


def test_paper_tree_keeps_its_counts_and_frequencies():
    from treesway.trees.info import tree_info

    info = tree_info(preset("paper"))
    assert (info["n_branches"], info["n_terminal"], info["n_leaves"]) == (1160, 546, 16380)
    assert info["limb_frequency_hz"] == pytest.approx(0.966, rel=0.03)
    assert info["twig_frequency_hz"] == pytest.approx(7.595, rel=0.03)


# ---- --collisions off ---------------------------------------------------------------


def test_collisions_off_is_the_motion_without_the_contact_pass(two_small_trees):
    f = two_small_trees
    storm = WindField(named_wind("storm", model="paper"))
    on = Simulator(f, storm, DynamicsParams())
    off = Simulator(f, storm, DynamicsParams(collisions=False))
    bare = Simulator(f, storm, DynamicsParams())
    bare.contacts = None  # the step without its contact layer: the kernels alone
    assert off.contacts is None
    for _ in range(24 * 4):
        for s in (on, off, bare):
            s.step(1 / 24)
    np.testing.assert_array_equal(off.state.u, bare.state.u)
    np.testing.assert_array_equal(off.state.tip, bare.state.tip)
    assert on.contacts.total_contacts > 0 and not np.array_equal(on.state.u, off.state.u)


def test_collisions_flag_on_every_simulating_command(capsys):
    import argparse

    from treesway.cli import main, options

    p = argparse.ArgumentParser()
    options.add_method_options(p)
    assert options.dynamics_from_args(p.parse_args([])).collisions is True
    assert options.dynamics_from_args(p.parse_args(["--collisions", "off"])).collisions is False
    assert options.dynamics_from_args(p.parse_args(["--collisions", "on"])).collisions is True
    for cmd, out in (("simulate", []), ("render", ["-o", "x.mp4"]), ("export", ["-o", "x.glb"])):
        assert main([cmd, "--preset", "small", "--collisions", "sometimes", *out]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith(f"treesway {cmd}: error: --collisions: got 'sometimes'") and "\n" not in err


def test_contact_params_are_checked():
    with pytest.raises(ParameterError, match="gap_m"):
        ContactParams(gap_m=-1.0).validated()
    with pytest.raises(ParameterError, match="collisions"):
        DynamicsParams(collisions="yes").validated()  # type: ignore[arg-type]


def test_no_contact_pushes_a_joint_past_the_bend_limit():
    """200 N on the broadleaf's top twig (what it could carry is under a
    tenth of that): the contact pass pushed joints past the full model's
    bend limit (81-103 degrees against 80, past the stiffening's pole);
    the projection now stops a joint at the dynamics' clamp."""
    from treesway.dynamics.params import BEND_CLAMP
    from treesway.scene import Scene
    from treesway.wind import WindParams

    sc = Scene.from_preset("broadleaf", wind=WindParams(speed=0.0, turbulence=0.0))
    top = int(np.argmax(sc.state.tip[:, 1]))
    sc.state.force_ext[top] = [0.0, 0.0, 200.0]
    L = sc.model.branch_length
    limit = np.radians(sc.sim.params.bend_limit_deg) * BEND_CLAMP
    most = 0.0
    for _ in range(205):
        sc.advance(1 / 60)
        most = max(most, float((np.linalg.norm(sc.state.u, axis=1) / L).max()))
    assert np.radians(75.0) < most <= limit * (1.0 + 1e-9), np.degrees(most)
