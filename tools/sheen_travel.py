"""Do the gusts show in a render, and do they travel? (a measurement, not a test)

Renders a scene (default ``examples/forest.toml``) in a named wind, a frame
every ``--dt`` s after ``--warmup`` s, from one camera (default
``overview``), each frame twice from the same state: with the wind sheen
(:mod:`treesway.render.sheen`) and without. Measures, each map blurred over
a crown (a Gaussian of ``--blur`` px):

- **the sheen**: the frame with it minus the frame without (what the sheen
  adds, the same sway and flutter in both), and its **share**: that over
  what a full sheen on every leaf-bearing branch would add (a third frame),
  over the foliage near each pixel, so a map shifted onto fewer leaves
  still compares like with like;
- **the change** between consecutive frames with the sheen, unsigned (the
  measure docs/physics.md used for the frames before the sheen: where the
  picture moves) and signed (a pale patch that moves brightens ahead of it
  and darkens behind); the same for the frames without the sheen.

For each map and each pair of consecutive frames, the correlation of the
later map with the earlier one shifted downwind on the screen by ``s``
pixels (``s`` from ``-max`` to ``max``; the screen's downwind direction and
pixels per metre at the stand's centre, from the camera): the best shift
against the wind's travel, the wind speed x ``dt``, and the correlation
there, at no shift and at the travel downwind and upwind (medians over the
pairs). A pattern that the wind carries matches best shifted downwind by its travel; one that stays where
the leaves are, at no shift. Writes the frames, and the sheen of each, as
PNGs into ``--out`` (``out/sheen_travel``) when given ``--save``.

Also prints the cost: the sheen's CPU part (:meth:`SheenReference.sheen`,
all the scene's trees) per frame, and the frame time with and without the
sheen (update + draw + read-back, the same frames).

Run: ``.venv/bin/python tools/sheen_travel.py [--scene FILE] [--wind NAME]
[--size WxH] [--camera CAM] [--frames N] [--dt S] [--save]``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from scipy.ndimage import gaussian_filter

from treesway.render.camera import resolve_camera
from treesway.render.context import create_headless_context
from treesway.render.gl import RenderTarget
from treesway.render.headless import parse_size, reduce_far_trees
from treesway.render.lod import LOD_DISTANCE_M
from treesway.render.renderer import TreeRenderer
from treesway.render.sheen import SHEEN_MAX, SheenReference
from treesway.scene import Scene
from treesway.wind import named_wind

LUMA = np.array([0.2126, 0.7152, 0.0722])


def shift_corr(a, b, d, shifts):
    """Correlation of ``b`` with ``a`` moved by ``s * d`` pixels (d: unit (x, y)
    on the screen, y down), for each ``s``, over the overlap."""
    h, w = a.shape
    out = []
    for s in shifts:
        dx, dy = int(round(s * d[0])), int(round(s * d[1]))
        # a moved by (dx, dy): a'[y, x] = a[y - dy, x - dx]
        ys, yd = (slice(0, h - dy), slice(dy, h)) if dy >= 0 else (slice(-dy, h), slice(0, h + dy))
        xs, xd = (slice(0, w - dx), slice(dx, w)) if dx >= 0 else (slice(-dx, w), slice(0, w + dx))
        p, q = a[ys, xs].ravel(), b[yd, xd].ravel()
        ok = np.isfinite(p) & np.isfinite(q)
        p, q = p[ok] - p[ok].mean(), q[ok] - q[ok].mean()
        out.append(float(p @ q / max(np.sqrt((p @ p) * (q @ q)), 1e-12)))
    return np.array(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", default="examples/forest.toml")
    ap.add_argument("--wind", default="fresh breeze", help="a named wind (default: fresh breeze)")
    ap.add_argument("--size", default="480x270")
    ap.add_argument("--camera", default="overview")
    ap.add_argument("--warmup", type=float, default=3.0, help="simulated s before the first frame (default 3)")
    ap.add_argument("--dt", type=float, default=0.5, help="s between frames (default 0.5)")
    ap.add_argument("--frames", type=int, default=7)
    ap.add_argument("--blur", type=float, default=6.0, help="Gaussian blur of the maps, px (default 6)")
    ap.add_argument("--save", action="store_true", help="write the frames and sheen maps as PNGs into --out")
    ap.add_argument("--out", default="out/sheen_travel")
    a = ap.parse_args()

    sc = Scene.from_file(a.scene)
    wp = named_wind(a.wind, direction_deg=sc.wind.params.direction_deg, seed=sc.wind.params.seed)
    sc.wind = wp
    m = sc.model
    size = parse_size(a.size)
    ctx = create_headless_context()
    target = RenderTarget(ctx, size)
    on, off, full = (TreeRenderer(ctx, m, seed=sc.seed, show_arrow=False, wind_sheen=ws) for ws in (True, False, True))
    cam = resolve_camera(sc, a.camera, size[0] / size[1])

    def frame(r, all_lit=False):
        r.update(sc)
        if all_lit:  # every leaf-bearing branch at the full sheen: where a pixel can change, and by how much
            r.sheen[r.sheen_reference.rows] = SHEEN_MAX
            r.sheen_tex.write(r.sheen)
        target.clear()
        r.render(cam, target)
        return target.read()

    reduce_far_trees(sc, cam.eye, LOD_DISTANCE_M, 2)  # as `treesway render` steps the far trees
    # the screen's downwind direction and pixels per metre at the stand's centre
    d = np.radians(wp.direction_deg)
    along = np.array([np.cos(d), 0.0, np.sin(d)])
    lo, hi = m.branch_tip.min(0), m.branch_tip.max(0)
    centre = np.array([(lo[0] + hi[0]) / 2, 0.6 * hi[1], (lo[2] + hi[2]) / 2])
    w, h = size
    vp = cam.view_proj(w / h)

    def px(p):
        q = vp @ np.append(p, 1.0)
        return np.array([(q[0] / q[3] + 1) / 2 * w, (1 - q[1] / q[3]) / 2 * h])

    step = px(centre + along) - px(centre)
    px_per_m = float(np.linalg.norm(step))
    down = step / px_per_m
    travel = wp.speed * a.dt * px_per_m
    t0 = time.perf_counter()
    while sc.time < a.warmup - 1e-9:
        sc.advance(min(0.1, a.warmup - sc.time))
    print(f"{m.name}: {m.n_tree} trees, {a.wind} ({wp.speed:g} m/s), camera {a.camera}, {w}x{h}; "
          f"warm-up {time.perf_counter() - t0:.0f} s")
    print(f"  downwind on the screen ({down[0]:+.2f}, {down[1]:+.2f}), {px_per_m:.2f} px/m at the stand's "
          f"centre: the wind travels {travel:.1f} px in {a.dt:g} s")
    ref = SheenReference(m)  # timed here alone, as the renderer's update runs it
    frames, frames_off, sheens, reach, t_on, t_off, t_cpu, lit = [], [], [], [], [], [], [], []
    save = Path(a.out) if a.save else None
    if save is not None:
        save.mkdir(parents=True, exist_ok=True)
        from PIL import Image
    for k in range(a.frames):
        if k:
            t_next = sc.time + a.dt
            while sc.time < t_next - 1e-9:
                sc.advance(min(0.1, t_next - sc.time))
        c0 = time.perf_counter()
        s = ref.sheen(sc.state.wind_at)
        t_cpu.append(time.perf_counter() - c0)
        lit.append(float((s[ref.rows] > 0).mean()))
        c0 = time.perf_counter()
        img_on = frame(on)
        c1 = time.perf_counter()
        img_off = frame(off)
        c2 = time.perf_counter()
        img_full = frame(full, all_lit=True)
        if k:  # the first frame compiles and settles the level of detail
            t_on.append(c1 - c0)
            t_off.append(c2 - c1)
        y_on = img_on.astype(np.float64) @ LUMA
        y_off = img_off.astype(np.float64) @ LUMA
        frames.append(y_on)
        frames_off.append(y_off)
        sheens.append(y_on - y_off)
        reach.append(img_full.astype(np.float64) @ LUMA - y_off)
        if save is not None:
            Image.fromarray(img_on).save(save / f"frame_{k:02d}.png")
            Image.fromarray(img_off).save(save / f"frame_{k:02d}_off.png")
            Image.fromarray(np.clip(4.0 * (y_on - y_off), 0, 255).astype(np.uint8)).save(save / f"sheen_{k:02d}.png")
    print(f"  the sheen's CPU part (all {m.n_tree} trees, {ref.rows.size} terminal branches): "
          f"{1e3 * np.median(t_cpu):.2f} ms a frame; {100 * np.mean(lit):.0f} % of them lit; "
          f"frame (update, draw, read-back) with it {1e3 * np.median(t_on):.0f} ms, without "
          f"{1e3 * np.median(t_off):.0f} ms (median of {len(t_on)})")
    sheen_px = np.array([np.mean(sm > 1.0) for sm in sheens])
    print(f"  pixels the sheen lightens by more than 1 of 255: {100 * sheen_px.mean():.1f} %, by "
          f"{np.mean([sm[sm > 1.0].mean() for sm in sheens if (sm > 1.0).any()]):.1f} on average there")
    n = max(int(np.ceil(2.5 * max(travel, 4.0))), 8)
    shifts = np.arange(-n, n + 1)
    blur = lambda x: gaussian_filter(x, a.blur)  # noqa: E731

    def share(x, r):  # the sheen's share of what it could add, over the foliage near each pixel
        br = blur(np.maximum(r, 0.0))
        out = blur(x) / np.maximum(br, 1e-9)
        out[br < 0.2 * br.max()] = np.nan
        return out

    maps = {
        "the sheen (on - off)": [blur(x) for x in sheens],
        "the sheen's share (on - off over full - off)": [share(x, r) for x, r in zip(sheens, reach)],
        "change, unsigned": [blur(np.abs(frames[k + 1] - frames[k])) for k in range(len(frames) - 1)],
        "change, signed": [blur(frames[k + 1] - frames[k]) for k in range(len(frames) - 1)],
        "without the sheen: change, unsigned": [blur(np.abs(frames_off[k + 1] - frames_off[k]))
                                                for k in range(len(frames) - 1)],
        "without the sheen: change, signed": [blur(frames_off[k + 1] - frames_off[k]) for k in range(len(frames) - 1)],
    }
    for name, mp in maps.items():
        rows = []
        for k in range(len(mp) - 1):
            c = shift_corr(mp[k], mp[k + 1], down, shifts)
            j = int(np.argmax(c))
            t = int(round(travel))
            rows.append((shifts[j], c[j], c[n], c[n + t], c[n - t]))
        r = np.array(rows)
        print(f"  {name}: best shift downwind {np.median(r[:, 0]):+.0f} px (median of {len(r)}; each "
              f"{', '.join(f'{x:+.0f}' for x in r[:, 0])}), correlation there {np.median(r[:, 1]):.2f}, "
              f"at no shift {np.median(r[:, 2]):.2f}, shifted by the wind's travel downwind "
              f"{np.median(r[:, 3]):.2f} and upwind {np.median(r[:, 4]):.2f}")
    target.release()
    ctx.release()


if __name__ == "__main__":
    main()
