"""Motion level of detail: the reduced skeleton (trees.lod) and the scene
that steps it (Scene(motion_lod=...), dynamics.lod)."""

from __future__ import annotations

import numpy as np
import pytest

from treesway.model import forest
from treesway.scene import Scene
from treesway.trees.lod import prune_mask, reduce
from treesway.trees.modes import body_moments, whole_tree_modes
from treesway.trees.presets import make_tree
from treesway.validate import ParameterError
from treesway.wind import WindParams, named_wind


@pytest.fixture(scope="module")
def broadleaf():
    return make_tree("broadleaf")


def _moments_about(model, point):
    """Total mass, first and second moment of the whole tree about ``point``."""
    m, s, P = body_moments(model)
    d = model.branch_base - point
    first = s + m[:, None] * d
    second = P + np.einsum("ni,nj->nij", s, d) + np.einsum("ni,nj->nij", d, s) + m[:, None, None] * np.einsum(
        "ni,nj->nij", d, d)
    return m.sum(), first.sum(0), second.sum(0)


@pytest.mark.parametrize("levels", [1, 2, 3])
def test_the_reduced_tree_keeps_the_mass_inertia_leaves_and_planes(broadleaf, levels):
    r = reduce(broadleaf, levels)
    red = r.model
    assert red.n_branch < broadleaf.n_branch and r.pruned == broadleaf.n_branch - red.n_branch
    root = broadleaf.branch_base[0]
    for a, b in zip(_moments_about(broadleaf, root), _moments_about(red, root)):
        np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-9)
    assert red.n_leaf == broadleaf.n_leaf and red.n_plane == broadleaf.n_plane
    np.testing.assert_allclose(red.plane_area.sum(), broadleaf.plane_area.sum(), rtol=1e-12)
    # every leaf where it was in the world, the same way round
    for m in (broadleaf, red):
        m.__dict__.setdefault("_w", np.einsum("nij,nj->ni", m.branch_frame[m.leaf_branch], m.leaf_offset)
                              + m.branch_base[m.leaf_branch])
    np.testing.assert_allclose(red.__dict__["_w"], broadleaf.__dict__["_w"], atol=1e-9)
    rot_full = np.einsum("nij,njk->nik", broadleaf.branch_frame[broadleaf.leaf_branch], broadleaf.leaf_rot)
    rot_red = np.einsum("nij,njk->nik", red.branch_frame[red.leaf_branch], red.leaf_rot)
    np.testing.assert_allclose(rot_red, rot_full, atol=1e-9)
    # the kept branches as they were: geometry, stiffness, damping ratio
    k = r.keep
    np.testing.assert_array_equal(red.branch_base, broadleaf.branch_base[k])
    np.testing.assert_array_equal(red.branch_stiffness, broadleaf.branch_stiffness[k])
    zeta = lambda m: m.branch_damping / (2 * np.sqrt(m.branch_stiffness * m.branch_eff_mass))  # noqa: E731
    np.testing.assert_allclose(zeta(red), zeta(broadleaf)[k], rtol=1e-12)
    # wood drag: the pruned twigs' frontal area rides on the kept branches
    area = 2 * broadleaf.branch_radius * broadleaf.branch_length
    np.testing.assert_allclose(area[k].sum() + red.lump.wood_area.sum(), area.sum(), rtol=1e-12)


def test_each_pass_takes_the_twigs_that_carry_no_branch_and_never_a_trunk():
    m = make_tree("small")
    one = prune_mask(m, 1)
    np.testing.assert_array_equal(one, np.isin(np.arange(m.n_branch), m.terminal))
    many = prune_mask(m, 8)
    assert not many[0] and many[1:].all()  # a small tree pruned to its trunk
    f = forest([m, m], np.array([[0.0, 0, 0], [5.0, 0, 0]]))
    only = prune_mask(f, 1, np.array([False, True]))
    assert not only[:m.n_branch].any() and only[m.n_branch:].sum() == one.sum()


