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


def test_angles_kernel_matches_the_noise_bank_in_numpy(small, monkeypatch):
    """The parallel angles kernel (float32 tables, as the leaf transforms)
    against the noise bank's float64 sampling times gain and amplitude plus
    the spiral term, written out here; float32 output, and any thread count."""
    from treesway import leaves
    from treesway.dynamics import max_threads, set_threads

    p = LeafParams()
    motion = LeafMotion(small, p, seed=4)
    wind_at = np.random.default_rng(0).normal(0.0, 4.0, size=(small.n_branch, 3))
    for t in (0.0, 7.31, 1234.5):
        got = motion.angles(t, wind_at).copy()
        noise = motion.noise.sample(t, motion.amplitude)
        gain = np.minimum(np.linalg.norm(wind_at, axis=1) / p.reference_speed, p.max_gain)[small.leaf_branch]
        ref = noise * gain[:, None]
        ref[:, 2] += p.spiral * ref[:, 0]
        np.testing.assert_allclose(got, ref, atol=1e-6)
        out32 = np.empty((small.n_leaf, 3), np.float32)
        motion.angles(t, wind_at, out=out32)
        np.testing.assert_allclose(out32, got, rtol=1e-6, atol=1e-7)
    if max_threads() > 1:
        monkeypatch.setattr(leaves, "LEAVES_PER_THREAD", 8)
        monkeypatch.setattr(leaves, "ANGLE_CHUNK", 8)
        set_threads(1)
        one = motion.angles(5.0, wind_at).copy()
        set_threads(None)
        np.testing.assert_array_equal(motion.angles(5.0, wind_at), one)


def test_angles_refuse_a_wrong_output(small):
    import pytest

    motion = LeafMotion(small)
    with pytest.raises(ValueError, match="out"):
        motion.angles(1.0, out=np.empty((small.n_leaf, 2)))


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


def _matrices(scene, **kw):
    st = scene.state
    return scene.leaves.matrices(scene.time, st.rot, st.pos, st.wind_at, **kw)


def test_leaf_transforms_bit_identical_for_any_thread_count(paper, monkeypatch):
    """Two paper trees: 16 work items of the leaf kernel, handed to the
    threads as they come free; the result does not depend on who did which."""
    from treesway import forest, leaves
    from treesway.dynamics import get_threads, max_threads, set_threads

    if max_threads() < 2:
        import pytest

        pytest.skip("one core: nothing to compare")
    monkeypatch.setattr(leaves, "LEAVES_PER_THREAD", 1000)
    model = forest([paper, paper], np.array([[0.0, 0, 0], [15.0, 0, 0]]))
    scene = Scene(model, seed=4)
    for _ in range(3):
        scene.advance(1 / 30)
    assert model.n_leaf > 8 * leaves.LEAF_CHUNK_BLOCKS * leaves.LEAF_BLOCK
    before = get_threads()
    try:
        out = []
        for n in (1, 2, 1, 2):
            set_threads(n)
            out.append(_matrices(scene))
    finally:
        set_threads(before)
    for o in out[1:]:
        np.testing.assert_array_equal(o, out[0])


def test_leaf_transforms_the_same_however_written(paper, monkeypatch):
    """Streaming stores or cached ones, an output that is not 16-byte aligned,
    a non-contiguous or float64 one: the same numbers."""
    from treesway import leaves

    scene = Scene(paper, seed=5)
    for _ in range(4):
        scene.advance(1 / 30)
    monkeypatch.setattr(leaves, "STREAM_BYTES", 1 << 62)
    cached = _matrices(scene)
    monkeypatch.setattr(leaves, "STREAM_BYTES", 0)
    streamed = _matrices(scene)
    np.testing.assert_array_equal(streamed, cached)
    buf = np.zeros(paper.n_leaf * 16 + 1, np.float32)
    off = buf[1:].reshape(paper.n_leaf, 4, 4)  # 4 bytes past an aligned start
    assert off.ctypes.data % 16 != 0
    np.testing.assert_array_equal(_matrices(scene, out=off), cached)
    strided = np.zeros((paper.n_leaf, 4, 8), np.float32)[:, :, ::2]
    np.testing.assert_array_equal(_matrices(scene, out=strided), cached)
    wide = np.zeros((paper.n_leaf, 4, 4))
    np.testing.assert_array_equal(_matrices(scene, out=wide), cached)


