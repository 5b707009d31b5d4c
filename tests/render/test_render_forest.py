"""Forests in the renderer: per-tree drawing, the sun's shadow map, level of
detail without popping, the scene cameras and the picture options.

Small forests of the ``small`` preset at small sizes (CI has no GPU); the
100-tree numbers are in ``benchmarks/bench_render.py``. Needs an OpenGL 3.3
context without a display; skipped where none can be made."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("moderngl")

from treesway.cli import main  # noqa: E402
from treesway.scene import Scene  # noqa: E402
from treesway.scene.file import build_forest, forest_spec  # noqa: E402
from treesway.wind import WindParams  # noqa: E402

W, H = 240, 160


def _forest(n=3, seed=0):
    return build_forest(forest_spec(n, "small", seed=seed))


def _draw(ctx, scene, camera, size=(W, H), **kw):
    from treesway.render.gl import RenderTarget
    from treesway.render.renderer import TreeRenderer

    r = TreeRenderer(ctx, scene.model, show_arrow=False, **kw)
    t = RenderTarget(ctx, size)
    r.update(scene)
    t.clear()
    r.render(camera, t)
    img = t.read().astype(int)
    t.release()
    return img, r


def _empty(ctx, scene, camera, size=(W, H), **kw):
    """The same view with no tree drawn (sky and ground only)."""
    from treesway.render.gl import RenderTarget
    from treesway.render.renderer import TreeRenderer

    r = TreeRenderer(ctx, scene.model, show_arrow=False, **kw)
    r.show_bark = r.show_leaves = False
    t = RenderTarget(ctx, size)
    r.update(scene)
    t.clear()
    r.render(camera, t)
    img = t.read().astype(int)
    t.release()
    return img


def _project(camera, aspect, pts):
    q = np.c_[pts, np.ones(len(pts))] @ camera.view_proj(aspect).T
    ndc = q[:, :2] / q[:, 3:4]
    return np.c_[(ndc[:, 0] + 1) / 2 * W, (1 - ndc[:, 1]) / 2 * H]


# ---------------------------------------------------------------------------
# forests drawn tree by tree


def test_every_tree_of_a_forest_is_drawn(ctx):
    from treesway.render.camera import resolve_camera

    scene = Scene(_forest(3), WindParams(speed=5.0))
    scene.advance(1 / 30)
    cam = resolve_camera(scene, None, W / H)  # several trees: the overview
    img, r = _draw(ctx, scene, cam)
    empty = _empty(ctx, scene, cam)
    tree = np.abs(img - empty).sum(2) > 40
    assert 0.002 < tree.mean() < 0.5
    # around each crown's centre on screen, something of that tree is drawn
    # (the small preset's crowns are a few sparse pixels from the overview:
    # at least four of the 16 x 16 around the centre)
    xy = _project(cam, W / H, r.bounds.crown_centre)
    for x, y in xy:
        i, j = int(round(y)), int(round(x))
        assert 0 <= i < H and 0 <= j < W
        assert tree[max(i - 8, 0):i + 8, max(j - 8, 0):j + 8].sum() >= 4


def test_bark_ranges_are_each_trees_own_and_cover_the_mesh():
    from treesway.render.mesh import build_branch_mesh

    m = _forest(3)
    bark = build_branch_mesh(m)
    rng = bark.tree_range
    assert rng[0, 0] == 0 and rng[-1, 1] == bark.indices.size
    assert np.array_equal(rng[1:, 0], rng[:-1, 1])  # contiguous, tree after tree
    bone = bark.vertices[:, 8].astype(int)
    for t in range(m.n_tree):
        a, z = rng[t]
        verts = bark.indices[a:z]
        assert np.all(m.branch_tree[bone[verts]] == t)


def test_forest_leaves_on_the_gpu_match_the_cpu_past_a_thousand_branches(ctx):
    """40 small trees = 1240 branches: the branch texture wraps to a second row;
    the flutter pass writes each tree's rows at its own offset."""
    from treesway.render.camera import resolve_camera

    scene = Scene(_forest(40, seed=2), WindParams(speed=6.0), seed=1)
    assert scene.model.n_branch > 1024
    for _ in range(20):
        scene.advance(1 / 30)
    cam = resolve_camera(scene, None, W / H)
    _, r = _draw(ctx, scene, cam, lod_distance=None, shadows=False)
    assert r.leaf_path == "gpu" and r._computed.all()
    rows = np.frombuffer(r.flutter.matrices.read(), np.float32).reshape(-1, 3, 4)
    assert np.abs(rows - scene.leaf_matrices()[:, :3, :]).max() < 1e-4


