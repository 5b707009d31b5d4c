import numpy as np

from treesway.leaves import LeafMotion, LeafParams, leaf_matrices_reference
from treesway.scene import Scene


def test_leaf_matrices_match_reference(small):
    scene = Scene(small, seed=2)
    for _ in range(10):
        scene.advance(1 / 30)
    M = scene.leaf_matrices()
    ref = leaf_matrices_reference(small, scene.leaf_angles(), scene.state.rot, scene.state.pos)
    np.testing.assert_allclose(M, ref, atol=2e-6)


def test_leaves_ride_on_their_branch(small):
    scene = Scene(small, seed=0)
    for _ in range(20):
        scene.advance(1 / 30)
    M = scene.leaf_matrices().astype(np.float64)
    b = small.leaf_branch
    expected = scene.state.pos[b] + np.einsum("nij,nj->ni", scene.state.rot[b], small.leaf_offset)
    np.testing.assert_allclose(M[:, :3, 3], expected, atol=1e-5)
    # rotations stay orthonormal
    R = M[:, :3, :3]
    np.testing.assert_allclose(np.einsum("nji,njk->nik", R, R), np.broadcast_to(np.eye(3), R.shape), atol=1e-5)


def test_flutter_angles_bounded_spiral_and_vertical_larger(small):
    p = LeafParams()
    motion = LeafMotion(small, p, seed=1)
    ang = np.array([motion.angles(t).copy() for t in np.arange(0, 30, 0.1)])  # no wind scaling (angles reuses a buffer)
    wx, wy = np.radians(p.horizontal_deg), np.radians(p.vertical_deg)
    assert np.abs(ang[..., 0]).max() <= wx + 1e-12 and np.abs(ang[..., 1]).max() <= wy + 1e-12
    assert ang[..., 1].std() > ang[..., 0].std()  # W_Y > W_X
    # Eq. 10: theta_R - a theta_X is the pure noise part, bounded by W_R
    assert np.abs(ang[..., 2] - p.spiral * ang[..., 0]).max() <= np.radians(p.petiole_deg) + 1e-12
    # each leaf its own noise
    assert np.corrcoef(ang[:, 0, 1], ang[:, 1, 1])[0, 1] < 0.9


def test_calm_leaves_are_still(small):
    motion = LeafMotion(small)
    ang = motion.angles(3.0, wind_at=np.zeros((small.n_branch, 3)))
    assert np.abs(ang).max() == 0


def test_leaf_transforms_do_not_depend_on_threads(small, monkeypatch):
    from treesway import leaves
    from treesway.dynamics import get_threads, max_threads, set_threads

    monkeypatch.setattr(leaves, "LEAVES_PER_THREAD", 8)  # the small tree's 72 leaves on several threads
    if max_threads() < 2:
        import pytest

        pytest.skip("one core: nothing to compare")
    scene = Scene(small, seed=3)
    for _ in range(5):
        scene.advance(1 / 30)
    before = get_threads()
    try:
        out = []
        for n in (1, 2):
            set_threads(n)
            out.append(scene.leaves.matrices(scene.time, scene.state.rot, scene.state.pos, scene.state.wind_at))
    finally:
        set_threads(before)
    np.testing.assert_array_equal(out[0], out[1])


def test_leaf_transforms_are_computed_only_when_read(small, monkeypatch):
    scene = Scene(small, seed=0)
    calls = []
    real = scene.leaves.matrices
    monkeypatch.setattr(scene.leaves, "matrices", lambda *a, **k: calls.append(1) or real(*a, **k))
    for _ in range(5):
        scene.advance(1 / 30)
    assert calls == []  # stepping alone computes no leaves
    first = scene.leaf_matrices().copy()
    np.testing.assert_array_equal(scene.leaf_matrices(), first)
    assert len(calls) == 1  # read twice in a frame: computed once
    scene.advance(1 / 30)
    assert not np.array_equal(scene.leaf_matrices(), first) and len(calls) == 2
