"""Render the pictures of docs/rendering.md into docs/images/:

- ``lod_near_far.png``: a broadleaf, a birch and a conifer 45 m away (just
  past the 40 m switch), drawn in full (left) and coarse (right: thick
  branches with fewer sides, leaf-cluster cards), at the size a 1280x720
  frame shows them, and below each the middle tree enlarged 2x;
- ``shadows_on_off.png``: the ``paper`` tree with the sun's shadow map and
  without;
- ``forest_overview.png`` and ``forest_walk.png``: ``examples/forest.toml``
  (50 trees) from its ``overview`` and ``walk`` cameras.

The scenes are simulated 2-3 s first; everything runs on this machine's
OpenGL (software GL is fine). Stored as 256-colour PNGs to keep the
repository small. Run from the repository root::

    .venv/bin/python scripts/render_docs_pictures.py [--out docs/images] [NAME ...]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from treesway.model import forest
from treesway.render.camera import Camera, resolve_camera
from treesway.render.context import create_headless_context
from treesway.render.gl import RenderTarget
from treesway.render.renderer import TreeRenderer
from treesway.scene import Scene
from treesway.trees.presets import make_tree
from treesway.wind import WindParams

ROOT = Path(__file__).resolve().parent.parent


def _draw(ctx, scene, camera, size, **kw):
    r = TreeRenderer(ctx, scene.model, seed=scene.seed, show_arrow=False, **kw)
    t = RenderTarget(ctx, size)
    r.update(scene)
    t.clear()
    r.render(camera, t)
    img = t.read()
    t.release()
    return img


def _caption(img, text):
    im = Image.fromarray(img)
    d = ImageDraw.Draw(im)
    font = ImageFont.load_default(size=max(14, img.shape[0] // 22))
    box = d.textbbox((0, 0), text, font=font)
    d.rectangle((0, 0, box[2] + 16, box[3] + 12), fill=(12, 18, 28))
    d.text((8, 5), text, font=font, fill=(255, 255, 255))
    return np.asarray(im)


def lod_near_far(ctx):
    models = [make_tree(n, 1) for n in ("broadleaf", "birch", "conifer")]
    scene = Scene(forest(models, np.array([[-14.0, 0, 0], [0.0, 0, 0], [14.0, 0, 0]])), WindParams(), seed=1)
    for _ in range(60):
        scene.advance(1 / 30)
    # the middle 640x480 of a 1280x720 frame (40 degrees high): the trees as big as such a frame shows them
    size = (640, 480)
    fov = 2.0 * np.degrees(np.arctan(np.tan(np.radians(20.0)) * size[1] / 720))
    cam = Camera(0.0, 4.0, 45.0, (0.0, 8.5, 0.0), fov_deg=float(fov))
    near = _draw(ctx, scene, cam, size, lod_distance=None)
    far = _draw(ctx, scene, cam, size, lod_distance=40.0)
    crop = (slice(40, 220), slice(160, 480))   # the birch's crown

    def zoom(img):
        return np.repeat(np.repeat(img[crop], 2, 0), 2, 1)

    top = np.concatenate([_caption(near, "full detail"), _caption(far, "coarse: cards, fewer tube sides")], 1)
    bottom = np.concatenate([_caption(zoom(near), "2x"), _caption(zoom(far), "2x")], 1)
    return np.concatenate([top, bottom], 0)


def shadows_on_off(ctx):
    scene = Scene.from_preset("paper", wind=WindParams(), seed=0)
    for _ in range(60):
        scene.advance(1 / 30)
    size = (560, 420)
    cam = resolve_camera(scene, "three-quarter", size[0] / size[1])
    on = _draw(ctx, scene, cam, size, shadows=True)
    off = _draw(ctx, scene, cam, size, shadows=False)
    return np.concatenate([_caption(on, "--shadows on"), _caption(off, "--shadows off")], 1)


def forest_view(ctx, camera):
    scene = Scene.from_file(ROOT / "examples" / "forest.toml")
    for _ in range(90):
        scene.advance(1 / 30)
    size = (960, 540)
    return _draw(ctx, scene, resolve_camera(scene, camera, size[0] / size[1]), size)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help="pictures to make (default: all): lod_near_far, shadows_on_off, "
                                             "forest_overview, forest_walk")
    ap.add_argument("--out", default="docs/images", help="output folder (default docs/images)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ctx = create_headless_context()
    makers = {"lod_near_far": lambda: lod_near_far(ctx), "shadows_on_off": lambda: shadows_on_off(ctx),
              "forest_overview": lambda: forest_view(ctx, "overview"),
              "forest_walk": lambda: forest_view(ctx, "walk")}
    for name in args.names or list(makers):
        img = makers[name]()
        path = out / f"{name}.png"
        Image.fromarray(img).quantize(256, dither=Image.Dither.NONE).save(path, optimize=True)
        print(f"wrote {path} ({path.stat().st_size // 1024} kB)")


if __name__ == "__main__":
    main()
