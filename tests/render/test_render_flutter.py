"""Leaf flutter in the shader (``shaders/flutter.glsl``) against the CPU.

The renderer computes every leaf's transform on the GPU with a transform
feedback pass and draws from that buffer; these tests read that buffer back
(the same :class:`~treesway.render.flutter.LeafFlutter` pass the renderer
runs) and compare it with ``scene.leaf_matrices()`` (numba) and
``leaf_matrices_reference`` (plain numpy). Needs a headless OpenGL 3.3
context; skipped where none can be created."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("moderngl")

from treesway.leaves import leaf_matrices_reference  # noqa: E402
from treesway.scene import Scene  # noqa: E402
from treesway.wind import WindParams  # noqa: E402

TOL = 1e-4  # float32 on the GPU against float64 math on the CPU




def _advance(scene, t, dt=1 / 30):
    while scene.time < t - 1e-9:
        scene.advance(dt)


def _reference(scene, ids=None):
    st = scene.state
    ref = leaf_matrices_reference(scene.model, scene.leaf_angles(), st.rot, st.pos)
    return ref if ids is None else ref[ids]


def test_shader_flutter_matches_cpu_small(ctx):
    from treesway.render.flutter import capture_leaf_matrices

    scene = Scene.from_preset("small", wind=WindParams(speed=6.0), seed=2)
    assert scene.model.n_leaf > 20
    for t in (0.0, 0.7, 1.9, 3.0):
        _advance(scene, t)
        gpu = capture_leaf_matrices(ctx, scene)
        assert gpu.shape == (scene.model.n_leaf, 4, 4)
        assert np.abs(gpu - scene.leaf_matrices()).max() < TOL, t
        assert np.abs(gpu - _reference(scene)).max() < TOL, t
        if t > 0:  # (at t = 0 no wind has reached the tips yet: gain 0)
            assert np.abs(scene.leaf_angles()).max() > 0.01  # the leaves really are turned


def test_shader_flutter_matches_cpu_paper_subset(ctx):
    from treesway.render.flutter import capture_leaf_matrices

    scene = Scene.from_preset("paper", wind=WindParams(speed=5.0))
    ids = np.arange(0, scene.model.n_leaf, 53)  # 310 leaves all over the crown
    for t in (0.4, 1.2):
        _advance(scene, t)
        gpu = capture_leaf_matrices(ctx, scene, ids)
        assert np.abs(gpu - scene.leaf_matrices()[ids]).max() < TOL, t
        assert np.abs(gpu - _reference(scene, ids)).max() < TOL, t


def test_shader_turns_the_blades_from_the_wind_as_the_cpu(ctx):
    """A tilt (the blades turned from the wind across them) is drawn as the
    CPU computes it, and it really turns them."""
    from treesway.leaves import LeafParams
    from treesway.render.flutter import capture_leaf_matrices
    from treesway.wind import named_wind

    scene = Scene.from_preset("small", wind=named_wind("strong breeze"), seed=2, leaves=LeafParams(tilt_deg=60))
    flat = Scene.from_preset("small", wind=named_wind("strong breeze"), seed=2, leaves=LeafParams(tilt_deg=0))
    for t in (0.7, 1.9):
        _advance(scene, t)
        _advance(flat, t)
        gpu = capture_leaf_matrices(ctx, scene)
        assert np.abs(gpu - scene.leaf_matrices()).max() < TOL, t
        assert np.abs(gpu - _reference(scene)).max() < TOL, t
        assert np.abs(scene.leaf_angles()[:, 1] - flat.leaf_angles()[:, 1]).max() > 0.1


def test_phase_stays_precise_late_in_a_long_run(ctx):
    """At t = 12,345.6 s the table position t * rate + offset is ~1.2e5
    samples, beyond what float32 holds to a fraction of a sample; the phase is
    reduced on the CPU in float64 first, so the GPU still matches."""
    from treesway.render.flutter import capture_leaf_matrices

    base = Scene.from_preset("small", wind=WindParams(speed=7.0), seed=1)
    _advance(base, 0.5)
    st = base.state
    for t in (12_345.6, 98_765.4321):
        late = SimpleNamespace(model=base.model, leaves=base.leaves, time=t,
                               state=SimpleNamespace(rot=st.rot, pos=st.pos, wind_at=st.wind_at),
                               branch_matrices=base.branch_matrices)
        cpu = base.leaves.matrices(t, st.rot, st.pos, st.wind_at)
        assert np.abs(capture_leaf_matrices(ctx, late) - cpu).max() < TOL, t


def test_the_check_can_fail(ctx):
    """The tolerance is far below what a wrong rotation order, a swapped
    channel, a missing spiral term or a frame's delay would give."""
    from treesway.render.flutter import capture_leaf_matrices

    scene = Scene.from_preset("small", wind=WindParams(speed=6.0), seed=2)
    _advance(scene, 1.0)
    gpu = capture_leaf_matrices(ctx, scene)
    m, st = scene.model, scene.state
    ang = scene.leaf_angles()

    def rz_rx_ry(a):  # the three rotations in the opposite order
        out = np.zeros((m.n_leaf, 4, 4))
        for li in range(m.n_leaf):
            cx, sx = np.cos(a[li, 0]), np.sin(a[li, 0])
            cy, sy = np.cos(a[li, 1]), np.sin(a[li, 1])
            cr, sr = np.cos(a[li, 2]), np.sin(a[li, 2])
            ry = np.array([[cx, 0, sx], [0, 1, 0], [-sx, 0, cx]])
            rx = np.array([[1, 0, 0], [0, cy, -sy], [0, sy, cy]])
            rz = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]])
            b = m.leaf_branch[li]
            out[li, :3, :3] = st.rot[b] @ m.leaf_rot[li] @ rz @ rx @ ry
            out[li, :3, 3] = st.pos[b] + st.rot[b] @ m.leaf_offset[li]
            out[li, 3, 3] = 1
        return out

    no_spiral = ang.copy()
    no_spiral[:, 2] -= scene.leaves.params.spiral * ang[:, 0]
    wrong = {
        "rotation order": rz_rx_ry(ang),
        "X and Y channels swapped": leaf_matrices_reference(m, ang[:, [1, 0, 2]], st.rot, st.pos),
        "no spiral term": leaf_matrices_reference(m, no_spiral, st.rot, st.pos),
    }
    for what, ref in wrong.items():
        assert np.abs(gpu - ref).max() > 50 * TOL, what
    scene.advance(1 / 30)
    assert np.abs(gpu - scene.leaf_matrices()).max() > 10 * TOL, "one frame later"


