"""Offscreen rendering, video output and bad input of ``treesway render``.

Needs an OpenGL 3.3 context without a display (EGL; Mesa's software renderer
is enough); skipped with a reason where none can be created."""

from __future__ import annotations

import os
import sys

import numpy as np
import pytest

pytest.importorskip("moderngl")

from treesway.cli import main  # noqa: E402
from treesway.scene import Scene  # noqa: E402
from treesway.wind import WindParams  # noqa: E402

W, H = 320, 240




def _frames(ctx, preset="small", seed=0, times=(1.0,), size=(W, H), method="aero"):
    from treesway.render.camera import camera_for
    from treesway.render.gl import RenderTarget
    from treesway.render.renderer import TreeRenderer

    scene = Scene.from_preset(preset, method=method, wind=WindParams(speed=6.0), seed=seed)
    r = TreeRenderer(ctx, scene.model)
    target = RenderTarget(ctx, size)
    cam = camera_for(scene.model, "front")
    out = []
    dt = 1 / 30
    for t in times:
        while scene.time < t - 1e-9:
            scene.advance(dt)
        r.update(scene)
        target.clear()
        r.render(cam, target)
        out.append(target.read())
    target.release()
    return out


def _masks(img):
    f = img.astype(np.float64)
    r, g, b = f[..., 0], f[..., 1], f[..., 2]
    sky = (b > r + 25) & (b > g) & (b > 140)
    leaf = (g > r + 8) & (g > b + 8)
    return sky, leaf