@pytest.mark.parametrize("name, levels, tol", [("broadleaf", 2, 0.01), ("paper", 2, 0.01), ("conifer", 2, 0.03)])
def test_the_reduced_tree_has_the_full_trees_lowest_modes(name, levels, tol):
    """Measured: the first five modes move by 0.6 % (broadleaf, paper) and
    2.1 % (conifer) at two levels."""
    m = make_tree(name)
    full = np.array([d["frequency_hz"] for d in whole_tree_modes(m, 5)])
    red = np.array([d["frequency_hz"] for d in whole_tree_modes(reduce(m, levels).model, 5)])
    np.testing.assert_allclose(red, full, rtol=tol)
    assert not np.allclose(red, full, rtol=1e-6)  # it is another tree


def test_reduce_refuses_bad_input(broadleaf):
    with pytest.raises(ParameterError, match="motion LOD levels"):
        reduce(broadleaf, 0)
    with pytest.raises(ParameterError, match="motion LOD trees"):
        reduce(broadleaf, 2, np.array([True, False]))
    with pytest.raises(ParameterError, match="already a reduced"):
        reduce(reduce(broadleaf, 1).model, 1)
    with pytest.raises(ParameterError, match="motion_lod"):
        Scene(broadleaf, motion_lod=[True, True])


def test_a_reduced_scene_poses_the_full_tree_with_the_twigs_at_rest_on_their_branches(broadleaf):
    scene = Scene(broadleaf, wind=named_wind("fresh breeze"), motion_lod=True)
    for _ in range(45):
        scene.advance(1 / 30)
    st, red, r = scene.state, scene.sim.state, scene.lod
    assert st.u.shape == (broadleaf.n_branch, 2) and scene.sim.model.n_branch == r.keep.size
    assert np.isfinite(st.tip).all() and np.abs(red.u).max() > 1e-3
    np.testing.assert_array_equal(st.tip[r.keep], red.tip)
    np.testing.assert_array_equal(st.rot[r.keep], red.rot)
    gone = np.setdiff1d(np.arange(broadleaf.n_branch), r.keep)
    assert (st.u[gone] == 0).all()
    par = broadleaf.branch_parent[gone]
    np.testing.assert_allclose(st.rot[gone], np.einsum("nij,njk->nik", st.rot[par], broadleaf.branch_rel_rot[gone]),
                               atol=1e-12)
    np.testing.assert_array_equal(st.wind_at[gone], red.wind_at[r.owner[gone]])
    assert scene.leaf_matrices().shape == (broadleaf.n_leaf, 4, 4)
    # a copy keeps the reduction and goes on from the same pose (a new
    # simulator's first frame samples its wind afresh, in full as here: 1e-5 m)
    twin = scene.copy()
    assert twin.lod is not None and twin.sim.model.n_branch == scene.sim.model.n_branch
    np.testing.assert_array_equal(twin.state.tip, scene.state.tip)
    for s in (scene, twin):
        s.advance(1 / 30)
    np.testing.assert_allclose(twin.state.tip, scene.state.tip, atol=1e-3)


