from dataclasses import replace

import numpy as np
import pytest

from treesway import ParameterError, build_model, forest, generate_tree, preset
from treesway.model import DIAMETER_EXPONENT
from treesway.trees.generate import TreeParams


def test_paper_counts(paper):
    assert paper.n_branch == 1160
    assert paper.terminal.size == 546
    assert paper.n_leaf == 546 * 30 == 16380
    assert set(np.unique(paper.leaf_branch)) == set(paper.terminal.tolist())
    height = paper.branch_tip[:, 1].max()
    assert 8.0 <= height <= 12.0


def test_leafless_preset_is_same_skeleton(paper):
    bare = preset("paper-leafless")
    assert bare.n_leaf == 0 and bare.n_plane == 0
    np.testing.assert_allclose(bare.branch_base, paper.branch_base)
    assert bare.branch_eff_mass.sum() < paper.branch_eff_mass.sum()


@pytest.mark.parametrize("name", ["paper", "small", "sapling"])
def test_diameter_rule_at_every_fork(name):
    m = preset(name)
    d = 2 * m.branch_radius
    a = DIAMETER_EXPONENT
    sums = np.zeros(m.n_branch)
    np.add.at(sums, m.branch_parent[m.branch_parent >= 0], d[m.branch_parent >= 0] ** a)
    has = m.branch_n_children > 0
    np.testing.assert_allclose(d[has] ** a, sums[has], rtol=1e-10)
    assert (m.branch_n_children[has] <= 2).all()  # a binary tree


def test_topological_order_and_levels(paper):
    p = paper.branch_parent
    assert (p[1:] < np.arange(1, paper.n_branch)).all() and p[0] == -1
    for d in range(paper.n_level):
        sl = paper.level(d)
        assert (paper.branch_depth[sl] == d).all()
    assert paper.level_start[-1] == paper.n_branch


def test_children_attach_at_parent_tip(paper):
    p = paper.branch_parent
    c = np.flatnonzero(p >= 0)
    np.testing.assert_allclose(paper.branch_base[c], paper.branch_tip[p[c]], atol=1e-9)


def test_stiffness_is_eq4(small):
    E = small.materials.elastic_modulus_pa
    b = np.sqrt(np.pi) * small.branch_radius  # Eq. 5, b = T
    np.testing.assert_allclose(small.branch_stiffness, E * b * b**3 / (4 * small.branch_length**3))


def test_generator_is_seeded():
    a = generate_tree(TreeParams(n_terminal=20, n_branch=45), seed=3)
    b = generate_tree(TreeParams(n_terminal=20, n_branch=45), seed=3)
    c = generate_tree(TreeParams(n_terminal=20, n_branch=45), seed=4)
    np.testing.assert_array_equal(a.branch_base, b.branch_base)
    assert not np.allclose(a.branch_base, c.branch_base)


def test_effective_mass_uses_lever_arm(paper):
    """The carried mass counts with its lever arm (docs/physics.md §3): a main
    limb's effective tip mass is several times the mass it carries, so it
    rings near 1 Hz; lumping the carried mass at its tip would make it ring
    several times faster."""
    m = paper
    limb = int(np.flatnonzero(m.branch_parent == 0)[0])
    sub = np.zeros(m.n_branch, bool)
    sub[limb] = True
    for i in range(limb + 1, m.n_branch):  # topological order: parents come first
        sub[i] = sub[m.branch_parent[i]]
    carried = m.branch_mass[sub].sum() + m.branch_leaf_mass[sub].sum()
    lumped_f = np.sqrt(m.branch_stiffness[limb] / carried) / (2 * np.pi)
    f = m.branch_frequency_hz[limb]
    assert m.branch_eff_mass[limb] > 3 * carried
    assert 0.3 < f < 3.0 and lumped_f > 1.7 * f


def test_bad_generator_params():
    with pytest.raises(ParameterError, match="n_branch"):
        generate_tree(TreeParams(n_terminal=10, n_branch=5))
    with pytest.raises(ParameterError, match="preset"):
        preset("oak")


def test_build_model_rejects_bad_arrays():
    ok = dict(base=np.zeros((2, 3)), axis=np.array([[0, 1.0, 0], [0, 1, 0]]), length=np.ones(2), radius=np.ones(2) * .1)
    with pytest.raises(ParameterError, match="out of range"):
        build_model(np.array([-1, 5]), **ok)
    with pytest.raises(ParameterError, match="cycle"):
        build_model(np.array([1, 0]), **ok)
    with pytest.raises(ParameterError, match="positive"):
        build_model(np.array([-1, 0]), **{**ok, "length": np.array([1.0, -1.0])})
    with pytest.raises(ParameterError, match="not finite"):
        build_model(np.array([-1, 0]), **{**ok, "radius": np.array([0.1, np.nan])})


