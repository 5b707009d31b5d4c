"""The contact pass poses the branches it moved with its own copy of the
dynamics kernels' pose (numba's cache does not see a jitted call into another
file: tests/test_jit_rule.py). The copy must give the dynamics' bits.

``treesway.contacts.kernels._pose_changed`` against
``treesway.dynamics.kernels.kinematics``, on random bends small and large:
every branch posed from scratch, and a few moved branches whose subtrees are
posed again on the pose the dynamics left (what the pass does); on generated
trees (every branch on its parent's axis) and with branches moved off their
parent's axis."""

from __future__ import annotations

import numpy as np
import pytest

from treesway.contacts import kernels as ck
from treesway.dynamics import kernels as dk
from treesway.dynamics import rest_state
from treesway.dynamics.pack import pack_branches
from treesway.trees.presets import make_tree

POSE = ("rot", "pos", "tip", "ex", "ez")


def _model(name: str, off_axis: bool):
    """The preset's arrays as both kernels take them (``off_axis``: each
    child's attachment moved off its parent's axis by up to a tenth of the
    parent's length)."""
    m = make_tree(name)
    br = pack_branches(m)
    if off_axis:
        rng = np.random.default_rng(11)
        attach = m.branch_attach.copy()
        child = m.branch_parent >= 0
        reach = 0.1 * m.branch_length[m.branch_parent[child]]
        attach[child] += reach[:, None] * rng.uniform(-1.0, 1.0, (int(child.sum()), 3))
        br = br._replace(attach=attach)
    return m, br


def _dynamics_pose(br, st, u):
    st.u[:] = u
    dk.kinematics(br, st.arrays())
    return {k: getattr(st, k).copy() for k in POSE}


def _contact_pose(br, start: dict, u, changed):
    """``_pose_changed`` from the pose ``start`` with the branches ``changed`` moved to ``u``."""
    n = u.shape[0]
    out = {k: v.copy() for k, v in start.items()}
    changed = changed.copy()
    k, _far, _far2 = ck._pose_changed(np.ascontiguousarray(br.parent, np.int64), br.rel_rot, br.attach, br.length,
                                      u, changed, out["rot"], out["pos"], out["tip"], out["ex"], out["ez"],
                                      np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n), np.zeros(n), n)
    return out, k, changed


def _same(a: dict, b: dict) -> bool:
    return all(np.array_equal(a[k], b[k]) for k in POSE)


@pytest.mark.parametrize("name, off_axis", [("paper", False), ("small", False), ("small", True)])
def test_the_contact_pose_is_the_dynamics_pose_bit_for_bit(name, off_axis):
    m, br = _model(name, off_axis)
    st = rest_state(m)
    n = m.n_branch
    rng = np.random.default_rng(3)
    garbage = {k: rng.normal(size=getattr(st, k).shape) for k in POSE}
    for scale in (0.01, 0.3, 3.0):  # |u| / L: a breeze, a storm, folded over
        u = scale * m.branch_length[:, None] * rng.normal(size=(n, 2))
        want = _dynamics_pose(br, st, u)
        got, k, _ = _contact_pose(br, garbage, u, np.ones(n, np.bool_))
        assert k == n
        for key in POSE:
            assert np.array_equal(got[key], want[key]), (scale, key)

        # a few branches moved (and so their subtrees), on the pose of the old u
        moved = rng.choice(n, size=5, replace=False)
        u2 = u.copy()
        u2[moved] += 0.05 * m.branch_length[moved, None] * rng.normal(size=(5, 2))
        changed = np.zeros(n, np.bool_)
        changed[moved] = True
        want2 = _dynamics_pose(br, st, u2)
        got2, k2, marked = _contact_pose(br, want, u2, changed)
        subtree = np.zeros(n, np.bool_)
        for i in range(n):  # parents first
            p = m.branch_parent[i]
            subtree[i] = changed[i] or (p >= 0 and subtree[p])
        assert k2 == int(subtree.sum()) and np.array_equal(marked, subtree)
        for key in POSE:
            assert np.array_equal(got2[key], want2[key]), (scale, key)


def test_the_comparison_sees_one_ulp():
    """The check above can fail: the contact copy on a ``u`` one ulp off at a
    single branch gives other bits than the dynamics' pose."""
    m, br = _model("small", False)
    st = rest_state(m)
    n = m.n_branch
    u = 0.3 * m.branch_length[:, None] * np.random.default_rng(5).normal(size=(n, 2))
    want = _dynamics_pose(br, st, u)
    u_off = u.copy()
    u_off[n // 2, 0] = np.nextafter(u_off[n // 2, 0], np.inf)
    got, _, _ = _contact_pose(br, want, u_off, np.ones(n, np.bool_))
    assert not _same(got, want)
    got, _, _ = _contact_pose(br, want, u, np.ones(n, np.bool_))
    assert _same(got, want)
