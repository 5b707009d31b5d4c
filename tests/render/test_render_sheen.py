"""The wind sheen (treesway.render.sheen): the per-branch values against
their formula, the foliage lighter where the wind is faster, calm and a
uniform wind bit for bit the picture without it, and the switch.

Small forests of the ``small`` preset at small sizes, the wind set by hand
on the state where a test needs a wind that differs across the stand. The
GL tests need an OpenGL 3.3 context without a display; skipped where none
can be made."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("moderngl")

from treesway.cli import main  # noqa: E402
from treesway.render.sheen import (  # noqa: E402
    HEIGHT_BINS,
    MIN_PER_BIN,
    SHEEN_LOW_SPEED,
    SHEEN_MAX,
    SHEEN_SPAN,
    SheenReference,
)
from treesway.scene import Scene  # noqa: E402
from treesway.scene.file import build_forest, forest_spec  # noqa: E402
from treesway.wind import WindParams  # noqa: E402

W, H = 240, 160


def _forest(n=3, seed=0):
    return build_forest(forest_spec(n, "small", spacing=2.5, seed=seed))


def _camera(model):
    """Looking at the small stand from its front (+Z), its trees filling the frame."""
    from treesway.render.camera import Camera

    c = model.tree_position.mean(0)
    return Camera(0.0, 12.0, 9.0, (float(c[0]), 1.9, float(c[2])))


def _frames(ctx, scene, camera, **kw):
    """The scene drawn with the sheen on and off (same state), int RGB, and the sheen's renderer."""
    from treesway.render.gl import RenderTarget
    from treesway.render.renderer import TreeRenderer

    out = []
    t = RenderTarget(ctx, (W, H))
    for sheen in (True, False):
        r = TreeRenderer(ctx, scene.model, show_arrow=False, wind_sheen=sheen, **kw)
        r.update(scene)
        t.clear()
        r.render(camera, t)
        out.append(t.read().astype(int))
        if sheen:
            lit = r
    t.release()
    return out[0], out[1], lit