def test_flutter_runs_only_for_trees_drawn_in_detail(ctx):
    from treesway.render.camera import Camera

    scene = Scene(_forest(3), WindParams(speed=5.0))
    scene.advance(1 / 30)
    near = int(np.argmax(scene.model.tree_position[:, 2]))  # the front tree
    pos = scene.model.tree_position[near]
    cam = Camera(0.0, 10.0, 6.0, (float(pos[0]), 1.5, float(pos[2])))
    _, r = _draw(ctx, scene, cam, lod_distance=8.0, shadows=False)
    assert r.last_fade[near] == 0.0 and np.all(np.delete(r.last_fade, near) == 1.0)
    assert r._computed[near] and not np.delete(r._computed, near).any()



def test_a_moved_detail_switch_brings_far_trees_back_to_detail(ctx):
    """The viewer moves its renderer's switch when its window gets narrower
    (its camera steps back): every tree within the new distance fades back
    to detail, and the far cards' switch moves with it."""
    from treesway.render import lod
    from treesway.render.camera import Camera
    from treesway.render.gl import RenderTarget
    from treesway.render.renderer import TreeRenderer

    scene = Scene(_forest(3), WindParams(speed=5.0))
    scene.advance(1 / 30)
    near = int(np.argmax(scene.model.tree_position[:, 2]))
    pos = scene.model.tree_position[near]
    cam = Camera(0.0, 10.0, 6.0, (float(pos[0]), 1.5, float(pos[2])))
    _, r = _draw(ctx, scene, cam, lod_distance=8.0, shadows=False)
    assert np.delete(r.last_fade, near).min() == 1.0
    r.set_lod_distance(500.0)
    assert r.lod.distance == 500.0 and r.lod_far_cards.distance == pytest.approx(lod.FAR_CARDS * 500.0)
    t = RenderTarget(ctx, (W, H))
    for _ in range(lod.LOD_FADE_FRAMES):
        r.update(scene)
        r.render(cam, t)
    t.release()
    assert np.all(r.last_fade == 0.0)
    with pytest.raises(ValueError, match="without level of detail"):
        TreeRenderer(ctx, scene.model, show_arrow=False, shadows=False, lod_distance=None).set_lod_distance(40.0)


def test_update_and_render_make_their_own_context_current(ctx, monkeypatch):
    """A renderer draws into its own context whatever another made current
    (a second renderer, a render in the same process): update and render
    each make it current first (set_lod_distance, added beside render, once
    took render's decorator)."""
    from treesway.render import gl
    from treesway.render.camera import camera_for
    from treesway.render.renderer import TreeRenderer

    scene = Scene.from_preset("small")
    r = TreeRenderer(ctx, scene.model, show_arrow=False, shadows=False)
    t = gl.RenderTarget(ctx, (W, H))
    made: list = []
    real = gl.make_current
    monkeypatch.setattr(gl, "make_current", lambda c: (made.append(c), real(c)))
    r.update(scene)
    assert made == [ctx]
    r.render(camera_for(scene.model, "front"), t)
    assert made == [ctx, ctx]
    t.release()


# ---------------------------------------------------------------------------
# the sun's shadow map


