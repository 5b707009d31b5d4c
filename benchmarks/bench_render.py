"""Render speed of the ``paper`` tree (1160 branches, 16,380 leaves),
simulation included, on whatever OpenGL this machine gives (EGL).

Prints, for 1280x720 and 960x540 without MSAA: frames per second of the
whole frame (simulation step + uploads + draw + read-back), the per-frame CPU
time of simulation + uploads, the H.264 encoder's speed alone, and the speed
of a real MP4 export (render + encode). Run::

    python benchmarks/bench_render.py [--frames N] [--samples S]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from treesway.render.camera import camera_for
from treesway.render.context import create_headless_context, renderer_string
from treesway.render.renderer import RenderTarget, TreeRenderer
from treesway.render.video import Mp4Writer
from treesway.scene import Scene


def bench_size(ctx, size, frames, samples):
    scene = Scene.create("paper", method="aero")
    r = TreeRenderer(ctx, scene.model)
    target = RenderTarget(ctx, size, samples)
    cam = camera_for(scene.model, "front")
    dt = 1 / 30
    for _ in range(10):  # warm up: JIT, shader compile
        scene.advance(dt)
        r.update(scene)
        target.clear()
        r.render(cam, target)
        target.read()
    cpu = []
    t0 = time.perf_counter()
    for _ in range(frames):
        a = time.perf_counter()
        scene.advance(dt)
        r.update(scene)
        cpu.append(time.perf_counter() - a)
        target.clear()
        r.render(cam, target)
        target.read()
    wall = time.perf_counter() - t0
    target.release()
    return frames / wall, 1e3 * float(np.median(cpu))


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
    from treesway.generate import preset
    from treesway.render.headless import RenderSettings, render_video
    from treesway.wind import WindParams

    with tempfile.TemporaryDirectory() as d:
        st = RenderSettings(seconds=seconds, size=size, warmup=0.5, progress=False)
        s = render_video(Path(d) / "x.mp4", preset("paper"), WindParams(), DynamicsParams(), 0, st, ctx=ctx)
    return s["fps"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=90)
    ap.add_argument("--samples", type=int, default=0)
    a = ap.parse_args()
    ctx = create_headless_context()
    print(f"GL renderer: {renderer_string(ctx)}")
    for size in ((1280, 720), (960, 540)):
        fps, cpu_ms = bench_size(ctx, size, a.frames, a.samples)
        print(f"paper tree {size[0]}x{size[1]} samples={a.samples}: {fps:6.1f} frames/s "
              f"(simulation + uploads {cpu_ms:.2f} ms/frame, median)")
    print(f"H.264 encode alone 1280x720 (PyAV, veryfast): {bench_encode((1280, 720), 60):6.1f} frames/s")
    print(f"MP4 export 1280x720 (render + encode): {bench_export(ctx, (1280, 720), 3.0):6.1f} frames/s")


if __name__ == "__main__":
    main()