def test_a_reduced_scene_poses_the_full_tree_when_read_and_gives_tips_without_posing_it(broadleaf):
    """The full state is posed from the reduced one when it is read, not every
    frame: a scene read every frame and one read only at the end hold the
    same state, bit for bit. ``tips`` gives the full tree's tips (a pruned
    twig's from the kept branch it rides on) to rounding, without posing."""
    term = broadleaf.terminal
    read = Scene(broadleaf, wind=named_wind("gale"), motion_lod=True, lod_levels=3)
    unread = Scene(broadleaf, wind=named_wind("gale"), motion_lod=True, lod_levels=3)
    rest = unread.tips(term).copy()
    for _ in range(30):
        read.advance(1 / 30)
        unread.advance(1 / 30)
        np.testing.assert_allclose(unread.tips(term), read.state.tip[term], rtol=0, atol=1e-12)
    assert unread._stale and not read._stale
    assert np.linalg.norm(unread.tips(term) - rest, axis=1).max() > 0.05  # the twigs moved: the check can fail
    for name in ("tip", "pos", "rot", "ex", "ez", "u", "v", "wind_at", "load"):
        np.testing.assert_array_equal(getattr(unread.state, name), getattr(read.state, name), err_msg=name)
    assert not unread._stale and unread.state.time == read.state.time
    buf = np.full((term.size, 3), np.nan)
    assert unread.tips(term, buf) is buf
    rows = term[::-1].copy()  # other rows of the same length, then the same array changed in place
    np.testing.assert_allclose(unread.tips(rows), unread.state.tip[rows], rtol=0, atol=1e-12)
    rows[:10] = np.arange(10)
    np.testing.assert_allclose(unread.tips(rows), unread.state.tip[rows], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(buf, unread.tips(term))
    # in full, tips are the state's own
    whole = Scene(broadleaf, wind=named_wind("gale"))
    whole.advance(1 / 30)
    np.testing.assert_array_equal(whole.tips(term), whole.state.tip[term])
    np.testing.assert_array_equal(whole.tips(term, buf), whole.state.tip[term])
    mask = np.zeros(broadleaf.n_branch, np.bool_)
    mask[term] = True  # a mask: the same rows
    np.testing.assert_allclose(unread.tips(mask), unread.tips(term), rtol=0, atol=0)
    for bad, says in ((np.array([0.5, 1.0]), "rows: expected a 1-D array of branch indices"),
                      (np.array([0, broadleaf.n_branch]), "rows: indices must lie in"),
                      (np.ones(3, np.bool_), "rows: expected a 1-D array of branch indices")):
        for sc in (unread, whole):
            with pytest.raises(ParameterError, match=says):
                sc.tips(bad)
    shape = rf"\({term.size}, 3\)"
    with pytest.raises(ParameterError, match=rf"out: expected a C-contiguous float64 array of shape {shape}"):
        whole.tips(term, np.zeros((term.size, 3), np.float32))


def test_a_tip_reader_reads_what_tips_gives_with_its_rows_checked_once(broadleaf):
    """``Scene.tip_reader(rows)`` gives ``tips(rows, out)`` every frame, in
    full and reduced, across a change of motion LOD and its fade; its rows
    are its own copy; bad rows are refused when it is made, a bad ``out``
    when it reads."""
    term = broadleaf.terminal
    for lod in (True, None):
        scene = Scene(broadleaf, wind=named_wind("gale"), motion_lod=lod, lod_levels=3)
        rows = term.copy()
        read = scene.tip_reader(rows)
        rows[:] = 0  # the reader keeps the rows it was given
        buf = np.full((term.size, 3), np.nan)
        for k in range(12):
            if k == 6:
                scene.set_motion_lod(None if lod else True, levels=2, blend_s=0.1)  # a new expander, a fade
            scene.advance(1 / 30)
            assert read(buf) is buf
            # (to rounding: the frame a fade ends, the first read poses the full state, the next one does not)
            np.testing.assert_allclose(buf, scene.tips(term), rtol=0, atol=1e-12)
            np.testing.assert_allclose(read(), buf, rtol=0, atol=1e-12)
        np.testing.assert_allclose(buf, scene.state.tip[term], rtol=0, atol=1e-12)
    with pytest.raises(ParameterError, match="rows: indices must lie in"):
        scene.tip_reader(np.array([0, broadleaf.n_branch]))
    with pytest.raises(ParameterError, match="out: expected a C-contiguous float64 array"):
        read(np.zeros((term.size, 3), np.float32))


def test_the_full_states_forces_are_read_once_it_is_handed_out(monkeypatch):
    """With motion LOD, ``advance`` scans the full state's ``force_ext`` (a
    pull) only once someone outside may hold that state (read from
    ``scene.state``, or given to the scene); an unread forest's is not
    scanned every frame. A pull set on a reference kept from before still
    moves the tree."""
    from treesway.dynamics.lod import Expander

    m = make_tree("small")
    calm = WindParams(speed=0.0, turbulence=0.0)
    scene = Scene(m, wind=calm, motion_lod=True, lod_levels=1)
    scene.advance(1 / 30)  # (the kernels' warm-up steps scenes of its own: not counted)
    seen = []
    push = Expander.push_forces
    monkeypatch.setattr(Expander, "push_forces",
                        lambda self, full, red, full_seen=True: (seen.append(full_seen), push(self, full, red,
                                                                                              full_seen))[1])
    scene.advance(1 / 30)
    kept = scene.state  # handed out: from now on read
    scene.advance(1 / 30)
    twig = int(m.terminal[0])
    owner = scene.lod.keep[scene.lod.owner[twig]]
    before = scene.state.tip[owner].copy()
    kept.force_ext[twig] = (20.0, 0.0, 0.0)  # on the reference kept from before
    for _ in range(15):
        scene.advance(1 / 30)
    assert seen[0] is False and all(seen[1:])
    assert scene.state.tip[owner, 0] - before[0] > 1e-3
    seen.clear()
    given = Scene(m, wind=calm, motion_lod=True, lod_levels=1, state=scene.state.copy())
    given.advance(1 / 30)
    assert seen == [True]
    # making a copy of the scene, or other motion LOD levels, hand the original's state out to nobody
    # (the copy itself is given a state, so it reads its forces)
    seen.clear()
    unread = Scene(m, wind=calm, motion_lod=True, lod_levels=1)
    unread.copy().advance(1 / 30)
    unread.advance(1 / 30)
    unread.set_motion_lod(True, levels=2)
    unread.advance(1 / 30)
    assert seen == [True, False, False]


def test_a_pull_on_a_pruned_twig_moves_the_branch_it_rides_on():
    m = make_tree("small")
    scene = Scene(m, wind=WindParams(speed=0.0, turbulence=0.0), motion_lod=True, lod_levels=1)
    twig = int(m.terminal[0])
    owner = scene.lod.keep[scene.lod.owner[twig]]
    scene.state.force_ext[twig] = (20.0, 0.0, 0.0)
    before = scene.state.tip[owner].copy()
    for _ in range(15):
        scene.advance(1 / 30)
    assert scene.state.tip[owner, 0] - before[0] > 1e-3


def test_the_reduced_motion_stays_close_to_the_full_trees(broadleaf):
    """The broadleaf in a fresh breeze, the same wind: the limbs' sway (tips
    of depth <= 3) as the full tree's; the terminal twigs lose their own
    bending, so their sway is a little smaller (measured, 20 s: limbs 1.3 ->
    1.3 cm rms, twig tips 5.3 -> 4.7 cm)."""
    tips = {}
    for lod in (None, True):
        scene = Scene(broadleaf, wind=named_wind("fresh breeze"), motion_lod=lod)
        rec = []
        for k in range(240):
            scene.advance(1 / 30)
            if k >= 60:
                rec.append(scene.state.tip.copy())
        tips[lod] = np.array(rec)
    d = broadleaf.branch_depth

    def rms(x):
        return float(np.sqrt(((x - x.mean(0)) ** 2).sum(2).mean()))

    limbs = np.flatnonzero(d <= 3)
    assert abs(rms(tips[True][:, limbs]) / rms(tips[None][:, limbs]) - 1) < 0.1
    twigs = broadleaf.terminal
    assert 0.75 < rms(tips[True][:, twigs]) / rms(tips[None][:, twigs]) < 1.0


def test_simulate_and_scene_files_reduce_the_trees_asked_for(tmp_path, capsys):
    import json

    from treesway.cli import main

    assert main(["simulate", "--forest", "3", "--preset", "small", "--seconds", "0.5", "--json",
                 "--motion-lod", "1"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["motion_lod"]["trees"] == 3 and out["motion_lod"]["levels"] == 1
    assert out["motion_lod"]["branches_stepped"] < out["motion_lod"]["branches"] and out["finite"]
    scene_file = tmp_path / "s.toml"
    scene_file.write_text('[[tree]]\npreset = "small"\nlod = true\n\n[[tree]]\npreset = "small"\n'
                          'position = [8.0, 0.0, 0.0]\n')
    scene = Scene.from_file(scene_file)
    assert scene.lod is not None and scene.lod.trees.tolist() == [True, False]
    assert main(["simulate", "--scene", str(scene_file), "--seconds", "0.5", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["motion_lod"]["trees"] == 1
    assert main(["simulate", "--scene", str(scene_file), "--seconds", "0.5", "--json", "--motion-lod", "0"]) == 0
    assert json.loads(capsys.readouterr().out)["motion_lod"] is None
    bad = tmp_path / "bad.toml"
    bad.write_text('[[tree]]\npreset = "small"\nlod = "yes"\n')
    with pytest.raises(ParameterError, match="lod"):
        Scene.from_file(bad)
    assert main(["simulate", "--preset", "small", "--seconds", "0.5", "--motion-lod", "9"]) == 2
    assert "--motion-lod: got 9, expected an integer <= 8" in capsys.readouterr().err


def test_three_planes_give_a_reduced_branch_the_forces_of_all_its_planes(broadleaf):
    """Plate-shaped coefficients make a set of planes' drag and lift depend on
    sum S n n^T alone: its eigen-planes, three a branch, give the same force
    in every direction of the flow (and the reconfiguration's R)."""
    from treesway.dynamics.coefficients import PlateCoefficients

    every, merged = reduce(broadleaf, 4), reduce(broadleaf, 4, merge_planes=True)
    assert merged.model.n_plane < 0.5 * every.model.n_plane
    assert np.bincount(merged.model.plane_branch).max() == 3
    np.testing.assert_allclose(merged.model.plane_area.sum(), every.model.plane_area.sum(), rtol=1e-12)
    c = PlateCoefficients(cl_max=0.5, cd_min=0.1, cd_max=1.1)
    rng = np.random.default_rng(3)

    def force(model, r, w, R):
        on = model.plane_branch == r
        n, S = model.plane_normal[on], model.plane_area[on]
        s = n @ w
        a = np.arcsin(s * R)
        return (S * c.cd(a)).sum() * w + ((S * c.cl(a) / np.cos(a))[:, None] * (n - s[:, None] * w)).sum(0)

    many = np.flatnonzero(np.bincount(every.model.plane_branch) > 3)
    assert many.size > 20
    for r in many[:40]:
        for R in (1.0, 0.4):
            w = rng.normal(size=3)
            w /= np.linalg.norm(w)
            np.testing.assert_allclose(force(merged.model, r, w, R), force(every.model, r, w, R), rtol=1e-9,
                                       atol=1e-12)
    scene = Scene(broadleaf, motion_lod=True, lod_levels=4)
    assert scene.sim.model.n_plane == merged.model.n_plane  # the default coefficients are plate-shaped


def test_a_mixed_forest_keeps_each_species_own_masses_reduced_or_not():
    """A forest's materials are its first tree's: the reduced skeleton and the
    whole-tree mass matrix take each tree's masses from the tree itself (the
    conifer's leaves weigh 0.40 kg/m^2, the birch's 0.15)."""
    birch, conifer = make_tree("birch"), make_tree("conifer")
    f = forest([birch, conifer], np.array([[0.0, 0, 0], [12.0, 0, 0]]))
    for model in (conifer, birch):  # each tree's body moments in the forest are its own
        t = 0 if model is birch else 1
        s = f.tree_branches(t)
        alone = body_moments(model)
        for a, b in zip(alone, body_moments(f)):
            np.testing.assert_allclose(b[s], a, rtol=1e-12, atol=1e-12)
    r = reduce(f, 2, np.array([True, False]))
    s_full, s_red = f.tree_branches(1), r.model.tree_branches(1)
    for name in ("branch_mass", "branch_eff_mass", "branch_damping", "branch_stiffness", "branch_leaf_mass"):
        np.testing.assert_array_equal(getattr(r.model, name)[s_red], getattr(f, name)[s_full])
    # the conifer, in full beside a reduced birch, has its own modes
    g = forest([conifer, birch], np.array([[0.0, 0, 0], [12.0, 0, 0]]))
    own = [d["frequency_hz"] for d in whole_tree_modes(conifer, 3)]
    beside = [d["frequency_hz"] for d in whole_tree_modes(reduce(g, 2, np.array([False, True])).model, 3)]
    np.testing.assert_allclose(beside, own, rtol=1e-9)


def test_switching_the_reduction_keeps_the_wind_and_the_loads_and_a_pull_holds_the_branch_ridden():
    from treesway.render.pull import Pick, Pull

    m = make_tree("small")
    f = forest([m, m], np.array([[0.0, 0, 0], [6.0, 0, 0]]))
    scene = Scene(f, wind=named_wind("fresh breeze"))
    for _ in range(10):
        scene.advance(1 / 30)
    wind, load = scene.state.wind_at.copy(), scene.state.load.copy()
    scene.set_motion_lod(np.array([False, True]), 1)
    full_tree = f.tree_branches(0)
    np.testing.assert_array_equal(scene.state.wind_at[full_tree], wind[full_tree])
    np.testing.assert_array_equal(scene.state.load[full_tree], load[full_tree])
    assert np.abs(scene.state.wind_at).sum() > 0 and scene.copy().state.wind_at.any()
    # the total load on the reduced tree is what it was (a pruned twig's on the branch it rides on)
    red = f.tree_branches(1)
    np.testing.assert_allclose(scene.sim.state.load[scene.sim.model.tree_branches(1)].sum(0), load[red].sum(0),
                               rtol=1e-12, atol=1e-12)
    twig = int(f.terminal[f.branch_tree[f.terminal] == 1][0])
    hit = Pick(twig, 0.5, scene.state.pos[twig] + 0.5 * (scene.state.tip[twig] - scene.state.pos[twig]), 5.0)
    pull = Pull.in_scene(scene, hit, np.array([0.0, 0.0, -1.0]))
    assert pull.branch == scene.lod.keep[scene.lod.owner[twig]] and pull.s == 1.0
    np.testing.assert_allclose(pull.point(scene.state), hit.point, atol=1e-12)


def test_no_lod_with_motion_lod_is_refused_in_one_line(tmp_path, capsys):
    from treesway.cli import main

    out = str(tmp_path / "x.png")
    assert main(["render", "--preset", "small", "--no-lod", "--motion-lod", "2", "-o", out]) == 2
    assert "--no-lod: cannot be combined with --motion-lod" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()


def _largest_twig_moves(scene, frames):
    """The largest frame-to-frame move of a terminal twig's tip over ``frames`` frames, m, each frame."""
    term = scene.model.terminal
    prev = scene.state.tip[term].copy()
    out = []
    for _ in range(frames):
        scene.advance(1 / 30)
        tip = scene.state.tip[term]
        out.append(float(np.linalg.norm(tip - prev, axis=1).max()))
        prev = tip.copy()
    return np.array(out)


def test_a_tree_that_is_reduced_eases_its_twigs_to_rest_without_a_jump(broadleaf):
    """The broadleaf in a storm, five twig generations taken off: dropping
    the twigs' own bend at once moves a twig tip by 0.71 m in one frame
    (measured; 6x the largest frame-to-frame move in full, 0.11 m); eased out
    over 0.5 s no frame moves one by more than 0.15 m, the switch's frame not
    at all, and once the fade is over the state is the one without it, bit
    for bit (the fade is display only)."""
    from treesway.dynamics.lod import BLEND_S

    scene = Scene(broadleaf, wind=named_wind("storm"))
    for _ in range(60):
        scene.advance(1 / 30)
    steady = _largest_twig_moves(scene, 20).max()
    at_once = scene.copy()
    before = scene.state.tip.copy()
    scene.set_motion_lod(True, 5)
    at_once.set_motion_lod(True, 5, blend_s=0.0)
    np.testing.assert_array_equal(scene.state.tip, before)  # the switch itself moves nothing
    gone = scene.lod.keep.size < broadleaf.n_branch
    assert gone and scene._fade is not None and at_once._fade is None
    jump = float(np.linalg.norm(at_once.state.tip - before, axis=1).max())
    assert jump > 3 * steady  # what the fade is for
    mid = None
    moves = []
    for k in range(int(BLEND_S * 30) + 2):
        moves.append(_largest_twig_moves(scene, 1)[0])
        at_once.advance(1 / 30)
        if k == 5:
            mid = scene.copy()  # a copy goes on fading as the scene does
            np.testing.assert_array_equal(mid.state.u, scene.state.u)
        elif mid is not None:
            mid.advance(1 / 30)
    assert max(moves) < 2 * steady, (max(moves), steady, jump)
    assert scene._fade is None
    pruned = np.setdiff1d(np.arange(broadleaf.n_branch), scene.lod.keep)
    assert (scene.state.u[pruned] == 0).all() and (scene.state.v[pruned] == 0).all()
    for a, b in ((scene.state.tip, at_once.state.tip), (scene.state.rot, at_once.state.rot),
                 (scene.state.u, at_once.state.u)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(mid.state.u[pruned], scene.state.u[pruned])


def test_the_fade_weight_eases_from_one_to_zero_and_bad_blend_times_are_refused(broadleaf):
    from treesway.dynamics.lod import fade_weight

    w = fade_weight(np.linspace(-0.5, 1.5, 81))
    assert w[0] == 1.0 and w[-1] == 0.0 and (np.diff(w) <= 0).all()
    assert fade_weight(0.5) == pytest.approx(0.5)
    scene = Scene(broadleaf, wind=named_wind("fresh breeze"))
    for bad in (-1.0, float("nan"), "soon"):
        with pytest.raises(ParameterError, match="blend_s"):
            scene.set_motion_lod(True, 2, blend_s=bad)
    assert scene.lod is None  # refused before any change


def test_a_model_and_its_reduction_print_as_a_line_not_their_arrays(broadleaf):
    """A notebook shows ``scene.model`` and ``scene.lod`` as a summary (the
    dataclasses' own repr printed every array: 164,000 characters)."""
    scene = Scene(broadleaf, motion_lod=True)
    for obj, words in ((broadleaf, ("TreeModel", "'broadleaf'", f"{broadleaf.n_branch} branches", "leaves")),
                       (scene.lod, ("Reduced", "2 twig generations", f"of {broadleaf.n_branch} branches"))):
        text = repr(obj)
        assert len(text) < 200 and "\n" not in text and all(w in text for w in words), text


def test_the_leaves_move_to_their_kept_branches_a_chunk_at_a_time_with_the_same_bits(broadleaf, monkeypatch):
    """reduce() moves a forest's leaves onto the branches they ride on a
    chunk at a time (bounded temporaries): the same arrays as all at once."""
    from treesway.trees import lod as lod_mod

    whole = reduce(broadleaf, 3)
    monkeypatch.setattr(lod_mod, "ROW_CHUNK", 1000)  # broadleaf: 32,000 leaves, 32 chunks
    assert broadleaf.n_leaf > 5 * 1000
    chunked = reduce(broadleaf, 3)
    for name in ("leaf_offset", "leaf_rot", "leaf_branch", "branch_leaf_mass", "branch_eff_mass"):
        np.testing.assert_array_equal(getattr(chunked.model, name), getattr(whole.model, name), err_msg=name)
    moved = whole.model.leaf_branch != broadleaf.leaf_branch[: whole.model.n_leaf]
    assert moved.any()  # leaves did move to other branches: the check can fail
