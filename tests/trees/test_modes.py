"""The whole-tree modes: the linearised tree's mass and stiffness, eigen-solved."""

import numpy as np
import pytest

from tests.conftest import one_branch
from treesway import ParameterError, build_model, make_tree
from treesway.trees.modes import _lowest, mass_matrix, whole_tree_modes


def test_a_single_cantilever_rings_at_sqrt_k_over_m():
    m = one_branch(length=0.6, radius=0.006)
    M, K, moving = mass_matrix(m)
    assert M.shape == (2, 2) and list(moving) == [0]
    np.testing.assert_allclose(M, np.eye(2) * m.branch_eff_mass[0], rtol=1e-12)
    modes = whole_tree_modes(m, 5)
    assert len(modes) == 2 and modes[0]["moves"] == "trunk"
    f = np.sqrt(m.branch_stiffness[0] / m.branch_eff_mass[0]) / (2 * np.pi)
    for md in modes:
        assert md["frequency_hz"] == pytest.approx(f, rel=1e-9)
    assert whole_tree_modes(m, 5, fix_roots=True) == []


def _chain(l1=1.0, l2=0.6, r1=0.02, r2=0.012):
    return build_model(np.array([-1, 0]), np.array([[0.0, 0.0, 0.0], [0.0, l1, 0.0]]),
                       np.array([[0.0, 1.0, 0.0], [0.0, 1.0, 0.0]]), np.array([l1, l2]), np.array([r1, r2]))


def test_a_two_branch_chain_matches_the_hand_computed_two_dof_problem():
    """A vertical rod of length L1 with a second, L2, standing on its tip:
    in one bending plane, with theta_1 = u_1 / L1 and the child's own turn
    theta_2 = u_2 / L2, a point s along the child is at L1 th1 + s (th1 + th2),
    so 2T = m1 L1^2/3 th1'^2 + m2 (A^2 + A B L2 + B^2 L2^2 / 3),
    A = L1 th1', B = th1' + th2'."""
    l1, l2 = 1.0, 0.6
    model = _chain(l1, l2)
    m1, m2 = model.branch_mass
    k1, k2 = model.branch_stiffness
    Mth = np.array([[m1 * l1**2 / 3 + m2 * (l1**2 + l1 * l2 + l2**2 / 3), m2 * (l1 * l2 / 2 + l2**2 / 3)],
                    [m2 * (l1 * l2 / 2 + l2**2 / 3), m2 * l2**2 / 3]])
    T = np.diag([1 / l1, 1 / l2])
    Mu = T @ Mth @ T
    from scipy.linalg import eigh

    w2 = eigh(np.diag([k1, k2]), Mu, eigvals_only=True)
    want = np.sqrt(w2) / (2 * np.pi)
    M, K, _ = mass_matrix(model)
    # the in-plane (x) coordinates of the two branches: 0 and 2
    np.testing.assert_allclose(M[np.ix_([0, 2], [0, 2])], Mu, rtol=1e-12)
    np.testing.assert_allclose(M[np.ix_([1, 3], [1, 3])], Mu, rtol=1e-12)
    assert np.abs(M[np.ix_([0, 2], [1, 3])]).max() < 1e-12 * np.abs(Mu).max()
    got = [md["frequency_hz"] for md in whole_tree_modes(model, 4)]
    np.testing.assert_allclose(got, np.repeat(want, 2), rtol=1e-9)
    # the coupled first mode lies below both branches on their own springs
    assert got[0] < model.branch_frequency_hz.min()


def test_lanczos_and_the_dense_solve_agree(small):
    M, K, _ = mass_matrix(small)
    f_dense, phi_dense = _lowest(M, K, 5, dense=True)
    f_lanczos, phi_lanczos = _lowest(M, K, 5, dense=False)
    np.testing.assert_allclose(f_lanczos, f_dense, rtol=1e-9)
    # unit strain energy, and M-orthogonal shapes
    np.testing.assert_allclose((K[:, None] * phi_dense**2).sum(0), 1.0, rtol=1e-9)
    g = phi_dense.T @ M @ phi_dense
    assert np.abs(g - np.diag(np.diag(g))).max() < 1e-9 * np.abs(g).max()


def test_the_paper_tree_sways_below_its_limbs(paper):
    modes = whole_tree_modes(paper, 5)
    f = [md["frequency_hz"] for md in modes]
    assert f == sorted(f) and 0.1 < f[0] < 1.0
    assert modes[0]["moves"] == "trunk" and modes[-1]["moves"] == "limb"
    for md in modes:
        assert sum(md["shares"].values()) == pytest.approx(1.0)