def test_leaf_transforms_match_reference_off_the_common_path(small):
    """Leaves not grouped by branch (runs of one), a count that is not a
    multiple of 4, angles past pi/2 (a storm on large amplitudes: the
    reduced sin/cos) and no wind at all (gain 1)."""
    import dataclasses

    rng = np.random.default_rng(0)
    keep = rng.permutation(small.n_leaf)[:small.n_leaf - 3]
    model = dataclasses.replace(small, leaf_branch=small.leaf_branch[keep], leaf_offset=small.leaf_offset[keep],
                                leaf_rot=small.leaf_rot[keep], leaf_length=small.leaf_length[keep],
                                leaf_width=small.leaf_width[keep],
                                tree_leaf_start=np.array([0, len(keep)], np.int32))
    assert model.n_leaf % 4 and (np.diff(model.leaf_branch) != 0).mean() > 0.5
    params = LeafParams(horizontal_deg=80.0, vertical_deg=90.0, petiole_deg=85.0, spiral=3.0, max_gain=4.0,
                        reference_speed=0.5)
    scene = Scene(model, leaves=params, seed=6)
    for _ in range(5):
        scene.advance(1 / 30)
    st = scene.state
    angles = scene.leaf_angles()
    assert np.abs(angles).max() > 2 * np.pi  # the reduction is exercised
    ref = leaf_matrices_reference(model, angles, st.rot, st.pos)
    np.testing.assert_allclose(scene.leaf_matrices(), ref, atol=2e-6)
    calm = scene.leaves.matrices(scene.time, st.rot, st.pos)  # no wind: every gain 1
    ref = leaf_matrices_reference(model, scene.leaves.angles(scene.time), st.rot, st.pos)
    np.testing.assert_allclose(calm, ref, atol=2e-6)


# ---- the blades' turn from the wind (LeafParams.tilt_deg) ---------------------------------------


def _normals(model):
    """Each leaf's rest normal (its rest rotation's column Y) in its branch's frame."""
    return model.leaf_rot[:, :, 1]


def test_tilt_adds_the_formula_to_theta_y_and_nothing_else(small):
    """The angles with a tilt are those without plus ``-T s|s|/(1+s^2)`` on
    theta_Y, ``s`` the branch's wind in its frame along the blade's normal
    over the tilt speed (written out here in numpy)."""
    rng = np.random.default_rng(3)
    wind_at = rng.normal(0.0, 4.0, size=(small.n_branch, 3))
    q, _ = np.linalg.qr(rng.normal(size=(small.n_branch, 3, 3)))  # any rotations
    plain = LeafMotion(small, LeafParams(), seed=5)
    turned = LeafMotion(small, LeafParams(tilt_deg=50.0, tilt_speed=2.5), seed=5)
    a0 = plain.angles(3.2, wind_at, rot=q).copy()
    a1 = turned.angles(3.2, wind_at, rot=q).copy()
    b = small.leaf_branch
    s = np.einsum("nij,ni,nj->n", q[b], wind_at[b], _normals(small)) / 2.5
    want = -np.radians(50.0) * s * np.abs(s) / (1 + s * s)
    np.testing.assert_array_equal(a1[:, [0, 2]], a0[:, [0, 2]])
    np.testing.assert_allclose(a1[:, 1] - a0[:, 1], want, atol=1e-7)  # (the kernel reads float32 normals)
    assert np.abs(want).max() > 0.3  # the check sees a real turn


