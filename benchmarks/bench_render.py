"""Render speed of the ``paper`` tree (1160 branches, 16,380 leaves),
simulation included, and of a 100-tree mixed forest, on whatever OpenGL this
machine gives (EGL).

Prints, for 1280x720 and 960x540 without MSAA, with leaf flutter in the
vertex shader (the default) and with ``--cpu-leaves`` (the CPU's leaf
transforms uploaded every frame), shadows on, and the shader flutter with
shadows off: frames per second of the whole frame
(simulation step + uploads + draw + read-back), the per-frame CPU time of the
simulation step and of the renderer's update (uploads, and the CPU flutter on
the CPU path); then the H.264 encoder's speed alone and the speed of a real
MP4 export (render + encode).

The forest (``--forest-only`` to run just it, ``--no-forest`` to skip it):
``examples/forest.toml``'s mix (60 % conifers, 40 % broadleaves, two birches)
grown to 100 trees on 115 x 115 m (the example's density), seen from its
``overview`` camera (the default for a scene of several trees) and from
``walk``, at 960x540 and 1280x720, with level of detail on (40 m) and off,
shadows on and off. A frame's render time is the renderer's update (uploads),
the draw (shadow map, flutter pass, frame) and the read-back; the scene is
stepped between frames (its leaves flutter, its branches sway) but the
simulation step, which belongs to the dynamics, is timed apart. Each row
also prints the median CPU time of a frame's rendering summed over all of
this process's threads (llvmpipe's included), which other programs on the
machine disturb far less than the frame rate, and the load average. Run::

    python benchmarks/bench_render.py [--frames N] [--samples S] [--only gpu|cpu]
                                      [--no-forest | --forest-only] [--forest-frames N]
                                      [--forest-cameras overview,walk]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from treesway.render.camera import camera_for
from treesway.render.context import create_headless_context, renderer_string
from treesway.render.gl import RenderTarget
from treesway.render.renderer import TreeRenderer
from treesway.render.video import Mp4Writer
from treesway.scene import Scene


def bench_size(ctx, size, frames, samples, cpu_leaves=False, shadows=True):
    scene = Scene.from_preset("paper", method="aero")
    r = TreeRenderer(ctx, scene.model, cpu_leaves=cpu_leaves, shadows=shadows)
    target = RenderTarget(ctx, size, samples)
    cam = camera_for(scene.model, "front")
    dt = 1 / 30
    for _ in range(10):  # warm up: JIT, shader compile
        scene.advance(dt)
        r.update(scene)
        target.clear()
        r.render(cam, target)
        target.read()
    sim, upd, cpu = [], [], []
    t0 = time.perf_counter()
    for _ in range(frames):
        a = time.perf_counter()
        scene.advance(dt)
        b = time.perf_counter()
        p = time.process_time()
        r.update(scene)
        c = time.perf_counter()
        sim.append(b - a)
        upd.append(c - b)
        target.clear()
        r.render(cam, target)
        target.read()
        cpu.append(time.process_time() - p)
    wall = time.perf_counter() - t0
    target.release()
    assert r.leaf_path == ("cpu" if cpu_leaves else "gpu"), r.leaf_path
    return frames / wall, 1e3 * float(np.median(sim)), 1e3 * float(np.median(upd)), 1e3 * float(np.median(cpu))


def bench_encode(size, frames):
    rng = np.random.default_rng(0)
    img = rng.integers(0, 255, (size[1], size[0], 3), dtype=np.uint8)
    img[:, : size[0] // 2] = (120, 170, 220)  # half flat, like sky
    with tempfile.TemporaryDirectory() as d:
        w = Mp4Writer(Path(d) / "e.mp4", 30, size)
        t0 = time.perf_counter()
        for _ in range(frames):
            w.write(img)
        w.close()
        return frames / (time.perf_counter() - t0)


def bench_export(ctx, size, seconds):
    from treesway.dynamics import DynamicsParams
    from treesway.render.headless import RenderSettings, render_video
    from treesway.trees.generate import preset
    from treesway.wind import WindParams

    with tempfile.TemporaryDirectory() as d:
        st = RenderSettings(seconds=seconds, size=size, warmup=0.5, progress=False)
        s = render_video(Path(d) / "x.mp4", preset("paper"), WindParams(), DynamicsParams(), 0, st, ctx=ctx)
    return s["fps"]


def forest_scene(count: int = 100):
    """The 100-tree mixed forest of the module docstring (the example's mix and density)."""
    import math
    from dataclasses import replace

    from treesway.scene.file import build_forest, load_scene

    spec = load_scene(Path(__file__).resolve().parent.parent / "examples" / "forest.toml")
    f = spec.forest
    n_forest = count - len(spec.trees)
    side = f.area[0] * math.sqrt(n_forest / f.count)
    spec = replace(spec, forest=replace(f, count=n_forest, area=(side, side)))
    # the hand-placed birches stand at the front edge of the larger forest
    shift = 0.5 * (side - f.area[1])
    spec = replace(spec, trees=tuple(replace(t, position=(t.position[0], t.position[1], t.position[2] + shift))
                                     for t in spec.trees))
    t0 = time.perf_counter()
    model = build_forest(spec)
    t_build = time.perf_counter() - t0
    scene = Scene(model, spec.wind_params(), seed=spec.seed)
    return scene, side, t_build


def bench_forest(ctx, scene, size, frames, lod_distance, shadows, camera_name, samples=0):
    from treesway.render.camera import resolve_camera

    t0 = time.perf_counter()
    r = TreeRenderer(ctx, scene.model, lod_distance=lod_distance, shadows=shadows)
    t_build = time.perf_counter() - t0
    target = RenderTarget(ctx, size, samples)
    cam = resolve_camera(scene, camera_name, size[0] / size[1])
    dt = 1 / 30
    times, cpus, sims = [], [], []
    for k in range(frames + 2):  # two to warm up (shader compile, first uploads)
        a = time.perf_counter()
        scene.advance(dt)
        b = time.perf_counter()
        cpu = time.process_time()
        r.update(scene)
        target.clear()
        r.render(cam, target)
        target.read()
        c = time.perf_counter()
        if k >= 2:
            sims.append(b - a)
            times.append(c - b)
            cpus.append(time.process_time() - cpu)
    target.release()
    detailed = int((r.last_fade < 1.0).sum())
    return 1.0 / float(np.median(times)), float(np.median(sims)), t_build, detailed, float(np.median(cpus))


def run_forest(ctx, frames: int, cameras=("overview", "walk")) -> None:
    scene, side, t_build = forest_scene()
    m = scene.model
    from treesway.scene.file import species_counts

    print(f"forest: {m.n_tree} trees ({', '.join(f'{k} {v}' for k, v in species_counts(m).items())}) on "
          f"{side:.0f} x {side:.0f} m, {m.n_branch:,} branches, {m.n_leaf:,} leaves (grown in {t_build:.1f} s)")
    for camera_name in cameras:
        for size in ((960, 540), (1280, 720)):
            for lod_distance in (40.0, None):
                for shadows in (True, False):
                    n = frames if lod_distance is not None else max(2, frames // 4)
                    fps, sim_s, build_s, detailed, cpu_s = bench_forest(ctx, scene, size, n, lod_distance,
                                                                        shadows, camera_name)
                    lod_label = "LOD 40 m" if lod_distance is not None else "no LOD  "
                    print(f"forest {camera_name:8s} {size[0]}x{size[1]} {lod_label} shadows "
                          f"{'on ' if shadows else 'off'}: {fps:6.2f} frames/s rendered, {cpu_s * 1e3:5.0f} ms CPU "
                          f"a frame ({detailed:3d} trees in detail; renderer built in {build_s:.1f} s; simulation "
                          f"step {sim_s * 1e3:.0f} ms/frame apart; load {os.getloadavg()[0]:.1f})", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=90)
    ap.add_argument("--samples", type=int, default=0)
    ap.add_argument("--only", choices=("gpu", "cpu"), default=None,
                    help="only the shader flutter (gpu) or only the --cpu-leaves rows (cpu)")
    ap.add_argument("--no-export", action="store_true", help="skip the encoder and MP4 export rows")
    ap.add_argument("--no-forest", action="store_true", help="skip the 100-tree forest")
    ap.add_argument("--forest-only", action="store_true", help="only the 100-tree forest")
    ap.add_argument("--forest-frames", type=int, default=12, help="frames per forest row (a quarter without LOD)")
    ap.add_argument("--forest-cameras", default="overview,walk", help="cameras of the forest rows (default both)")
    a = ap.parse_args()
    ctx = create_headless_context()
    print(f"GL renderer: {renderer_string(ctx)}")
    print(f"CPU cores: {os.cpu_count()}")
    if not a.no_forest:
        run_forest(ctx, a.forest_frames, tuple(a.forest_cameras.split(",")))
    if a.forest_only:
        return
    paths = [p for p in ("gpu", "cpu") if a.only in (None, p)]
    for size in ((1280, 720), (960, 540)):
        for path, shadows in [(p, True) for p in paths] + ([("gpu", False)] if "gpu" in paths else []):
            fps, sim_ms, upd_ms, cpu_ms = bench_size(ctx, size, a.frames, a.samples, cpu_leaves=path == "cpu",
                                                     shadows=shadows)
            label = "shader flutter" if path == "gpu" else "--cpu-leaves  "
            print(f"paper tree {size[0]}x{size[1]} samples={a.samples} {label} shadows {'on ' if shadows else 'off'}: "
                  f"{fps:6.1f} frames/s (simulation {sim_ms:.2f} + renderer update {upd_ms:.2f} = "
                  f"{sim_ms + upd_ms:.2f} ms/frame CPU, medians; rendering {cpu_ms:.0f} ms CPU a frame, all "
                  f"threads; load {os.getloadavg()[0]:.1f})", flush=True)
    if a.no_export:
        return
    print(f"H.264 encode alone 1280x720 (PyAV, veryfast): {bench_encode((1280, 720), 60):6.1f} frames/s")
    print(f"MP4 export 1280x720 (render + encode): {bench_export(ctx, (1280, 720), 3.0):6.1f} frames/s")


if __name__ == "__main__":
    main()