def test_offscreen_frame_is_plausible(ctx):
    (img,) = _frames(ctx, "paper", times=(0.5,))
    assert img.shape == (H, W, 3) and img.dtype == np.uint8
    sky, green = _masks(img)
    # sky fills the top rows (apart from the crown), blue-ish
    top = img[: H // 8].reshape(-1, 3).astype(float)
    assert sky[: H // 8].mean() > 0.5, "top of the frame should be sky"
    assert top[:, 2].mean() > top[:, 0].mean() + 20
    # the tree: compare against the same view with no tree drawn (sky + ground only)
    from treesway.render.camera import camera_for
    from treesway.render.gl import RenderTarget
    from treesway.render.renderer import TreeRenderer

    scene = Scene.from_preset("paper", wind=WindParams(speed=6.0))
    r = TreeRenderer(ctx, scene.model, show_arrow=False)
    r.show_bark = False
    r.show_leaves = False
    t = RenderTarget(ctx, (W, H))
    r.update(scene)
    t.clear()
    r.render(camera_for(scene.model, "front"), t)
    empty = t.read()
    silhouette = np.abs(img.astype(int) - empty.astype(int)).sum(axis=2) > 40
    share = silhouette.mean()
    assert 0.05 < share < 0.6, f"tree covers {share:.1%} of the frame"
    # leaves are green-ish: most of the crown pixels above the horizon line
    crown = silhouette[: H // 2]
    assert green[: H // 2][crown].mean() > 0.6


def test_tree_moves_and_same_seed_is_identical(ctx):
    a0, a1 = _frames(ctx, "small", seed=3, times=(1.0, 2.0))
    b0, b1 = _frames(ctx, "small", seed=3, times=(1.0, 2.0))
    assert np.array_equal(a0, b0) and np.array_equal(a1, b1)
    diff = np.abs(a0.astype(int) - a1.astype(int)).sum(axis=2) > 30
    assert diff.mean() > 0.002, "two frames a second apart should differ"


def test_msaa_target(ctx):
    from treesway.render.gl import RenderTarget

    t = RenderTarget(ctx, (64, 48), samples=4)
    t.clear()
    assert t.read().shape == (48, 64, 3)
    t.release()


def test_mp4_and_gif_have_frame_count_and_size(tmp_path, ctx):
    import av
    from PIL import Image

    mp4 = tmp_path / "v.mp4"
    assert main(["render", "--preset", "small", "--seconds", "0.5", "--fps", "20", "--size", "160x96",
                 "--warmup", "0", "--quiet", "-o", str(mp4)]) == 0
    with av.open(str(mp4)) as c:
        s = c.streams.video[0]
        frames = list(c.decode(s))
        assert len(frames) == 10
        assert (frames[0].width, frames[0].height) == (160, 96)
        assert s.codec_context.name == "h264"
    gif = tmp_path / "v.gif"
    assert main(["render", "--preset", "small-leafless", "--seconds", "0.4", "--fps", "10", "--size", "100x80",
                 "--quiet", "-o", str(gif)]) == 0
    with Image.open(gif) as im:
        assert im.size == (100, 80)
        assert im.n_frames == 4
    folder = tmp_path / "frames"
    assert main(["render", "--preset", "small", "--seconds", "0.2", "--fps", "10", "--size", "64x48",
                 "--quiet", "-o", str(folder)]) == 0
    assert sorted(p.name for p in folder.iterdir()) == [".treesway-frames", "frame_00000.png", "frame_00001.png"]
    assert not [p for p in tmp_path.iterdir() if ".partial" in p.name]


def test_compare_side_by_side(tmp_path, ctx, capsys):
    from PIL import Image

    out = tmp_path / "cmp.png"
    assert main(["render", "--preset", "small", "--compare", "aero,spring", "--size", "320x160", "--quiet",
                 "-o", str(out)]) == 0
    assert "side by side: aero | spring" in capsys.readouterr().out  # the summary names what it compared
    img = np.asarray(Image.open(out))
    assert img.shape == (160, 320, 3)
    left, right = img[:, :160].astype(int), img[:, 160:].astype(int)
    assert np.abs(left - right).sum(axis=2).mean() > 0.5  # different motion (and captions)
    out2 = tmp_path / "cmp2.png"
    assert main(["render", "--preset", "small", "--compare", "leafy,leafless", "--size", "320x160", "--quiet",
                 "-o", str(out2)]) == 0
    img = np.asarray(Image.open(out2)).astype(int)
    _, gl = _masks(img[:, :160])
    _, gr = _masks(img[:, 160:])
    assert gl[:60].sum() > gr[:60].sum() + 40  # the leafless half has no leaves (above the horizon)


def test_compare_paper_and_full(tmp_path, ctx, capsys):
    """issue 19: the aero method's two models side by side, same wind and
    seed, each labelled, each with its own trunk default (paper held, full
    swaying) unless the trunk is chosen for both."""
    from PIL import Image

    from treesway import DynamicsParams, WindParams, preset
    from treesway.render.headless import build_scenes

    out = tmp_path / "models.png"
    assert main(["render", "--preset", "small", "--compare", "paper,full", "--size", "320x160", "--quiet",
                 "-o", str(out)]) == 0
    assert "side by side: paper | full" in capsys.readouterr().out
    assert np.asarray(Image.open(out)).shape == (160, 320, 3)
    small = preset("small")
    dyn = DynamicsParams(collisions=False).validated()  # what the command line gives without flags
    scenes, captions = build_scenes(small, WindParams(speed=6.0), dyn, 2, "paper,full")
    assert captions == ["paper model (trunk held)", "full model (trunk sways)"]
    assert [(s.sim.params.model, s.sim.params.fix_roots) for s in scenes] == [("paper", True), ("full", False)]
    assert all(s.seed == 2 and s.wind.params == scenes[0].wind.params for s in scenes)
    for s in scenes:
        for _ in range(15):
            s.advance(1 / 30)
    assert np.linalg.norm(scenes[0].state.u[0]) == 0 < np.linalg.norm(scenes[1].state.u[0])
    assert np.abs(scenes[0].state.tip - scenes[1].state.tip).max() > 1e-3  # they move differently
    held = DynamicsParams(fix_roots=True).validated()  # --hold-trunk: both held
    scenes, captions = build_scenes(small, WindParams(), held, 0, "full,paper")
    assert [(s.sim.params.model, s.sim.params.fix_roots) for s in scenes] == [("full", True), ("paper", True)]
    assert captions == ["full model (trunk held)", "paper model (trunk held)"]


@pytest.mark.parametrize("argv, needle", [
    (["--compare", "paper,full", "--method", "spring"], "--compare"),
    (["--size", "0x0"], "--size"),
    (["--size", "abc"], "--size"),
    (["-o", "OUT/x.avi"], "unknown output type"),
    (["--compare", "aero,leafy"], "--compare"),
    (["--compare", "paper,full", "--model", "full"], "--model: got 'full' with --compare paper,full"),
    (["--compare", "aero,spring", "--method", "spring"], "--method: got 'spring' with --compare aero,spring"),
    (["--camera", "sideways"], "--camera"),
    (["--camera", "0,-20,15"], "--camera: got '0,-20,15': the eye would be"),  # (a plain green frame before)
    (["--fps", "0"], "--fps"),
])
def test_bad_input_is_one_line(tmp_path, capsys, argv, needle):
    argv = [a.replace("OUT", str(tmp_path)) for a in argv]
    if "-o" not in argv:
        argv += ["-o", str(tmp_path / "x.mp4")]
    assert main(["render", "--preset", "small", "--quiet", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err and err.startswith("treesway render: error:")
    assert list(tmp_path.iterdir()) == []


def test_unwritable_output(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        import os

        if os.access(ro, os.W_OK):
            pytest.skip("running as a user who can write anywhere")
        assert main(["render", "--preset", "small", "--quiet", "-o", str(ro / "x.mp4")]) == 2
        err = capsys.readouterr().err.strip()
        assert f"cannot create a file in {str(ro)!r}" in err and len(err.splitlines()) == 1
    finally:
        ro.chmod(0o700)


@pytest.mark.skipif(not sys.platform.startswith("linux") or not os.path.isdir("/proc/self"),
                    reason="needs Linux /proc")
@pytest.mark.parametrize("out", ["/proc/x.mp4", "/proc/frames"])
def test_unwritable_output_even_for_root(capsys, out):
    """Root passes os.access on /proc but cannot create files there: the check
    must use a real file, and fail before any GL or simulation work."""
    assert main(["render", "--preset", "small", "--quiet", "-o", out]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("treesway render: error: -o: cannot create a file in '/proc' (")
    assert len(err.splitlines()) == 1


@pytest.mark.parametrize("argv, line", [
    (["--fps", "-1"], "--fps: got -1, expected a number >= 1 (frames/s)"),
    (["--seconds", "0"], "--seconds: got 0, expected a number > 0 (s)"),
    (["--warmup", "-2.5"], "--warmup: got -2.5, expected a number >= 0 (s)"),
    (["--fps", "fast"], "--fps: got 'fast', expected a number (frames/s)"),
])
def test_numbers_in_errors_read_as_typed(tmp_path, capsys, argv, line):
    assert main(["render", "--preset", "small", "--quiet", *argv, "-o", str(tmp_path / "x.mp4")]) == 2
    assert capsys.readouterr().err.strip() == f"treesway render: error: {line}"
    assert list(tmp_path.iterdir()) == []


def test_missing_folders_are_created_and_frames_folder_has_the_usual_mode(tmp_path, capsys, ctx):
    mask = os.umask(0o022)
    try:
        folder = tmp_path / "a" / "b" / "frames"
        assert main(["render", "--preset", "small", "--seconds", "0.1", "--fps", "10", "--size", "32x32",
                     "--warmup", "0", "--quiet", "-o", str(folder)]) == 0
    finally:
        os.umask(mask)
    assert (folder.stat().st_mode & 0o777) == 0o755
    assert sorted(p.name for p in folder.iterdir()) == [".treesway-frames", "frame_00000.png"]  # + the marker
    assert sorted(p.name for p in folder.parent.iterdir()) == ["frames"]
    assert "1 frame," in capsys.readouterr().out  # singular



@pytest.mark.parametrize("name", ["t.gif/", "t.png/", "t.mp4/"])
def test_a_folder_named_like_a_file_is_refused_and_the_file_kept(tmp_path, capsys, name):
    """``-o t.gif/`` asks for a folder: the slash was lost on the way and an
    existing t.gif was replaced by the render."""
    old = tmp_path / name.rstrip("/")
    old.write_bytes(b"mine")
    assert main(["render", "--preset", "small", "--seconds", "0.1", "--fps", "10", "--size", "32x32",
                 "--quiet", "-o", str(tmp_path) + "/" + name]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("treesway render: error: -o: got ") and "a folder name with the extension" in err, err
    assert old.read_bytes() == b"mine" and sorted(p.name for p in tmp_path.iterdir()) == [old.name]

def test_no_progress_bar_when_stderr_is_not_a_terminal(tmp_path, capsys, ctx):
    out = tmp_path / "still.png"
    assert main(["render", "--preset", "small", "--size", "32x32", "--warmup", "0", "-o", str(out)]) == 0
    cap = capsys.readouterr()
    assert cap.err == ""
    assert cap.out.startswith(f"wrote {out}: 1 frame, 32x32")
    assert (out.stat().st_mode & 0o777) == 0o666 & ~_umask()


def test_a_still_says_when_seconds_does_not_apply(tmp_path, capsys, ctx):
    """``render -o x.png --seconds 5`` wrote the same still as ``--seconds
    0.2`` without a word: it says the still is the picture after --warmup
    (whose steps --fps sets: that one applies)."""
    out = tmp_path / "still.png"
    assert main(["render", "--preset", "small", "--size", "32x32", "--warmup", "0", "--seconds", "5",
                 "-o", str(out)]) == 0
    err = capsys.readouterr().err.strip()
    assert err == ("treesway render: note: a .png is one still, the picture after --warmup (0 s, in steps of "
                   "1/--fps): --seconds applies to videos and frame folders only"), err
    assert main(["render", "--preset", "small", "--size", "32x32", "--warmup", "0", "--fps", "10", "-o",
                 str(out)]) == 0
    assert capsys.readouterr().err == ""  # (--fps alone: no note)
    assert main(["render", "--preset", "nope", "--seconds", "5", "-o", str(out)]) == 2
    assert "note" not in capsys.readouterr().err  # a refusal is its one line


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_missing_gl_is_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("TREESWAY_GL_BACKEND", "no-such-backend")
    assert main(["render", "--preset", "small", "--quiet", "-o", str(tmp_path / "x.mp4")]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "OpenGL" in err
    assert list(tmp_path.iterdir()) == []


def test_import_treesway_does_not_load_gl():
    import subprocess
    import sys

    code = ("import sys, treesway, treesway.cli, treesway.cli.render, treesway.cli.view; treesway.cli.build_parser(); "
            "print(any(m.split('.')[0] in ('moderngl', 'moderngl_window', 'av', 'PIL') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_samples_the_driver_cannot_take_are_one_line_before_any_work(tmp_path, capsys):
    """--samples 3 reached the GL driver as a framebuffer it refuses (a
    traceback); a count over the context's maximum likewise. Both are one line
    now, nothing written; view checks the count before it opens a window."""
    from treesway.cli import main
    from treesway.render.context import create_headless_context

    ctx = create_headless_context()
    most = int(ctx.max_samples)
    ctx.release()
    out = tmp_path / "t.mp4"
    assert main(["render", "--preset", "small", "--samples", "3", "--seconds", "0.1", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--samples: got 3, expected 0 (off) or a power of two" in err
    if most < 16:
        assert main(["render", "--preset", "small", "--samples", "16", "--seconds", "0.1", "-o", str(out)]) == 2
        err = capsys.readouterr().err
        assert f"expected at most {most}, the most this OpenGL context supports" in err
    assert not out.exists() and not list(tmp_path.iterdir())
    assert main(["view", "--preset", "small", "--samples", "3"]) == 2
    assert "--samples: got 3" in capsys.readouterr().err


def test_overlay_text_wider_than_the_frame_wraps_at_spaces(ctx):
    """The viewer's help in a 480-pixel window ended 'R rese': a line wider
    than the frame now wraps at its spaces, the box within the frame."""
    from treesway.render.overlay import Overlay
    from treesway.render.viewer import HELP

    ov = Overlay(ctx)
    _, w0, h0 = ov._texture(HELP)
    _, w, h = ov._fitted(HELP, 320)
    assert w0 > 320 and w <= 312 and h > h0
    assert ov._fitted(HELP, 4000)[1:] == (w0, h0)  # room enough: as written
    _, w, h = ov._fitted("short", 320)
    assert w < 200


@pytest.mark.parametrize("camera", ["close", "front", "0,10,4", "180,30,2", "0,10,0.5"])
def test_the_wind_arrow_stays_a_small_mark_in_the_corner(ctx, camera):
    """A camera in or near the crown saw the arrow as a band across the top
    third of the frame (sized for a 10 m tree at 0.5 m): the arrow's ends
    stay in the upper right and within a fifth of the frame's width."""
    from treesway.render.camera import camera_for, fit_aspect
    from treesway.render.renderer import TreeRenderer

    scene = Scene.from_preset("paper")
    r = TreeRenderer(ctx, scene.model)
    r.update(scene)
    cam = fit_aspect(camera_for(scene.model, camera), 16 / 9)
    m = r.arrow_matrix(cam, 16 / 9)
    vp = cam.view_proj(16 / 9)
    ends = []
    for x in (0.0, 1.0):  # the arrow mesh runs along its local x from 0 to 1
        p = vp @ (m @ np.array([x, 0.0, 0.0, 1.0]))
        ends.append(p[:2] / p[3])
    (x0, y0), (x1, y1) = ends
    assert min(x0, x1) > 0.2 and max(y0, y1) > 0.4, ends  # the upper right
    assert abs(x1 - x0) < 0.4, ends  # at most a fifth of the width (NDC spans 2)


def test_a_gif_keeps_the_wind_arrow_orange(tmp_path, ctx, capsys):
    """One palette fitted to the first frame's area had no orange for the
    arrow's few hundred pixels: it came out dark green. The arrow's shades
    are kept in the palette."""
    from PIL import Image

    out = tmp_path / "v.gif"
    assert main(["render", "--preset", "birch", "--size", "320x180", "--seconds", "0.2", "--fps", "10", "--quiet",
                 "-o", str(out)]) == 0
    a = np.asarray(Image.open(out).convert("RGB")).astype(int)
    r, g, b = a[..., 0], a[..., 1], a[..., 2]
    orange = (r > g + 60) & (r > b + 80)
    assert orange[:60, 160:].sum() >= 10, orange.sum()  # in the upper right, where the arrow is


@pytest.mark.parametrize("speed", [0.3, 1.5, 3.8, 8.0, 30.0])
def test_the_wind_arrow_reads_as_an_arrow_in_any_wind(ctx, speed):
    """Under about 2.5 m/s the arrow was shorter than thick (a disc or a
    mushroom): it is at least three times as long as thick, at least 0.15 of
    its size long, and longer in a stronger wind up to half its size."""
    from treesway.render.camera import camera_for, fit_aspect
    from treesway.render.renderer import TreeRenderer

    scene = Scene.from_preset("paper")
    r = TreeRenderer(ctx, scene.model)
    cam = fit_aspect(camera_for(scene.model, "front"), 16 / 9)
    lengths = []
    for v in (speed, speed * 1.5):
        r.wind = np.array([v, 0.0, 0.0])
        m = r.arrow_matrix(cam, 16 / 9)
        length, thick = np.linalg.norm(m[:3, 0]), np.linalg.norm(m[:3, 1])
        assert length >= 3.0 * thick - 1e-12
        lengths.append(length)
    assert lengths[1] >= lengths[0]
    assert lengths[0] > 1.0  # m: a 10 m tree's arrow is not a speck


@pytest.mark.parametrize("fps", [30.0, 24.0, 12.5])
def test_a_gif_plays_in_the_clips_time(tmp_path, fps):
    """GIF delays are whole centiseconds: a delay of 3 cs for every frame
    at 30 fps played a 2 s clip in 1.8 s. The delays alternate so that the
    frames played add up to the clip's time, each within 1 cs of 1 / fps."""
    from PIL import Image

    from treesway.render.video import GifWriter

    n = 60
    path = tmp_path / "t.gif"
    w = GifWriter(path, fps, (32, 16))
    rng = np.random.default_rng(0)
    for _ in range(n):
        w.write(rng.integers(0, 255, (16, 32, 3), dtype=np.uint8))
    w.close()
    with Image.open(path) as im:
        delays = []
        for k in range(im.n_frames):
            im.seek(k)
            delays.append(im.info["duration"])
    assert len(delays) == n
    assert sum(delays) == pytest.approx(1000.0 * n / fps, abs=10.0)
    assert all(abs(d - 1000.0 / fps) < 10.0 for d in delays)


def test_a_scene_files_camera_below_the_ground_is_blamed_on_the_file(tmp_path, capsys):
    """A scene file's [camera] preset with the eye below the ground said
    "--camera: got ..." though no --camera was given; it names the file's
    key (render, and info, which grows the same trees), and --camera its
    flag."""
    scene = tmp_path / "w.toml"
    scene.write_text('[camera]\npreset = "0,-80,40"\n[[tree]]\npreset = "small"\n')
    for argv in (["render", "--scene", str(scene), "-o", str(tmp_path / "x.png")], ["info", "--scene", str(scene)]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert f"error: scene file {scene}: camera.preset: got '0,-80,40': the eye would be" in err, err
    assert main(["render", "--scene", str(scene), "--camera", "0,-80,40", "-o", str(tmp_path / "x.png")]) == 2
    assert "error: --camera: got '0,-80,40'" in capsys.readouterr().err