def test_the_crown_shadow_falls_away_from_the_sun(ctx):
    """Where the sun's ray through the crown meets the ground the map darkens
    the ground; on the sun's side of the tree it changes nothing."""
    from treesway.render.camera import Camera
    from treesway.render.renderer import Look

    scene = Scene.from_preset("paper", wind=WindParams(speed=0.5))
    scene.advance(1 / 30)
    cam = Camera(0.0, 40.0, 30.0, (0.0, 2.0, 0.0))
    on, r = _draw(ctx, scene, cam, shadows=True)
    off, _ = _draw(ctx, scene, cam, shadows=False)
    ld = np.asarray(Look().light_dir) / np.linalg.norm(Look().light_dir)
    c = r.bounds.crown_centre[0]
    shadow = c - ld * (c[1] / ld[1])          # down the sunlight onto y = 0
    sunny = 2 * np.array([c[0], 0, c[2]]) - shadow
    (xs, ys), (xn, yn) = _project(cam, W / H, np.array([shadow, sunny]))

    def patch(img, x, y):
        return img[int(y) - 6:int(y) + 7, int(x) - 6:int(x) + 7].mean()

    assert patch(on, xs, ys) < 0.92 * patch(off, xs, ys)  # dappled: 0.87 measured
    assert abs(patch(on, xn, yn) - patch(off, xn, yn)) < 2.0


def test_shadows_switch(tmp_path, ctx, capsys):
    from PIL import Image

    imgs = []
    for flag in ("on", "off"):
        out = tmp_path / f"{flag}.png"
        assert main(["render", "--preset", "small", "--size", "160x96", "--warmup", "0.2", "--quiet",
                     "--shadows", flag, "-o", str(out)]) == 0
        imgs.append(np.asarray(Image.open(out)).astype(int))
    on, off = imgs
    # the shadows only darken
    darker = (off - on).sum(2)
    assert (darker > 30).mean() > 0.005 and (darker < -30).mean() < 0.001


# ---------------------------------------------------------------------------
# level of detail


def test_lod_fade_has_hysteresis_and_dissolves_over_frames():
    from treesway.render.lod import LodFade

    f = LodFade(3, 40.0, hysteresis=0.1, frames=4)
    assert list(f.update(np.array([30.0, 41.0, 60.0]))) == [0.0, 1.0, 1.0]  # the first frame: at the targets
    # a tree walking in from 60 m keeps coarse until inside 36 m, then dissolves over 4 frames
    seen = [f.update(np.array([30.0, 41.0, d]))[2] for d in (50.0, 40.0, 37.0, 35.0, 34.0, 33.0, 32.0, 31.0)]
    assert seen == [1.0, 1.0, 1.0, 0.75, 0.5, 0.25, 0.0, 0.0]
    # one standing in the band stays as it is, however long
    for _ in range(10):
        assert f.update(np.array([30.0, 41.0, 31.0]))[1] == 1.0
    assert np.all(LodFade(2, None).update(np.array([1.0, 1e4])) == 0.0)
    hard = LodFade(1, 40.0)
    hard.update(np.array([39.0]))
    assert hard.update(np.array([41.0]))[0] == 1.0


def test_cards_hold_every_leaf_once_and_ride_their_tree():
    from treesway.render import lod

    m = _forest(3)
    cards, start = lod.leaf_cards(m)
    assert start[0] == 0 and start[-1] == len(cards) and np.all(np.diff(start) > 0)
    bone = cards["bone"].astype(int)
    for t in range(m.n_tree):
        assert np.all(m.branch_tree[bone[start[t]:start[t + 1]]] == t)
    # fewer cards than leaf-bearing branches, the farther cards fewer still
    far, _ = lod.leaf_cards(m, cell=lod.CARD_CELLS[1])
    assert len(far) < len(cards) <= np.unique(m.leaf_branch).size
    # each card's centre (rest, world) sits inside its tree's bounds
    b = lod.tree_bounds(m)
    world = m.branch_base[bone] + np.einsum("nij,nj->ni", m.branch_frame[bone], cards["centre"])
    tree = m.branch_tree[bone]
    assert np.all(np.linalg.norm(world - b.centre[tree], axis=1) <= b.radius[tree])
    assert np.all(cards["radius"] > 0)