def test_tilt_turns_each_blade_downwind_and_saturates(small):
    """A blade turned by the wind alone (no flutter) moves its far end along
    the wind across it in a light wind, by half the largest turn where the
    wind across it is the tilt speed, and never beyond the largest turn in a
    storm, where most blades come close to it."""
    from treesway.scene import Scene

    still = LeafParams(horizontal_deg=0, vertical_deg=0, petiole_deg=0, tilt_deg=40.0, tilt_speed=3.0)
    scene = Scene(small, leaves=still)
    st = scene.state
    n = small.n_leaf
    rest_dir = np.einsum("nij,nj->ni", st.rot[small.leaf_branch] @ small.leaf_rot, np.tile([0, 0, 1.0], (n, 1)))
    normal_w = np.einsum("nij,nj->ni", st.rot[small.leaf_branch], _normals(small))
    for speed, most in ((3.0, None), (300.0, 40.0)):
        wind = np.zeros((small.n_branch, 3))
        wind[:, 0] = speed
        st.wind_at[:] = wind
        scene._leaf_key = None
        M = scene.leaf_matrices().astype(np.float64)
        tip = M[:, :3, 2]  # the blade's axis (its leaf frame's Z)
        across = normal_w[:, 0] * speed  # the wind along each blade's normal
        moved = np.einsum("ni,i->n", tip - rest_dir, [1.0, 0, 0])
        faced = np.abs(across) > 0.3 * speed
        assert faced.sum() > 10
        if most is None:  # (a turn of tens of degrees also draws the far end back along its own axis)
            assert (moved[faced] > 0).all()  # downwind
        turn = np.degrees(np.arccos(np.clip(np.einsum("ni,ni->n", tip, rest_dir), -1, 1)))
        if most is None:  # a blade faced square-on by the tilt speed: about half the turn
            s = across / 3.0
            np.testing.assert_allclose(turn, 40.0 * s ** 2 / (1 + s ** 2), atol=0.05)  # (float32 matrices)
        else:
            assert turn.max() <= most + 1e-3 and np.percentile(turn[faced], 50) > 0.95 * most


def test_tilt_is_off_by_default_and_follows_the_parameter(small):
    import math

    from treesway.scene import Scene
    from treesway.wind import WindParams, named_wind

    assert LeafParams().tilt_deg == 0.0
    assert Scene(small, named_wind("fresh breeze")).leaves.tilt == 0.0  # the paper's leaves in every wind
    assert Scene(small, WindParams(speed=5.0), leaves=LeafParams(tilt_deg=20)).leaves.tilt == math.radians(20)


def test_tilt_needs_the_rotations_and_refuses_bad_values(small):
    import pytest

    from treesway.validate import ParameterError

    motion = LeafMotion(small, LeafParams(tilt_deg=30.0))
    with pytest.raises(ValueError, match="rot"):
        motion.angles(1.0, np.ones((small.n_branch, 3)))
    motion.angles(1.0)  # no wind: no turn, no rotations needed
    for kw, word in (({"tilt_deg": 91.0}, "tilt_deg"), ({"tilt_deg": -1.0}, "tilt_deg"),
                     ({"tilt_speed": 0.0}, "tilt_speed")):
        with pytest.raises(ParameterError, match=word):
            LeafParams(**kw).validated()


def test_tilted_leaf_transforms_match_the_reference_over_many_blocks(paper):
    """The vectorised leaf pass with a tilt, a wind that differs on every
    branch and branches turned anyhow, over the paper tree's 64 blocks of
    leaves (runs cut at block edges, groups of four past a run's end),
    against the plain numpy reference of its own angles."""
    rng = np.random.default_rng(11)
    wind_at = rng.normal(0.0, 5.0, size=(paper.n_branch, 3))
    rot, _ = np.linalg.qr(rng.normal(size=(paper.n_branch, 3, 3)))
    pos = rng.normal(size=(paper.n_branch, 3))
    for tilt in (0.0, 60.0):
        motion = LeafMotion(paper, LeafParams(tilt_deg=tilt, tilt_speed=2.0), seed=2)
        M = motion.matrices(4.4, rot, pos, wind_at)
        ref = leaf_matrices_reference(paper, motion.angles(4.4, wind_at, rot=rot).copy(), rot, pos)
        np.testing.assert_allclose(M, ref, atol=2e-6)
    assert np.abs(motion.angles(4.4, wind_at, rot=rot)[:, 1]).max() > np.radians(20)  # turned past the flutter


def test_the_leaf_rows_are_made_only_when_leaves_are_asked_for(paper):
    """A run without leaves (simulate) holds none of the leaf kernels' rows
    (about 80 bytes a leaf) or angle buffer; asking for leaves makes them,
    and a refreshed layout gives the same transforms."""
    from treesway.scene import Scene

    scene = Scene(paper, seed=1)
    for _ in range(3):
        scene.advance(1 / 30)
    assert scene.leaves._layout is None and scene.leaves._angles is None
    first = scene.leaf_matrices().copy()
    assert scene.leaves._layout is not None
    scene.leaves.refresh_layout()
    assert scene.leaves._layout is None
    scene._leaf_key = None
    np.testing.assert_array_equal(scene.leaf_matrices(), first)
    assert scene.leaves.angles(scene.time).shape == (paper.n_leaf, 3) and scene.leaves._angles is not None
