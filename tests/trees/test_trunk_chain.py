"""A straight stem split into links on the hinge law (model.hinge_factor,
TreeParams.trunk_segments): the chain against the Euler-Bernoulli
cantilever, and the split tree against the tree of one-link trunks."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from treesway import geometry
from treesway.contacts import capsule_pairs
from treesway.model import Materials, build_model, hinge_factor, stem_links, straight_continuation
from treesway.trees.generate import TreeParams, generate_tree
from treesway.trees.lod import prune_mask, reduce
from treesway.trees.modes import mode_shapes
from treesway.trees.presets import PRESET_PARAMS, make_tree
from treesway.trees.treefile import from_dict, to_dict
from treesway.validate import ParameterError

E, RHO, L, R0 = 1.0e9, 900.0, 10.0, 0.1
MAT = Materials(elastic_modulus_pa=E, wood_density_kg_m3=RHO)


def _i(r):
    """The model's second moment of area: a square of the circle's area (Eq. 5)."""
    return np.pi**2 * r**4 / 12.0


def _radius(s, taper):
    return R0 * (1.0 - taper * s / L)


def _chain(n, taper=0.0, factor=True):
    """A vertical cantilever of ``n`` equal links on the hinge law (radius at
    each link's base, as the model takes it), and the links' base heights."""
    s = np.arange(n) * L / n
    length = np.full(n, L / n)
    base = np.zeros((n, 3))
    base[:, 1] = s
    model = build_model(np.arange(-1, n - 1), base, np.tile([0.0, 1.0, 0.0], (n, 1)), length, _radius(s, taper),
                        materials=MAT, stiffness_factor=hinge_factor(length, L - s) if factor else None)
    return model, s


def _tip_deflection(model, s):
    """Static tip deflection per unit tip force: each joint turns by
    ``F a / kappa`` (``kappa = k L^2``) and moves the tip by that times ``a``."""
    kappa = model.branch_stiffness * model.branch_length**2
    return float(np.sum((L - s) ** 2 / kappa))


def _beam_deflection(taper):
    s = (np.arange(200000) + 0.5) * L / 200000
    return float(np.sum((L - s) ** 2 / (E * _i(_radius(s, taper)))) * L / 200000)


def _beam_f1(taper, n_el=200):
    """The continuous beam's first frequency: Hermite beam elements (an independent discretisation)."""
    from scipy.linalg import eigh

    n = n_el + 1
    h = L / n_el
    K = np.zeros((2 * n, 2 * n))
    M = np.zeros((2 * n, 2 * n))
    ke = np.array([[12, 6 * h, -12, 6 * h], [6 * h, 4 * h * h, -6 * h, 2 * h * h],
                   [-12, -6 * h, 12, -6 * h], [6 * h, 2 * h * h, -6 * h, 4 * h * h]]) / h**3
    me = np.array([[156, 22 * h, 54, -13 * h], [22 * h, 4 * h * h, 13 * h, -3 * h * h],
                   [54, 13 * h, 156, -22 * h], [-13 * h, -3 * h * h, -22 * h, 4 * h * h]]) * h / 420
    for e in range(n_el):
        r = _radius((e + 0.5) * h, taper)
        k = slice(2 * e, 2 * e + 4)
        K[k, k] += E * _i(r) * ke
        M[k, k] += RHO * np.pi * r * r * me
    w = eigh(K[2:, 2:], M[2:, 2:], eigvals_only=True, subset_by_index=[0, 0])
    return float(np.sqrt(w[0]) / (2 * np.pi))


def test_the_hinge_law_is_eq4_at_the_top_and_e_i_over_l_far_below():
    np.testing.assert_array_equal(hinge_factor(np.array([2.0]), np.array([2.0])), [1.0])
    assert hinge_factor(np.array([1e-6]), np.array([1.0]))[0] == pytest.approx(1.0 / 3.0, rel=1e-5)
    f = hinge_factor(np.full(8, 1.0), np.arange(8, 0, -1.0))
    assert np.all(np.diff(f) > 0) and f[-1] == 1.0 and f[0] > 1.0 / 3.0


def test_one_link_keeps_the_paper_law_bit_for_bit():
    a, _ = _chain(1, factor=False)
    b, _ = _chain(1)
    assert a.branch_stiffness_factor is None
    np.testing.assert_array_equal(a.branch_stiffness, b.branch_stiffness)
    np.testing.assert_array_equal(a.branch_stiffness, E * np.pi**2 * R0**4 / (4 * L**3))
    assert make_tree("paper").branch_stiffness_factor is None


# the chain's error against the beam, N = 1..8 (docs/physics.md, section 1)
UNIFORM_F1 = [-0.147, -0.113, -0.086, -0.069, -0.058, -0.050, -0.043, -0.039]
TAPERED_DEFLECTION = [-0.500, -0.365, -0.286, -0.234, -0.197, -0.171, -0.150, -0.134]
TAPERED_F1 = [-0.351, -0.179, -0.120, -0.090, -0.072, -0.060, -0.051, -0.045]


def test_the_chain_has_the_cantilevers_tip_deflection_and_converges_to_its_first_mode():
    """Uniform: the tip deflection under a tip load is F L^3 / (3 E I) at
    every N (the law is exact for a uniform link), the first frequency
    approaches 1.875^2 / (2 pi) sqrt(E I / (rho A L^4)) from below."""
    exact = L**3 / (3 * E * _i(R0))
    f_beam = 1.875104**2 / (2 * np.pi) * np.sqrt(E * _i(R0) / (RHO * np.pi * R0**2 * L**4))
    assert _beam_f1(0.0) == pytest.approx(f_beam, rel=1e-4)
    err = []
    for n in range(1, 9):
        model, s = _chain(n)
        assert _tip_deflection(model, s) == pytest.approx(exact, rel=1e-12)
        err.append(mode_shapes(model, 1)[0][0] / f_beam - 1.0)
    np.testing.assert_allclose(err, UNIFORM_F1, atol=1.5e-3)
    assert np.all(np.diff(np.abs(err)) < 0)
    # the hinge law E I / L_s on every link (no top correction) is 3x too soft at N = 1, 20 % at N = 8
    model, s = _chain(8, factor=False)
    soft = replace(model, branch_stiffness=model.branch_stiffness / 3.0)
    assert _tip_deflection(soft, s) / exact - 1.0 == pytest.approx(0.195, abs=2e-3)


def test_a_tapered_chain_converges_to_the_tapered_beam():
    """Radius falling linearly to half at the top, each link at its base
    radius: the deflection and the first frequency approach the beam's
    (quadrature; Hermite elements) from the stiff side as N grows."""
    d_beam, f_beam = _beam_deflection(0.5), _beam_f1(0.5)
    dd, ff = [], []
    for n in range(1, 9):
        model, s = _chain(n, taper=0.5)
        dd.append(_tip_deflection(model, s) / d_beam - 1.0)
        ff.append(mode_shapes(model, 1)[0][0] / f_beam - 1.0)
    np.testing.assert_allclose(dd, TAPERED_DEFLECTION, atol=1.5e-3)
    np.testing.assert_allclose(ff, TAPERED_F1, atol=1.5e-3)
    assert np.all(np.diff(np.abs(dd)) < 0) and np.all(np.diff(np.abs(ff)) < 0)


def test_trunk_segments_is_validated():
    for bad in (0, 9, 2.5, True):
        with pytest.raises(ParameterError, match="trunk_segments"):
            TreeParams(trunk_segments=bad).validated()
    with pytest.raises(ParameterError, match="stem_hinges"):
        TreeParams(stem_hinges=1).validated()


@pytest.mark.parametrize("name", ["sapling", "broadleaf", "conifer"])
def test_a_split_trunk_is_the_same_tree_at_rest(name):
    """The links are collinear, of the trunk's radius, and what the trunk
    carried hangs from the top link where it hung: every other branch, leaf
    and plane is where it was; the links' factors follow the hinge law."""
    p = PRESET_PARAMS[name]
    one = generate_tree(replace(p, trunk_segments=1, stem_hinges=False), seed=2, name=name)
    split = generate_tree(replace(p, trunk_segments=5, stem_hinges=False), seed=2, name=name)
    assert split.n_branch == one.n_branch + 4
    links = np.flatnonzero(stem_links(split))
    np.testing.assert_array_equal(links, np.arange(5))
    assert straight_continuation(split)[1:5].all() and not straight_continuation(one).any()
    np.testing.assert_allclose(split.branch_length[:5], one.branch_length[0] / 5, rtol=1e-12)
    np.testing.assert_array_equal(split.branch_radius[:5], one.branch_radius[0])
    np.testing.assert_allclose(split.branch_tip[4], one.branch_tip[0], atol=1e-12)
    np.testing.assert_allclose(split.branch_frame[:5], np.broadcast_to(one.branch_frame[0], (5, 3, 3)), atol=1e-12)
    np.testing.assert_allclose(split.branch_base[5:], one.branch_base[1:], atol=1e-12)
    np.testing.assert_allclose(split.branch_frame[5:], one.branch_frame[1:], atol=1e-12)
    np.testing.assert_array_equal(split.branch_parent[5:] - 4, np.where(one.branch_parent[1:] == 0, 0,
                                                                        one.branch_parent[1:]))
    np.testing.assert_array_equal(split.leaf_branch - 4, one.leaf_branch)
    np.testing.assert_allclose(geometry.leaf_positions(split, np.arange(split.n_leaf)),
                               geometry.leaf_positions(one, np.arange(one.n_leaf)), atol=1e-12)
    np.testing.assert_array_equal(split.branch_stiffness[5:], one.branch_stiffness[1:])
    a = one.branch_length[0] - np.arange(5) * one.branch_length[0] / 5
    np.testing.assert_allclose(split.stiffness_factor[:5], hinge_factor(split.branch_length[:5], a), rtol=1e-12)
    assert np.all(split.stiffness_factor[5:] == 1.0)
    # damped as the stem: c_i = 2 zeta k_i / omega_s, omega_s the one-link trunk's own frequency
    zeta = split.materials.damping_ratio
    np.testing.assert_allclose(split.branch_damping[:5], 2 * zeta * split.branch_stiffness[:5] * np.sqrt(
        one.branch_eff_mass[0] / one.branch_stiffness[0]), rtol=1e-9)
    np.testing.assert_allclose(split.branch_damping[5:], one.branch_damping[1:], rtol=1e-12)
    # the wood is the same: the links share the trunk's mass
    assert split.branch_mass[:5].sum() == pytest.approx(one.branch_mass[0], rel=1e-12)
    # no two branches overlap at rest that did not before (the links' neighbours share joints)
    assert capsule_pairs(split.branch_base, split.branch_tip, split.branch_radius, split.branch_parent,
                         p.branch_clearance_m).shape[0] == capsule_pairs(
        one.branch_base, one.branch_tip, one.branch_radius, one.branch_parent, p.branch_clearance_m).shape[0]


def test_a_split_trunk_renders_as_the_one_tube():
    """Every vertex of the one-link trunk's bark is a vertex of the split
    one's (same sides on every branch, the same taper and root flare); the
    links add rings on the same surface."""
    one = generate_tree(replace(PRESET_PARAMS["broadleaf"], trunk_segments=1), seed=1)
    split = generate_tree(replace(PRESET_PARAMS["broadleaf"], trunk_segments=8), seed=1)
    a, b = geometry.bark_mesh(one), geometry.bark_mesh(split)
    pa, na, _ = a.rest_world(one)
    pb, nb, _ = b.rest_world(split)
    from scipy.spatial import cKDTree

    d, k = cKDTree(pb).query(pa)
    assert d.max() < 1e-9
    crown_a, crown_b = a.branch >= 1, b.branch >= 8  # above the trunk: the same vertices, in the same order
    np.testing.assert_array_equal(b.branch[crown_b] - 7, a.branch[crown_a])
    for x, y_ in ((pb, pa), (nb, na), (b.uv, a.uv), (b.along_m, a.along_m)):
        np.testing.assert_allclose(x[crown_b], y_[crown_a], atol=1e-9)
    trunk = np.flatnonzero(b.branch < 8)
    extra = trunk[cKDTree(pa).query(pb[trunk])[0] > 1e-9]  # the rings the links add: on the one tube's surface
    assert extra.size
    r0, r1, length = one.branch_radius[0], geometry.tip_radii(one)[0], one.branch_length[0]
    rel = pb[extra] - one.branch_base[0]
    ax = one.branch_frame[0, :, 1]
    y = rel @ ax
    np.testing.assert_allclose(np.linalg.norm(rel - y[:, None] * ax, axis=1), r0 + (r1 - r0) * y / length,
                               rtol=1e-9)


def test_a_split_trunk_keeps_the_first_modes_structural_damping():
    """Each link damped at its own frequency (a short link under the whole
    crown rings fast on its own) would halve the first mode's structural
    damping; damped as the stem, it stays within 15 % of the one-link
    trunk's."""
    def modal(model):
        f, phi, M, moving = mode_shapes(model, 1)
        C = np.repeat(model.branch_damping[moving], 2)
        p = phi[:, 0]
        return float(p @ (C * p)) / (4 * np.pi * f[0] * float(p @ M @ p))

    for name in ("sapling", "broadleaf"):
        p = PRESET_PARAMS[name]
        one = modal(generate_tree(replace(p, trunk_segments=1)))
        assert modal(generate_tree(p)) == pytest.approx(one, rel=0.15)


def test_motion_lod_never_takes_a_trunk_link():
    tree = make_tree("sapling")
    links = stem_links(tree)
    assert links.sum() == 8
    mask = prune_mask(tree, 8)
    assert not mask[links].any()
    red = reduce(tree, 8)
    np.testing.assert_array_equal(red.model.stiffness_factor[:8], tree.stiffness_factor[:8])
    assert red.model.n_branch >= 8


def test_the_factor_travels_with_the_tree():
    tree = make_tree("broadleaf")
    assert tree.branch_stiffness_factor is not None
    bare = make_tree("broadleaf-leafless")
    np.testing.assert_array_equal(bare.branch_stiffness, tree.branch_stiffness)
    again = from_dict(to_dict(tree))
    np.testing.assert_array_equal(again.branch_stiffness, tree.branch_stiffness)
    np.testing.assert_array_equal(again.branch_stiffness_factor, tree.branch_stiffness_factor)
    from treesway.model import forest

    two = forest([tree, make_tree("paper")], np.array([[0.0, 0, 0], [30.0, 0, 0]]))
    np.testing.assert_array_equal(two.stiffness_factor[:tree.n_branch], tree.stiffness_factor)
    assert np.all(two.stiffness_factor[tree.n_branch:] == 1.0)
    with pytest.raises(ParameterError, match="stiffness factor"):
        build_model(np.array([-1]), np.zeros((1, 3)), np.array([[0.0, 1, 0]]), np.ones(1), np.full(1, 0.1),
                    stiffness_factor=np.array([0.0]))


def test_the_field_pluck_turns_a_split_trunk_as_a_whole():
    """The field report's pluck turns the trunk by PLUCK_RAD: its top moves
    by that times its length whether the trunk is one link or eight (by its
    lowest link's turn, eight links would be plucked 3.6 times harder)."""
    from treesway.analysis.field import PLUCK_RAD, pluck_scale, trunk_top_move

    for n in (1, 8):
        tree = generate_tree(replace(PRESET_PARAMS["sapling"], trunk_segments=n))
        f, phi, M, moving = mode_shapes(tree, 1)
        shape = phi[:, 0].reshape(-1, 2)
        move = trunk_top_move(tree, pluck_scale(tree, shape, moving) * shape, moving)
        length = tree.branch_length[stem_links(tree)].sum()
        assert np.linalg.norm(move) == pytest.approx(PLUCK_RAD * length, rel=1e-9)


@pytest.mark.parametrize("model", ["paper", "full"])
def test_a_held_trunk_holds_every_link(model):
    """--hold-trunk holds the whole split trunk, not just its lowest link:
    in a strong breeze every stem link stays at rest while the crown moves,
    in both models; the held tree's modes are the one-link trunk's."""
    from treesway.dynamics import DynamicsParams
    from treesway.scene import Scene
    from treesway.trees.modes import whole_tree_modes
    from treesway.wind import named_wind

    m8 = make_tree("broadleaf")
    held = stem_links(m8)
    assert held.sum() == 8
    scene = Scene(m8, named_wind("strong breeze"), DynamicsParams(model=model, fix_roots=True))
    for _ in range(45):
        scene.advance(1 / 30)
    assert np.abs(scene.state.u[held]).max() == 0.0
    np.testing.assert_allclose(scene.state.tip[held], m8.branch_tip[held], atol=1e-12)
    assert np.linalg.norm(scene.state.tip - m8.branch_tip, axis=1).max() > 0.05  # the crown sways
    if model == "full":
        m1 = make_tree("broadleaf", overrides={"trunk_segments": 1})
        f8 = [d["frequency_hz"] for d in whole_tree_modes(m8, 3, fix_roots=True)]
        f1 = [d["frequency_hz"] for d in whole_tree_modes(m1, 3, fix_roots=True)]
        np.testing.assert_allclose(f8, f1, rtol=1e-9)