def test_card_mips_keep_their_coverage():
    from treesway.render import lod

    for img in lod.cluster_images(64):
        levels = lod.coverage_mips(img)
        assert [lv.shape[0] for lv in levels] == [64, 32, 16, 8, 4, 2, 1]
        base = (img[..., 3] >= 128).mean()
        for lv in levels[1:5]:
            assert abs((lv[..., 3] >= 128).mean() - base) < 0.08


def test_card_mips_for_the_hashed_test_keep_the_covered_share():
    """The renderer's chain (``share=False``): each level's alpha is the
    covered share of its texels, so their mean (what a hashed alpha test
    passes) is the full image's at every level."""
    from treesway.render import lod

    for img in lod.cluster_images(64):
        levels = lod.coverage_mips(img, share=False)
        assert [lv.shape[0] for lv in levels] == [64, 32, 16, 8, 4, 2, 1]
        base = img[..., 3].mean() / 255.0
        for lv in levels[1:]:
            assert abs(lv[..., 3].mean() / 255.0 - base) < 0.01
    scaled = lod.coverage_mips(lod.cluster_images(64)[0])[4][..., 3].mean() / 255.0
    assert abs(scaled - lod.cluster_images(64)[0][..., 3].mean() / 255.0) > 0.02  # the other chain differs


@pytest.mark.parametrize("preset", ["birch", "beech"])
def test_far_coarse_trees_cover_what_their_leaves_cover(ctx, preset):
    """At 90 m (2.25 x the switch distance) the cards are a few pixels
    wide: with the plain alpha test at a half their images turned into
    discs and the birch covered 0.70, the beech 0.77 of the pixels its
    leaves cover; the hashed test keeps 0.87 and 0.93."""
    from treesway.render.camera import Camera

    scene = Scene.from_preset(preset, wind=WindParams(speed=0.5))
    scene.advance(1 / 30)
    cam = Camera(0.0, 6.0, 90.0, (0.0, 0.5 * float(scene.model.branch_tip[:, 1].max()), 0.0))
    empty = _empty(ctx, scene, cam, shadows=False)
    cover = {}
    for label, dist in (("detailed", None), ("coarse", 1.0)):
        img, _ = _draw(ctx, scene, cam, shadows=False, lod_distance=dist)
        cover[label] = (np.abs(img - empty).sum(2) > 40).mean()
    assert 0.8 < cover["coarse"] / cover["detailed"] < 1.2, cover


def test_coarse_tree_covers_about_what_its_leaves_cover(ctx):
    """The paper tree at 45 m (the switch distance is 40 m): its cards cover
    about the pixels its leaves do (1.03 measured)."""
    from treesway.render.camera import Camera

    scene = Scene.from_preset("paper", wind=WindParams(speed=0.5))
    scene.advance(1 / 30)
    cam = Camera(0.0, 6.0, 45.0, (0.0, 6.0, 0.0))
    empty = _empty(ctx, scene, cam, shadows=False)
    cover = {}
    for label, dist in (("detailed", None), ("coarse", 1.0)):
        img, r = _draw(ctx, scene, cam, shadows=False, lod_distance=dist)
        assert r.last_fade[0] == (0.0 if dist is None else 1.0)
        cover[label] = (np.abs(img - empty).sum(2) > 40).mean()
    assert 0.8 < cover["coarse"] / cover["detailed"] < 1.25, cover