def test_forest_is_one_model(small):
    f = forest([small, small], np.array([[0, 0, 0], [20.0, 0, 0]]))
    assert f.n_branch == 2 * small.n_branch and f.roots.size == 2
    assert f.n_leaf == 2 * small.n_leaf


def test_frames_do_not_depend_on_input_order():
    """Parallel-transported frames are the same whatever order the branches
    come in (the generator's own order puts some parents after their children)."""
    from treesway.model import frames_from_axes

    rng = np.random.default_rng(0)
    parent = np.array([-1, 0, 0, 1, 1, 2])
    axis = rng.normal(size=(6, 3)) + [0, 3, 0]
    ref = frames_from_axes(parent, axis)
    perm = np.array([3, 5, 0, 4, 1, 2])  # new position -> old index
    inv = np.argsort(perm)
    par_p = np.where(parent[perm] >= 0, inv[np.maximum(parent[perm], 0)], -1)
    np.testing.assert_allclose(frames_from_axes(par_p, axis[perm]), ref[perm], atol=1e-12)


def test_leaves_and_planes_face_the_sky(paper):
    """The generator's leaves face mostly up (world normal y > 0)."""
    n_world = np.einsum("nij,nj->ni", paper.branch_frame[paper.plane_branch], paper.plane_normal)
    assert (n_world[:, 1] > 0).mean() > 0.95 and n_world[:, 1].mean() > 0.8
    leaf_n = np.einsum("nij,nj->ni", paper.branch_frame[paper.leaf_branch], paper.leaf_rot[:, :, 1])
    assert (leaf_n[:, 1] > 0).mean() > 0.9


def test_several_planes_per_cluster_keep_the_area(small):
    two = preset("small", planes_per_cluster=3)
    assert two.n_plane == 3 * small.n_plane
    assert two.plane_area.sum() == pytest.approx(small.plane_area.sum())
    np.testing.assert_array_equal(np.unique(two.plane_branch), np.unique(small.plane_branch))
    with pytest.raises(ParameterError, match="planes per cluster"):
        preset("small", planes_per_cluster=0)


# ---- forest layout ------------------------------------------------------------


def _contiguous(starts, owner):
    """Every tree's rows are exactly its start..end range."""
    for t in range(len(starts) - 1):
        assert (owner[starts[t]:starts[t + 1]] == t).all()
    assert starts[0] == 0 and starts[-1] == len(owner)


def test_forest_layout_is_tree_after_tree(small, paper):
    f = forest([small, paper, small], np.array([[0, 0, 0], [20.0, 0, 0], [0, 0, 20.0]]), yaw=[0.0, 1.0, -2.0])
    assert f.n_tree == 3 and f.tree_name == ("small", "paper", "small")
    _contiguous(f.tree_branch_start, f.branch_tree)
    _contiguous(f.tree_leaf_start, f.branch_tree[f.leaf_branch])
    _contiguous(f.tree_plane_start, f.branch_tree[f.plane_branch])
    assert (f.branch_parent[1:] < np.arange(1, f.n_branch)).all()
    for t in range(3):
        s = f.tree_branches(t)
        assert f.branch_parent[s.start] == -1 and (f.branch_parent[s.start + 1:s.stop] >= s.start).all()
        assert (np.diff(f.branch_depth[s]) >= 0).all()  # breadth-first inside the tree
    for d in range(f.n_level):
        assert (f.branch_depth[f.level(d)] == d).all()
    assert sum(len(f.level(d)) for d in range(f.n_level)) == f.n_branch


def test_forest_placement_is_rigid(paper):
    """A turned and shifted tree is the same tree: placement maps its rest
    geometry exactly, and nothing physical changes."""
    yaw, off = 0.7, np.array([5.0, 0.0, -3.0])
    f = forest([paper], off[None], yaw=[yaw])
    place = f.tree_placement(0)
    np.testing.assert_allclose(paper.branch_base @ place[:3, :3].T + place[:3, 3], f.branch_base, atol=1e-12)
    np.testing.assert_allclose(np.einsum("ij,njk->nik", place[:3, :3], paper.branch_frame), f.branch_frame,
                               atol=1e-12)
    np.testing.assert_allclose(f.branch_frequency_hz, paper.branch_frequency_hz)
    c = np.flatnonzero(f.branch_parent >= 0)
    np.testing.assert_allclose(f.branch_base[c], f.branch_tip[f.branch_parent[c]], atol=1e-9)