def test_a_tree_too_large_for_the_eigen_solve_is_one_line_in_info(monkeypatch, capsys):
    """The modes' mass matrix is dense, 8 (2 n)^2 bytes: a tree over the bound
    gets no modes and a line saying why, not a MemoryError traceback (a 100 m
    conifer with dense whorls needed 60 GiB)."""
    import json

    from treesway.cli import main
    from treesway.trees import modes

    small = modes.modes_bytes(make_tree("small"))
    monkeypatch.setattr(modes, "MODES_MAX_BYTES", small - 1)
    with pytest.raises(ParameterError, match="GiB mass matrix"):
        modes.whole_tree_modes(make_tree("small"))
    assert main(["info", "--preset", "small"]) == 0
    out = capsys.readouterr().out
    assert "whole-tree mode not computed: whole-tree modes: 31 branches need" in out
    assert main(["info", "--preset", "small", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["modes"] == [] and "not computed" in d["modes_note"]
    monkeypatch.setattr(modes, "MODES_MAX_BYTES", small)
    assert len(modes.whole_tree_modes(make_tree("small"))) == 5


def _point_jacobian(model, branch, x, fix_roots):
    """The dense reference: the point's velocity per coordinate of mass_matrix's ``u``."""
    from treesway.trees.modes import joint_axes

    M, K, moving = mass_matrix(model, fix_roots)
    col = np.full(model.n_branch, -1)
    col[moving] = np.arange(moving.size)
    w = joint_axes(model)
    J = np.zeros((3, M.shape[0]))
    b = branch
    while b >= 0:
        if col[b] >= 0:
            for e in range(2):
                J[:, 2 * col[b] + e] = np.cross(w[b, e], x - model.branch_base[b])
        b = int(model.branch_parent[b])
    return M, K, J


@pytest.mark.parametrize("fix_roots", [False, True])
def test_point_mechanics_is_the_dense_operational_space_inertia_and_compliance(small, fix_roots):
    """point_mechanics (O(n), the articulated-body algorithm) against the
    dense ``J M^-1 J^T``, ``J K^-1 J^T`` and the static shape's ``u^T M u``."""
    from treesway.trees.modes import point_mechanics

    rng = np.random.default_rng(3)
    for i in (1, 4, 9, 17, 30, 0):
        s = rng.uniform(0.1, 1.0)
        x = small.branch_base[i] + s * small.branch_length[i] * small.branch_frame[i, :, 1] + 0.01 * rng.normal(size=3)
        pm = point_mechanics(small, i, x, fix_roots)
        if i == 0 and fix_roots:  # a held trunk: nothing moves the point
            assert not pm.moving and pm.mass == np.inf and pm.stiffness == np.inf
            continue
        M, K, J = _point_jacobian(small, i, x, fix_roots)
        inv_mass = J @ np.linalg.solve(M, J.T)
        compliance = J @ (J.T / K[:, None])
        np.testing.assert_allclose(pm.inverse_mass, inv_mass, rtol=1e-9, atol=1e-12 * np.abs(inv_mass).max())
        np.testing.assert_allclose(pm.compliance, compliance, rtol=1e-9, atol=1e-15)
        ev, vec = np.linalg.eigh(compliance)
        u = (J.T @ vec[:, -1]) / K / ev[-1]
        assert pm.shape_mass == pytest.approx(u @ M @ u, rel=1e-9)
        assert pm.mass == pytest.approx(1.0 / np.linalg.eigvalsh(inv_mass).max(), rel=1e-9)
        assert pm.stiffness == pytest.approx(1.0 / ev[-1], rel=1e-9)
        assert pm.mass <= pm.shape_mass  # the lightest apparent mass is no more than any shape's


def test_point_mechanics_of_a_forest_tree_is_that_tree_alone(small):
    from treesway.model import forest
    from treesway.trees.modes import point_mechanics

    f = forest([small, small], np.array([[0.0, 0.0, 0.0], [5.0, 0.0, 0.0]]))
    i = 9
    x = small.branch_base[i] + 0.6 * small.branch_length[i] * small.branch_frame[i, :, 1]
    one = point_mechanics(small, i, x, False)
    two = point_mechanics(f, small.n_branch + i, x + [5.0, 0.0, 0.0], False)
    np.testing.assert_allclose(two.inverse_mass, one.inverse_mass, rtol=1e-9)
    np.testing.assert_allclose(two.compliance, one.compliance, rtol=1e-9)
    assert two.shape_mass == pytest.approx(one.shape_mass, rel=1e-9)