def _lod_error(ctx, frames):
    """A still paper tree while the camera backs slowly across the switch
    (40 m): per frame, the share of pixels where the picture with level of
    detail differs from the detailed one at the same camera."""
    from treesway.render.camera import Camera
    from treesway.render.gl import RenderTarget
    from treesway.render.lod import LodFade
    from treesway.render.renderer import TreeRenderer

    scene = Scene.from_preset("paper", wind=WindParams(speed=0.5))
    scene.advance(1 / 30)
    lod = TreeRenderer(ctx, scene.model, show_arrow=False, shadows=False, lod_distance=40.0)
    lod.lod = LodFade(1, 40.0, 0.08, frames)
    full = TreeRenderer(ctx, scene.model, show_arrow=False, shadows=False, lod_distance=None)
    t = RenderTarget(ctx, (W, H))
    err = []
    for d in np.linspace(36.0, 52.0, 21):  # 0.8 m a frame
        cam = Camera(0.0, 6.0, float(d), (0.0, 6.0, 0.0))
        imgs = []
        for r in (lod, full):
            r.update(scene)
            t.clear()
            r.render(cam, t)
            imgs.append(t.read().astype(int))
        err.append((np.abs(imgs[0] - imgs[1]).sum(2) > 40).mean())
    t.release()
    return np.array(err)


def test_no_popping_in_a_slow_camera_move(ctx):
    """Crossing the switch the coarse tree takes over a little each frame (no
    frame-to-frame step more than a quarter of the whole change); switching
    at once (one frame) makes it all in one frame (so the check can fail)."""
    smooth = _lod_error(ctx, 12)
    hard = _lod_error(ctx, 1)
    assert smooth[0] == 0.0 and smooth[-1] > 0.01
    assert np.abs(np.diff(smooth)).max() < 0.25 * smooth.max(), smooth
    assert np.abs(np.diff(hard)).max() > 0.8 * hard.max(), hard


# ---------------------------------------------------------------------------
# cameras, fog, options


def test_overview_sees_every_tree_and_walk_stands_at_eye_height():
    from treesway.render.camera import WALK_EYE_M, camera_for, tree_boxes

    m = _forest(12, seed=3)
    ov = camera_for(m, "overview")
    pts = tree_boxes(m).reshape(-1, 3)
    q = np.c_[pts, np.ones(len(pts))] @ ov.view_proj(16 / 9).T
    assert np.all(np.abs(q[:, :2] / q[:, 3:4]) <= 1.0)
    assert np.abs(q[:, :2] / q[:, 3:4]).max() > 0.8  # and is not much farther back than that
    walk = camera_for(m, "walk")
    assert abs(walk.eye[1] - WALK_EYE_M) < 1e-6
    assert walk.eye[2] > pts[:, 2].max()  # outside the front edge, looking in along -Z
    assert walk.target[2] < walk.eye[2]


def test_fog_grows_with_the_scene(ctx):
    from treesway.render.camera import camera_for
    from treesway.render.renderer import Look, TreeRenderer

    one = Scene.from_preset("small")
    many = Scene(build_forest(forest_spec(40, "small", spacing=20.0, seed=1)))
    r1 = TreeRenderer(ctx, one.model)
    r2 = TreeRenderer(ctx, many.model)
    f1 = r1._fog(camera_for(one.model, "front").eye)
    f2 = r2._fog(camera_for(many.model, "overview").eye)
    assert f1 == (Look().fog_start_m, Look().fog_end_m)  # one tree: the look's own fog
    assert f2[0] > f1[0] and f2[1] > f1[1]