def test_renderer_draws_the_checked_matrices(ctx):
    """The buffer the leaf draw reads is the CPU's leaf transforms."""
    from treesway.render.camera import camera_for
    from treesway.render.gl import RenderTarget
    from treesway.render.renderer import TreeRenderer

    scene = Scene.from_preset("small", wind=WindParams(speed=6.0), seed=4)
    r = TreeRenderer(ctx, scene.model)
    target = RenderTarget(ctx, (64, 48))
    cam = camera_for(scene.model, "front")
    for t in (0.5, 1.5):
        _advance(scene, t)
        r.update(scene)
        assert r.leaf_path == "gpu"
        target.clear()
        r.render(cam, target)
        assert r.flutter is not None
        rows = np.frombuffer(r.flutter.matrices.read(), np.float32).reshape(-1, 3, 4)
        assert np.abs(rows - scene.leaf_matrices()[:, :3, :]).max() < TOL, t
    target.release()


def _picture(ctx, cpu_leaves, preset="small", t=1.3, size=(320, 240)):
    from treesway.render.camera import camera_for
    from treesway.render.gl import RenderTarget
    from treesway.render.renderer import TreeRenderer

    scene = Scene.from_preset(preset, wind=WindParams(speed=6.0), seed=3)
    _advance(scene, t)
    r = TreeRenderer(ctx, scene.model, cpu_leaves=cpu_leaves)
    target = RenderTarget(ctx, size)
    r.update(scene)
    assert r.leaf_path == ("cpu" if cpu_leaves else "gpu")
    target.clear()
    r.render(camera_for(scene.model, "close" if preset == "small" else "front"), target)
    img = target.read()
    target.release()
    return img


def test_gpu_and_cpu_leaves_draw_the_same_picture(ctx):
    gpu = _picture(ctx, cpu_leaves=False).astype(int)
    cpu = _picture(ctx, cpu_leaves=True).astype(int)
    diff = np.abs(gpu - cpu).sum(axis=2)
    assert (diff > 30).mean() < 1e-3, f"{(diff > 30).mean():.2%} of the pixels differ"
    # and the leaves move: the same view a little later differs
    later = _picture(ctx, cpu_leaves=False, t=1.8).astype(int)
    assert (np.abs(later - gpu).sum(axis=2) > 30).mean() > 0.002


def test_cpu_leaves_option(tmp_path, ctx):
    from PIL import Image

    from treesway.cli import main

    outs = {}
    for flag in ((), ("--cpu-leaves",)):
        out = tmp_path / f"x{len(flag)}.png"
        assert main(["render", "--preset", "small", "--size", "160x120", "--warmup", "1", "--quiet",
                     *flag, "-o", str(out)]) == 0
        outs[flag] = np.asarray(Image.open(out)).astype(int)
    a, b = outs.values()
    assert (np.abs(a - b).sum(axis=2) > 30).mean() < 1e-3


def test_leaf_tilt_flag_reaches_the_drawn_leaves(tmp_path, ctx, monkeypatch):
    """``render --leaf-tilt`` draws the blades turned (the scenes it builds
    carry the LeafParams), and a picture with it differs from one without."""
    from PIL import Image

    from treesway.cli.main import main
    from treesway.render import headless

    built = []
    real = headless.render_scenes

    def spy(out, scenes, settings=None, ctx=None):
        built.extend(s.leaves.tilt for s in scenes)
        return real(out, scenes, settings, ctx=ctx)

    monkeypatch.setattr(headless, "render_scenes", spy)
    pics = []
    for flags in ((), ("--leaf-tilt", "60")):
        out = tmp_path / f"t{len(pics)}.png"
        assert main(["render", "--preset", "small", "--wind", "strong-breeze", "--size", "160x96", "--warmup", "1",
                     "--camera", "close", "--quiet", *flags, "-o", str(out)]) == 0
        pics.append(np.asarray(Image.open(out).convert("RGB"), np.float64))
    assert built == [0.0, pytest.approx(np.radians(60))]
    assert np.abs(pics[0] - pics[1]).mean() > 0.5