def test_build_model_groups_a_multi_root_input_by_tree():
    """Two interleaved trees in any input order come out tree by tree, and the
    concatenating forest() gives the same arrays as building from scratch."""
    parent = np.array([-1, -1, 0, 1, 2, 3, 2])  # tree A: 0, 2, 4, 6; tree B: 1, 3, 5
    base = np.zeros((7, 3))
    base[1] = [5.0, 0, 0]
    axis = np.tile([0.0, 1.0, 0.0], (7, 1)) + np.random.default_rng(1).normal(0, 0.2, (7, 3))
    m = build_model(parent, base, axis, np.full(7, 0.5), np.linspace(0.1, 0.02, 7),
                    leaf_branch=np.array([5, 4, 6]), leaf_offset=np.zeros((3, 3)),
                    leaf_rot=np.tile(np.eye(3), (3, 1, 1)),
                    leaf_length=np.array([0.1, 0.2, 0.3]), leaf_width=np.full(3, 0.05))
    assert m.n_tree == 2
    np.testing.assert_array_equal(m.tree_branch_start, [0, 4, 7])
    np.testing.assert_array_equal(m.branch_tree, [0, 0, 0, 0, 1, 1, 1])
    # leaves grouped by tree, input order kept inside a tree: 4 and 6 (tree A) then 5 (tree B)
    np.testing.assert_allclose(m.leaf_length, [0.2, 0.3, 0.1])
    np.testing.assert_array_equal(m.tree_leaf_start, [0, 2, 3])


def test_forest_concatenation_equals_rebuild(small):
    """forest() concatenates derived arrays; building the same forest from the
    raw arrays gives the same model."""
    offs = np.array([[0, 0, 0], [7.0, 0, 2.0]])
    f = forest([small, small], offs)
    g = build_model(f.branch_parent, f.branch_base, f.branch_frame[:, :, 1], f.branch_length, f.branch_radius,
                    frames=f.branch_frame, leaf_branch=f.leaf_branch, leaf_offset=f.leaf_offset,
                    leaf_rot=f.leaf_rot, leaf_length=f.leaf_length, leaf_width=f.leaf_width,
                    plane_branch=f.plane_branch, plane_area=f.plane_area, plane_normal=f.plane_normal)
    for k in ("branch_parent", "branch_rel_rot", "branch_attach", "branch_eff_mass", "branch_stiffness",
              "branch_damping", "branch_leaf_mass", "tree_branch_start", "tree_leaf_start", "level_start",
              "level_order"):
        np.testing.assert_allclose(getattr(f, k), getattr(g, k), atol=1e-12, err_msg=k)


def test_tree_keys_name_the_geometry():
    a, b, c = preset("small", seed=0), preset("small", seed=0), preset("small", seed=1)
    assert a.tree_key == b.tree_key != c.tree_key
    assert preset("small-leafless").tree_key[0].endswith("-leafless")


# ---- the vectorised generator against the loop-by-loop one ---------------------


@pytest.mark.parametrize("name,seed", [("small", 0), ("small", 5), ("sapling", 3)])
def test_generator_matches_the_loop_reference(name, seed):
    """The vectorised generator draws the same random numbers in the same
    order as the generator as first written (a loop over forks, one over
    leaves), so it grows the same tree: same topology and counts exactly,
    geometry to rounding."""
    from treesway.trees.presets import PRESET_PARAMS
    from treesway.trees.reference import generate_tree_reference

    # (the trunk in one link: tests/trees/test_trunk_chain.py checks a split trunk against it)
    p = replace(PRESET_PARAMS[name], planes_per_cluster=2 if seed == 5 else 1, trunk_segments=1)
    a = generate_tree(p, seed=seed, name=name)
    b = generate_tree_reference(p, seed=seed, name=name)
    for k in ("branch_parent", "leaf_branch", "plane_branch"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)
    for k in ("branch_base", "branch_frame", "branch_length", "branch_radius", "leaf_offset", "leaf_rot",
              "leaf_length", "leaf_width", "plane_area", "plane_normal", "branch_leaf_mass"):
        np.testing.assert_allclose(getattr(a, k), getattr(b, k), rtol=1e-12, atol=1e-12, err_msg=k)
    np.testing.assert_allclose(a.branch_eff_mass, b.branch_eff_mass, rtol=1e-10)