@pytest.mark.parametrize("argv, needle", [
    (["--shadows", "maybe"], "--shadows: got 'maybe', expected one of on, off"),
    (["--lod-distance", "-5"], "--lod-distance: got -5, expected a number > 0 (m)"),
    (["--lod-distance", "far"], "--lod-distance: got 'far', expected a number (m)"),
    (["--no-lod", "--lod-distance", "30"], "--no-lod: cannot be combined with --lod-distance"),
    (["--leaf-tilt", "95"], "--leaf-tilt: got 95, expected a number <= 90 (degrees)"),
    (["--leaf-tilt", "-1"], "--leaf-tilt: got -1, expected a number >= 0 (degrees)"),
    (["--no-leaves", "--leaf-tilt", "30"], "--leaf-tilt: with --no-leaves no leaf is drawn to tilt (as export "
                                          "refuses it where no leaf flutter is baked)"),
])
def test_picture_options_bad_input_is_one_line(tmp_path, capsys, argv, needle):
    assert main(["render", "--preset", "small", "--quiet", *argv, "-o", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"treesway render: error: {needle}"
    assert list(tmp_path.iterdir()) == []


def test_forest_cli_renders_with_and_without_lod(tmp_path, ctx):
    from PIL import Image

    outs = {}
    for flags in ((), ("--no-lod",), ("--lod-distance", "5", "--shadows", "off")):
        out = tmp_path / f"f{len(outs)}.png"
        assert main(["render", "--forest", "3", "--preset", "small", "--size", "160x96", "--warmup", "0.2",
                     "--quiet", *flags, "-o", str(out)]) == 0
        outs[flags] = np.asarray(Image.open(out)).astype(int)
    a, b, c = outs.values()
    assert a.shape == (96, 160, 3)
    assert (np.abs(a - c).sum(2) > 40).mean() > 0.001  # coarse and unshadowed: another picture


def test_renderer_api_takes_the_picture_options(ctx):
    from treesway.render import Renderer
    from treesway.validate import ParameterError

    scene = Scene(_forest(3))
    with pytest.raises(ParameterError, match="lod_distance"):
        Renderer(scene, lod_distance=0.0, ctx=ctx)
    with Renderer(scene, size=(96, 64), shadows=False, lod_distance=None, ctx=ctx) as r:
        assert r.frame().shape == (64, 96, 3)
        assert r._tree.shadow_map is None and r._tree.bark_far is None


def test_render_steps_the_far_trees_on_reduced_skeletons(tmp_path, capsys):
    """Two small trees 120 m apart seen from beside the first: the far one
    steps its reduced skeleton (said on stdout), --motion-lod 0 none, and
    the near one is never reduced."""
    from treesway.render.camera import Camera
    from treesway.render.headless import RenderSettings, reduce_far_trees

    scene = Scene(build_forest(forest_spec(2, "small")))
    m = scene.model
    trunks = m.branch_base[m.tree_branch_start[:-1]]
    eye = trunks[0] + np.array([0.0, 2.0, 5.0])
    trunks_apart = float(np.linalg.norm(trunks[1] - trunks[0]))
    reduce_far_trees(scene, eye, distance=0.5 * trunks_apart + 5.0, levels=1)
    assert scene.lod is not None and scene.lod.trees.tolist() == [False, True]
    # the command line: the overview of three small trees is far; the readout says so
    out = tmp_path / "f.png"
    assert main(["render", "--forest", "3", "--preset", "small", "--size", "96x64", "--warmup", "0.1",
                 "--quiet", "--lod-distance", "1", "-o", str(out)]) == 0
    assert "motion LOD: 3 trees of 3 on reduced skeletons" in capsys.readouterr().out
    # a tree marked lod = false in a scene file stays full however far (docs: "keep it full")
    far = tmp_path / "far.toml"
    far.write_text('[[tree]]\npreset = "small"\n\n[[tree]]\npreset = "small"\nposition = [60.0, 0.0, 0.0]\n'
                   'lod = false\n\n[[tree]]\npreset = "small"\nposition = [120.0, 0.0, 0.0]\n')
    assert main(["render", "--scene", str(far), "--size", "96x64", "--warmup", "0.1", "--quiet", "--lod-distance",
                 "1", "-o", str(out)]) == 0
    assert "motion LOD: 2 trees of 3 on reduced skeletons" in capsys.readouterr().out
    reduce_far_trees(kept := Scene(build_forest(forest_spec(2, "small"))), eye, distance=0.5 * trunks_apart + 5.0,
                     levels=1, keep_full=[False, True])
    assert kept.lod is None  # the far one kept full: nothing reduced
    assert main(["render", "--forest", "3", "--preset", "small", "--size", "96x64", "--warmup", "0.1",
                 "--quiet", "--lod-distance", "1", "--motion-lod", "0", "-o", str(out)]) == 0
    assert "motion LOD" not in capsys.readouterr().out
    assert RenderSettings().motion_lod == 0 and isinstance(Camera().eye, np.ndarray)  # an API render: as it is


def test_compare_halves_keep_the_detail_of_the_same_tree_rendered_alone(tmp_path, capsys):
    """The halves of --compare are narrow, so their cameras step back for
    the tree to fit, at the same size in the picture; the level of detail
    went by the distance, and a single broadleaf in a 480x270 comparison
    was stepped on its reduced skeleton and drawn as cards while the same
    render without --compare was not. The distances grow with the camera's
    step back."""
    out = tmp_path / "c.png"
    args = ["render", "--preset", "broadleaf", "--size", "480x270", "--seconds", "0.1", "--warmup", "0.1", "--quiet"]
    assert main([*args, "-o", str(out)]) == 0
    assert "motion LOD" not in capsys.readouterr().out
    assert main([*args, "--compare", "aero,spring", "-o", str(out)]) == 0
    assert "motion LOD" not in capsys.readouterr().out
    # a tree that is far in the picture still is: 10 m of level-of-detail distance
    assert main([*args, "--compare", "aero,spring", "--lod-distance", "10", "-o", str(out)]) == 0
    assert "motion LOD: 1 tree of 1 on reduced skeletons" in capsys.readouterr().out


@pytest.mark.parametrize("name", ["front", "three-quarter", "side", "top"])
def test_a_trees_camera_presets_see_every_tree_of_a_scene(name):
    """Three trees side by side 8 m apart: the tree cameras stood at their
    preset distance in heights of the tallest and cut off the outer trees
    (three-quarter: a base below the frame; top: crowns over its edges).
    They step back until every tree's box is in view; a single tree's
    cameras are as they were."""
    from treesway import forest, preset
    from treesway.render.camera import camera_for, tree_boxes
    from treesway.scene.cameras import PRESETS

    s = preset("small")
    m = forest([s, s, s], np.array([[-8.0, 0, 0], [0.0, 0, 0], [8.0, 0, 0]]))
    cam = camera_for(m, name)
    pts = tree_boxes(m).reshape(-1, 3)
    q = np.c_[pts, np.ones(len(pts))] @ cam.view_proj(16 / 9).T
    assert np.all(q[:, 3] > 0) and np.all(np.abs(q[:, :2] / q[:, 3:4]) <= 1.0)
    row = forest([s] * 100, np.array([[10.0 * k, 0, 0] for k in range(100)]))  # 990 m long
    far = camera_for(row, name)
    far_pts = tree_boxes(row).reshape(-1, 3)
    depth = np.linalg.norm(far_pts - far.eye, axis=1)
    assert depth.max() < far.far_m and depth.min() > far.near_m  # none past the clip planes
    one = camera_for(s, name)
    height = float(s.branch_tip[:, 1].max())
    assert one.distance_m == pytest.approx(PRESETS[name][2] * height, rel=1e-6)


def test_the_renderer_api_scales_its_detail_distance_as_render_does(ctx):
    """A portrait Renderer's named camera steps back for the tree to fit;
    its level-of-detail distance grows by the same factor (as render and
    --compare), a Camera given as it is keeps the distance given."""
    from treesway.render.api import Renderer
    from treesway.render.camera import Camera, fit_factor

    scene = Scene.from_preset("small")
    tall = Renderer(scene, size=(180, 320), lod_distance=40.0, ctx=ctx)
    assert tall._tree.lod_distance == pytest.approx(40.0 * fit_factor(180 / 320))
    fixed = Renderer(scene, size=(180, 320), camera=Camera(), lod_distance=40.0, ctx=ctx)
    assert fixed._tree.lod_distance == pytest.approx(40.0)
    wide = Renderer(scene, size=(320, 180), lod_distance=40.0, ctx=ctx)
    assert wide._tree.lod_distance == pytest.approx(40.0)
    for r in (tall, fixed, wide):
        r.close()
