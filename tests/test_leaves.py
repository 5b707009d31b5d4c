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
    ang = np.array([motion.angles(t) for t in np.arange(0, 30, 0.1)])  # no wind scaling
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