def _reference_sheen(model, wind_at):
    """The sheen branch by branch: the terminal branches in HEIGHT_BINS bands of
    rest tip height (equal counts, fewer bands for a small model), each band's
    mean speed at its mean height, the reference interpolated between them."""
    term = np.flatnonzero(model.branch_n_children == 0)
    height = model.branch_tip[term, 1]
    speed = np.array([np.sqrt(sum(float(c) ** 2 for c in wind_at[b])) for b in term])
    n_band = max(1, min(HEIGHT_BINS, len(term) // MIN_PER_BIN))
    order = np.argsort(height, kind="stable")
    band = np.empty(len(term), int)
    for rank, i in enumerate(order):
        band[i] = rank * n_band // len(term)
    mean_h = np.array([height[band == k].mean() for k in range(n_band)])
    mean_s = np.array([speed[band == k].mean() for k in range(n_band)])
    out = np.zeros(model.n_branch)
    for i, b in enumerate(term):
        ref = mean_s[0] if n_band == 1 else np.interp(height[i], mean_h, mean_s)
        if ref > 0 and speed[i] > ref:
            out[b] = min((speed[i] - ref) / (SHEEN_SPAN * max(ref, SHEEN_LOW_SPEED)), 1.0) * SHEEN_MAX
    return out


# ---------------------------------------------------------------------------
# the values


@pytest.mark.parametrize("name", ["small", "paper"])
@pytest.mark.parametrize("speed", [5.0, 1.5])
def test_sheen_values_are_the_formula(name, speed):
    """One band for a small tree (the stand's mean), several for the paper
    tree's 546 terminal branches; from a wind that differs branch by branch,
    a fresh one and one below SHEEN_LOW_SPEED."""
    from treesway import preset

    model = preset(name)
    rng = np.random.default_rng(3)
    wind_at = rng.normal([speed, 0.0, 0.1 * speed], [0.4 * speed, 0.2 * speed, 0.1 * speed], (model.n_branch, 3))
    ref = SheenReference(model)
    assert ref.n_band == (1 if name == "small" else 2)
    got = ref.sheen(wind_at)
    want = _reference_sheen(model, wind_at)
    assert got.dtype == np.float32 and got.shape == (model.n_branch,)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-6)
    assert 0.2 < (got[model.terminal] > 0).mean() < 0.8
    if speed > SHEEN_LOW_SPEED:
        assert got.max() == pytest.approx(SHEEN_MAX)
    assert (got[model.branch_n_children > 0] == 0).all()


def test_sheen_is_zero_in_calm_and_a_uniform_wind():
    from treesway import preset

    model = preset("paper")
    ref = SheenReference(model)
    assert (ref.sheen(None) == 0).all()
    assert (ref.sheen(np.zeros((model.n_branch, 3))) == 0).all()
    for w in ((4.0, 0.0, 1.0), (0.1, 0.3, 0.7), (13.7, -2.1, 0.3)):
        assert (ref.sheen(np.tile(w, (model.n_branch, 1))) == 0).all(), w


def test_renderer_uploads_the_sheen_of_the_state(ctx):
    """What the shaders read (the texture, read back) is the formula of the
    state's wind_at; with the sheen off, zeros."""
    scene = Scene(_forest(3), WindParams(speed=6.0, turbulence=1.5))
    scene.advance(0.2)
    on, off, r = _frames(ctx, scene, _camera(scene.model), lod_distance=None, shadows=False)
    tex = np.frombuffer(r.sheen_tex.texture.read(), np.float32)[: scene.model.n_branch]
    np.testing.assert_allclose(tex, _reference_sheen(scene.model, scene.state.wind_at), atol=1e-6)
    assert (tex > 0).any()


# ---------------------------------------------------------------------------
# the picture


@pytest.mark.parametrize("kw", [dict(lod_distance=None), dict(lod_distance=None, cpu_leaves=True),
                                dict(lod_distance=1.0)], ids=["leaves", "cpu-leaves", "cards"])
def test_calm_and_uniform_wind_frames_are_bit_identical(ctx, kw):
    """No wind, and a wind the same at every branch: the sheen is 0 and the
    frame is the one without it (whose shaders have none of its code), to
    the bit (the sheen's shaders skip the mix)."""
    scene = Scene(_forest(3), WindParams(speed=0.0, turbulence=0.0))
    scene.advance(0.1)
    cam = _camera(scene.model)
    for w in ((0.0, 0.0, 0.0), (5.0, 0.0, 1.0)):
        scene.state.wind_at[:] = w
        on, off, r = _frames(ctx, scene, cam, **kw)
        assert (r.sheen == 0).all()
        assert np.array_equal(on, off), w


@pytest.mark.parametrize("kw", [dict(lod_distance=None), dict(lod_distance=None, cpu_leaves=True),
                                dict(lod_distance=1.0)], ids=["leaves", "cpu-leaves", "cards"])
def test_the_gusty_part_of_the_stand_is_lighter(ctx, kw):
    """One tree in a faster wind than the two others: its foliage lightens
    (toward the paler, greyer underside), the others' pixels do not change."""
    from treesway.render.lod import tree_bounds

    scene = Scene(_forest(3), WindParams(speed=0.0, turbulence=0.0))
    scene.advance(0.1)
    m = scene.model
    gusty = int(np.argmax(m.tree_position[:, 0]))  # the tree on the right
    scene.state.wind_at[:] = (4.0, 0.0, 0.0)
    scene.state.wind_at[m.branch_tree == gusty] = (7.0, 0.0, 0.0)
    cam = _camera(scene.model)
    on, off, r = _frames(ctx, scene, cam, shadows=False, **kw)
    assert (r.sheen[m.branch_tree != gusty] == 0).all() and (r.sheen[m.branch_tree == gusty] > 0).any()
    changed = (on != off).any(2)
    assert changed.mean() > 0.001
    # the changed pixels are the gusty tree's: right of the others on the screen
    q = np.c_[tree_bounds(m).crown_centre, np.ones(m.n_tree)] @ cam.view_proj(W / H).T
    x = (q[:, 0] / q[:, 3] + 1) / 2 * W
    between = 0.5 * (x[gusty] + np.max(np.delete(x, gusty)))
    cols = np.flatnonzero(changed.any(0))
    assert cols.min() > between - 3
    lum = np.array([0.2126, 0.7152, 0.0722])
    gain = ((on - off) @ lum)[changed]
    assert gain.mean() > 3.0 and (gain > 0).mean() > 0.95
    # paler and greyer: the green channel's lead over red and blue shrinks relative to the brightness
    sat = lambda img: (img.max(2) - img.min(2)) / np.maximum(img.max(2), 1)  # noqa: E731
    assert sat(on)[changed].mean() < sat(off)[changed].mean()


# ---------------------------------------------------------------------------
# the switch


def test_wind_sheen_switch(tmp_path, ctx):
    """--wind-sheen on (the default) against off: another picture in a
    turbulent wind, the same one without wind."""
    from PIL import Image

    def still(flag, *wind):
        out = tmp_path / f"{flag}{len(wind)}.png"
        args = ["render", "--forest", "3", "--preset", "small", "--size", "160x96", "--warmup", "0.3", "--quiet",
                "--camera", "0,15,26", "--no-lod", *wind, "-o", str(out)]
        assert main([*args, "--wind-sheen", flag] if flag else args) == 0
        return np.asarray(Image.open(out)).astype(int)

    windy = ("--wind-speed", "6", "--turbulence", "2")
    calm = ("--wind-speed", "0", "--turbulence", "0")
    assert not np.array_equal(still("", *windy), still("off", *windy))
    assert np.array_equal(still("on", *windy), still("", *windy))
    assert np.array_equal(still("on", *calm), still("off", *calm))


@pytest.mark.parametrize("kw", [dict(lod_distance=None), dict(lod_distance=1.0)], ids=["leaves", "cards"])
def test_a_hidden_sheen_gives_the_frame_without_it_and_shows_again(ctx, kw):
    """``sheen_shown`` (the viewer's W key) off: the frame of a renderer made
    without the sheen, to the bit; on again: the sheen's frame."""
    from treesway.render.gl import RenderTarget
    from treesway.render.renderer import TreeRenderer

    scene = Scene(_forest(3), WindParams(speed=6.0, turbulence=2.0))
    scene.advance(0.3)
    cam = _camera(scene.model)
    on, off, _ = _frames(ctx, scene, cam, shadows=False, **kw)
    assert not np.array_equal(on, off)  # a gusty wind: the sheen shows
    t = RenderTarget(ctx, (W, H))
    r = TreeRenderer(ctx, scene.model, show_arrow=False, wind_sheen=True, shadows=False, **kw)
    assert r.sheen_shown

    def frame():
        r.update(scene)
        t.clear()
        r.render(cam, t)
        return t.read().astype(int)

    r.sheen_shown = False
    hidden = frame()
    assert (r.sheen == 0).all()
    r.sheen_shown = True
    shown = frame()
    t.release()
    assert np.array_equal(hidden, off)
    assert np.array_equal(shown, on)
    assert not TreeRenderer(ctx, scene.model, show_arrow=False, wind_sheen=False, **kw).sheen_shown


@pytest.mark.parametrize("command", ["render", "view"])
def test_wind_sheen_bad_value_is_one_line(tmp_path, capsys, command):
    argv = [command, "--preset", "small", "--wind-sheen", "maybe"]
    if command == "render":
        argv += ["--quiet", "-o", str(tmp_path / "x.png")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"treesway {command}: error: --wind-sheen: got 'maybe', expected one of on, off"
    assert list(tmp_path.iterdir()) == []


def test_renderer_api_takes_wind_sheen(ctx):
    from treesway.render import Renderer
    from treesway.validate import ParameterError

    scene = Scene(_forest(3))
    with pytest.raises(ParameterError, match="wind_sheen: got 'no', expected True or False"):
        Renderer(scene, wind_sheen="no", ctx=ctx)
    with Renderer(scene, size=(96, 64), wind_sheen=False, ctx=ctx) as r:
        assert r.frame().shape == (64, 96, 3)
        assert r._tree.sheen_reference is None
