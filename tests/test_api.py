"""The Python API for the common jobs: scenes from a preset or a file, clips as
arrays, frames as arrays, one-call export, notebook videos and tables."""

import base64
import io
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import treesway
from treesway import DynamicsParams, ParameterError, WindParams
from treesway.scene import Scene

from .conftest import one_branch

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

SCENE_TOML = """
seed = 7
[wind]
name = "fresh breeze"
turbulence = 1.5
[dynamics]
method = "spring"
[[tree]]
preset = "small"
position = [0.0, 0.0, 0.0]
[[tree]]
preset = "small"
tree_seed = 2
position = [4.0, 0.0, 1.0]
yaw_deg = 40
[camera]
preset = "overview"
"""


def test_import_treesway_stays_light():
    code = ("import sys, treesway, treesway.render; treesway.render.Renderer; "
            "bad = [m for m in ('moderngl', 'moderngl_window', 'av', 'PIL', 'matplotlib', 'pygltflib', 'IPython', "
            "'nbformat') if m in sys.modules]; print(bad)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_from_preset_is_create_and_deterministic():
    a = Scene.from_preset("small", method="aero", wind=WindParams(speed=6.0), seed=3)
    b = Scene.from_preset("small", method="aero", wind=WindParams(speed=6.0), seed=3)
    c = Scene.from_preset("small", method="aero", wind=WindParams(speed=6.0), seed=4)
    for s in (a, b, c):
        for _ in range(10):
            s.advance(1 / 30)
    np.testing.assert_array_equal(a.branch_matrices(), b.branch_matrices())
    assert not np.allclose(a.branch_matrices(), c.branch_matrices())  # another seed, another wind


def test_from_preset_dynamics_fields_and_errors():
    s = Scene.from_preset("small", fix_roots=False)
    assert s.sim.params.fix_roots is False
    with pytest.raises(ParameterError, match="unknown parameter 'stiffness'"):
        Scene.from_preset("small", stiffness=3)
    with pytest.raises(ParameterError, match="method"):
        Scene.from_preset("small", method="magic")
    with pytest.raises(ParameterError, match="preset"):
        Scene.from_preset("no-such-tree")


def test_from_file_scene_file(tmp_path):
    from treesway.scene.file import build_forest, load_scene

    p = tmp_path / "two.toml"
    p.write_text(SCENE_TOML)
    scene = Scene.from_file(p)
    spec = load_scene(p)
    model = build_forest(spec)
    assert scene.model.n_tree == 2 and scene.model.n_branch == model.n_branch
    np.testing.assert_allclose(scene.model.branch_base, model.branch_base)
    assert scene.sim.method == "spring" and scene.seed == 7 and scene.camera == "overview"
    want = spec.wind_params()
    got = scene.wind.params
    assert (got.speed, got.turbulence, got.beta) == (want.speed, 1.5, want.beta)
    # arguments override the file
    other = Scene.from_file(p, method="aero", seed=1, wind=WindParams(speed=2.0))
    assert other.sim.method == "aero" and other.seed == 1 and other.wind.params.speed == 2.0


def test_from_file_tree_file_and_errors(tmp_path):
    from treesway.trees.treefile import load_tree

    scene = Scene.from_file(EXAMPLES / "y-tree.json", method="spring")
    assert scene.model.n_branch == load_tree(EXAMPLES / "y-tree.json").n_branch
    assert scene.sim.method == "spring" and scene.camera is None
    with pytest.raises(ParameterError, match="does not exist"):
        Scene.from_file(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[[tree]]\npreset = 'small'\n[wind]\nspeed = 'fast'\n")
    with pytest.raises(ParameterError, match="wind.speed"):
        Scene.from_file(bad)


def test_bake_matches_stepping_by_hand():
    a = Scene.from_preset("small", wind=WindParams(speed=7.0), seed=1)
    b = Scene.from_preset("small", wind=WindParams(speed=7.0), seed=1)
    clip = a.bake(seconds=0.5, fps=20, warmup_s=0.25, leaves=True)
    assert clip.n_frames == 11 and clip.fps == 20
    assert clip.branch_matrices.shape == (11, a.model.n_branch, 4, 4) and clip.branch_matrices.dtype == np.float32
    assert clip.leaf_matrices is not None and clip.leaf_matrices.shape == (11, a.model.n_leaf, 4, 4)
    np.testing.assert_allclose(np.diff(clip.times), 1 / 20, rtol=1e-9)
    assert clip.times[0] == pytest.approx(0.25) and a.time == pytest.approx(0.75)
    for _ in range(5):
        b.advance(1 / 20)
    for k in range(11):
        if k:
            b.advance(1 / 20)
        np.testing.assert_array_equal(clip.branch_matrices[k], b.branch_matrices())
        np.testing.assert_array_equal(clip.leaf_matrices[k], b.leaf_matrices())
        np.testing.assert_array_equal(clip.tips[k], b.state.tip)
    # a tip is its branch's base plus its length along the branch's local +Y
    m = clip.branch_matrices[-1].astype(np.float64)
    tip = m[:, :3, 3] + a.model.branch_length[:, None] * m[:, :3, 1]
    np.testing.assert_allclose(tip, clip.tips[-1], atol=1e-5)
    assert a.bake(0.1, 20).leaf_matrices is None


def test_bake_errors():
    s = Scene.from_preset("small")
    with pytest.raises(ParameterError, match="seconds"):
        s.bake(0, 30)
    with pytest.raises(ParameterError, match="fps"):
        s.bake(1, -1)
    with pytest.raises(ParameterError, match="GiB"):
        s.bake(1e7, 1000)
    assert s.time == 0.0


def _sine_clip(amplitude, freq, fps=50.0, seconds=40.0, axis=1):
    """A clip of one still tree whose terminal tips move as a sine along one axis."""
    from treesway.scene.clip import Clip

    model = treesway.preset("small")
    t = np.arange(int(seconds * fps) + 1) / fps
    tips = np.repeat(model.branch_tip[None], t.size, axis=0)
    tips[:, :, axis] += amplitude * np.sin(2 * np.pi * freq * t)[:, None]
    mats = np.zeros((t.size, model.n_branch, 4, 4), np.float32)
    return Clip(model=model, fps=fps, times=t, branch_matrices=mats, tips=tips, leaf_matrices=None,
                wind_direction=np.array([0.0, 0.0, 1.0]), settings={})


def test_clip_rms_and_spectrum_of_a_sine():
    # wind toward +Z: downwind is +Z, crosswind = up x downwind = +X, vertical +Y
    clip = _sine_clip(0.02, 2.0, axis=1)
    rms = clip.tip_rms()
    assert rms["vertical"] == pytest.approx(0.02 / np.sqrt(2), rel=1e-3)
    assert rms["downwind"] == pytest.approx(0.0, abs=1e-12) and rms["crosswind"] == pytest.approx(0.0, abs=1e-12)
    f, psd = clip.tip_spectrum(nperseg=500)
    assert psd.shape == (3, f.size) and f[-1] == pytest.approx(25.0)
    assert f[np.argmax(psd[2])] == pytest.approx(2.0, abs=f[1])
    # Parseval: the spectrum integrates to the variance
    assert np.sum(psd[2]) * f[1] == pytest.approx(0.02**2 / 2, rel=0.05)
    crossed = _sine_clip(0.01, 1.0, axis=0).tip_rms()
    assert crossed["crosswind"] == pytest.approx(0.01 / np.sqrt(2), rel=1e-3)


def test_copy_is_independent():
    a = Scene.from_preset("small", wind=WindParams(speed=6.0), seed=2)
    for _ in range(5):
        a.advance(1 / 30)
    before = a.branch_matrices().copy()
    b = a.copy(dynamics=DynamicsParams(method="spring"))
    assert b.sim.method == "spring" and b.time == a.time and b.seed == a.seed
    assert b.wind.params == a.wind.params
    for _ in range(5):
        b.advance(1 / 30)
    np.testing.assert_array_equal(a.branch_matrices(), before)
    with pytest.raises(ParameterError, match="branches"):
        a.copy(model=one_branch())


@pytest.mark.parametrize("model", ["full", "paper"])
def test_a_copy_steps_as_the_scene_itself(model):
    """A copy's first frame took a fresh wind sample at its tips of then, the
    scene the end sample of its last frame (taken at that frame's start): the
    two drifted 0.1 mm apart in 2 s of the paper tree. Now to the bit; with
    contact on, in the atmospheric wind."""
    a = Scene.from_preset("paper", wind=WindParams(speed=8.0, model="atmospheric"), model=model)
    for _ in range(10):
        a.advance(1 / 30)
    b = a.copy()
    for _ in range(20):
        a.advance(1 / 30)
        b.advance(1 / 30)
    np.testing.assert_array_equal(b.state.tip, a.state.tip)


def test_info_table():
    from treesway.trees.info import tree_info

    s = Scene.from_preset("small", fix_roots=False)
    t = treesway.info(s)
    assert isinstance(t, dict) and dict(t) == tree_info(s.model, fix_roots=False)
    assert t["trunk_fixed"] is False and treesway.info(s.model)["trunk_fixed"] is True
    html = t._repr_html_()
    assert html.count("<tr>") == len(t) and "n_branches" in html and ">31<" in html
    with pytest.raises(ParameterError, match="expected a Scene or a TreeModel"):
        treesway.info("paper")


def test_info_of_a_forest(tmp_path):
    p = tmp_path / "two.toml"
    p.write_text(SCENE_TOML)
    t = treesway.info(Scene.from_file(p))
    assert t["n_trees"] == 2 and t["species"] == {"small": 2}
    assert "small: 2" in t._repr_html_()


# ---------------------------------------------------------------------------
# GL: the renderer, inline videos
# ---------------------------------------------------------------------------


def test_renderer_frame_matches_the_tree_renderer(ctx):
    from treesway.render import Renderer
    from treesway.render.camera import camera_for, fit_aspect
    from treesway.render.gl import RenderTarget
    from treesway.render.renderer import TreeRenderer

    scene = Scene.from_preset("small", wind=WindParams(speed=6.0), seed=1)
    for _ in range(6):
        scene.advance(1 / 30)
    r = Renderer(scene, size=(160, 90), ctx=ctx)
    rgb = r.frame(camera="side")
    assert rgb.shape == (90, 160, 3) and rgb.dtype == np.uint8
    assert rgb.std() > 5  # a picture, not a blank
    # the same as the pieces by hand
    tr = TreeRenderer(ctx, scene.model, seed=scene.seed, show_arrow=False)
    target = RenderTarget(ctx, (160, 90))
    tr.update(scene)
    target.clear()
    cam = fit_aspect(camera_for(scene.model, "side"), 160 / 90)
    tr.render(cam, target)
    np.testing.assert_array_equal(rgb, target.read())
    target.release()
    # a Camera object, a name and the default
    np.testing.assert_array_equal(r.frame(camera=cam), rgb)
    assert not np.array_equal(r.frame(), rgb)  # default: front
    np.testing.assert_array_equal(r.frame(), r.frame(camera="front"))
    r.close()
    with pytest.raises(RuntimeError, match="closed"):
        r.frame()
    ctx.viewport = (0, 0, 1, 1)  # the shared context is still usable
    r.close()  # twice is fine


def test_renderer_follows_the_scene_and_owns_its_context(ctx):
    from treesway.render import Renderer

    scene = Scene.from_preset("small", wind=WindParams(speed=8.0), seed=0)
    with Renderer(scene, size=(96, 96), camera="front") as r:
        a = r.frame()
        for _ in range(15):
            scene.advance(1 / 30)
        b = r.frame()
        assert "OpenGL" in r.gl_renderer
    assert not np.array_equal(a, b)  # the tree moved
    assert r.ctx is None


def test_two_renderers_in_one_process_each_draw_their_own_picture(ctx, tmp_path):
    """A notebook's renderers: a second Renderer made (and closed), a
    `treesway render` run in the same process, and a TreeRenderer on a
    context of the caller's, each leave the first one's picture as it was
    (each context made since is current until another is; a renderer makes
    its own current while it draws)."""
    from treesway.cli import main
    from treesway.render import Renderer
    from treesway.render.camera import camera_for, fit_aspect
    from treesway.render.gl import RenderTarget
    from treesway.render.renderer import TreeRenderer

    scene = Scene.from_preset("small", wind=WindParams(speed=6.0, turbulence=2.0), seed=1)
    for _ in range(6):
        scene.advance(1 / 30)
    cam = fit_aspect(camera_for(scene.model, "side"), 160 / 90)

    def by_hand():  # on the caller's own context
        tr = TreeRenderer(ctx, scene.model, seed=scene.seed, show_arrow=False)
        target = RenderTarget(ctx, (160, 90))
        tr.update(scene)
        target.clear()
        tr.render(cam, target)
        img = target.read()
        target.release()
        return img

    hand = by_hand()
    first = Renderer(scene, size=(160, 90))
    a = first.frame(camera=cam)
    np.testing.assert_array_equal(a, hand)
    with Renderer(scene, size=(160, 90)) as second:
        np.testing.assert_array_equal(second.frame(camera=cam), a)
        np.testing.assert_array_equal(first.frame(camera=cam), a)  # while the second is open
    np.testing.assert_array_equal(first.frame(camera=cam), a)  # and after it closed
    assert main(["render", "--preset", "small", "--size", "64x48", "--quiet", "-o", str(tmp_path / "x.png")]) == 0
    np.testing.assert_array_equal(first.frame(camera=cam), a)
    np.testing.assert_array_equal(by_hand(), hand)
    first.close()


def test_renderer_checks_before_gl(ctx, monkeypatch):
    from treesway.render import Renderer

    monkeypatch.setenv("TREESWAY_GL_BACKEND", "no-such-backend")  # GL would fail if it were tried
    scene = Scene.from_preset("small")
    with pytest.raises(ParameterError, match="^camera: got .sideways."):
        Renderer(scene, camera="sideways")
    with pytest.raises(ParameterError, match="size width"):
        Renderer(scene, size=(8, 100))
    with pytest.raises(ParameterError, match="expected \\(width, height\\)"):
        Renderer(scene, size=640)


def _decode(data: bytes):
    import av

    with av.open(io.BytesIO(data)) as c:
        frames = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
    return frames


def test_show_makes_an_inline_mp4(ctx):
    scene = Scene.from_preset("small", wind=WindParams(speed=6.0))
    v = treesway.show(scene, seconds=0.5, fps=12, size=(96, 64), camera="front", warmup_s=0.25)
    assert v.n_frames == 6 and v.size == (96, 64)
    assert scene.time == pytest.approx(0.25 + 5 / 12)
    frames = _decode(v.data)
    assert len(frames) == 6 and frames[0].shape == (64, 96, 3)
    html = v._repr_html_()
    assert html.startswith("<video") and "data:video/mp4;base64," in html
    b64 = html.split("base64,", 1)[1].split('"', 1)[0]
    assert base64.b64decode(b64) == v.data and v.data[4:8] == b"ftyp"


def test_compare_puts_two_methods_side_by_side(ctx, tmp_path):
    scene = Scene.from_preset("small", wind=WindParams(speed=8.0), seed=1)
    for _ in range(30):
        scene.advance(1 / 30)
    t0 = scene.time
    v = treesway.compare(scene, "aero,spring", seconds=0.5, fps=10, size=(128, 64), camera="front", arrow=False)
    assert scene.time == t0  # the scene itself is not stepped
    last = _decode(v.data)[-1].astype(int)
    assert last.shape == (64, 128, 3)
    left, right = last[:, :64], last[:, 64:]
    assert np.abs(left - right).mean() > 0.5  # the two methods sway differently
    assert v.save(tmp_path / "cmp.mp4").read_bytes() == v.data
    for name in ("cmp.gif", "cmp.png", "cmp"):  # MP4 bytes under another name: refused, nothing written
        with pytest.raises(ParameterError, match="expected a name ending in .mp4"):
            v.save(tmp_path / name)
        assert not (tmp_path / name).exists()
    with pytest.raises(ParameterError, match="expected one of"):
        treesway.compare(scene, "aero,magic")
    v = treesway.compare(scene, "paper,full", seconds=0.2, fps=10, size=(128, 64), camera="front", arrow=False)
    assert v.n_frames == 2 and scene.time == t0
    with pytest.raises(ParameterError, match="spring"):
        treesway.compare(scene.copy(dynamics=DynamicsParams(method="spring")), "paper,full")


def test_show_checks_before_rendering(monkeypatch):
    monkeypatch.setenv("TREESWAY_GL_BACKEND", "no-such-backend")
    scene = Scene.from_preset("small")
    with pytest.raises(ParameterError, match="at least one scene"):
        treesway.show()
    with pytest.raises(ParameterError, match="seconds"):
        treesway.show(scene, seconds=0)
    with pytest.raises(ParameterError, match="^camera: got .nowhere."):
        treesway.show(scene, camera="nowhere")
    with pytest.raises(ParameterError, match="captions"):
        treesway.show(scene, captions=["a", "b"])
    assert scene.time == 0.0


# ---------------------------------------------------------------------------
# export in one call
# ---------------------------------------------------------------------------


def test_save_writes_glb_and_npz(tmp_path):
    pytest.importorskip("pygltflib")
    import pygltflib

    from treesway.export import save

    scene = Scene.from_preset("small", seed=3)
    res = save(scene, tmp_path / "sub" / "tree.glb", seconds=0.5, fps=10, warmup_s=0.5)
    assert res.path.is_file() and res.size_bytes == res.path.stat().st_size and res.stats.n_frames == 6
    doc = pygltflib.GLTF2().load(str(res.path))
    times = doc.accessors[doc.animations[0].samplers[0].input]
    assert times.count == 6 and times.max[0] == pytest.approx(0.5)
    assert scene.time == pytest.approx(1.0)
    npz = save(Scene.from_preset("small", seed=3), tmp_path / "m.npz", seconds=0.5, fps=10, warmup_s=0.5,
               leaf_angles=True)
    with np.load(npz.path) as z:
        assert z["leaf_angles_rad"].shape == (6, scene.model.n_leaf, 3) and z["tip_m"].shape[:2] == (6, 31)
    with pytest.raises(ParameterError, match="expected a file name ending in"):
        save(scene, tmp_path / "tree.fbx")
    assert scene.time == pytest.approx(1.0)  # refused before any baking


def test_renderer_refuses_shadows_given_as_text():
    """Renderer(shadows="off") once turned shadows on (bool("off") is True)."""
    from treesway.render import Renderer

    with pytest.raises(ParameterError, match="shadows: got 'off', expected True or False"):
        Renderer(Scene.from_preset("small"), shadows="off")


def test_a_renderer_show_or_compare_of_no_scene_says_so_in_one_line(ctx):
    """``Renderer(None)``, ``show(model)``, ``compare("small")`` raised
    attribute errors from inside; ``show(s, s)`` stepped the scene twice a
    frame; ``show(samples=-1)`` was taken."""
    from treesway.render import Renderer
    from treesway.trees.presets import make_tree

    model = make_tree("small")
    scene = Scene(model)
    for call, frag in ((lambda: Renderer(None), "scene: expected a Scene, got None"),
                       (lambda: Renderer(model), "got TreeModel (Scene(model) makes one)"),
                       (lambda: treesway.show(None), "show: scene: expected a Scene, got None"),
                       (lambda: treesway.show(scene, model), "show: scene 2: expected a Scene, got TreeModel"),
                       (lambda: treesway.compare("small"), "Scene.from_preset('small') makes one"),
                       (lambda: treesway.show(scene, scene), "the same scene twice"),
                       (lambda: treesway.show(scene, samples=-1), "samples: got -1")):
        with pytest.raises(ParameterError) as e:
            call()
        assert frag in str(e.value) and "\n" not in str(e.value)
    assert scene.time == 0.0
