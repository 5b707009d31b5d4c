"""Size and time of a forest exported as one skinned .glb.

    .venv/bin/python benchmarks/bench_forest_export.py [--trees 100] [--individuals 5] [--preset paper]
                                                        [--seconds 10] [--fps 30] [--max-joints 256]

Builds a scene of ``--trees`` trees of one preset on a grid, drawn from
``--individuals`` tree seeds (copies of one individual share their meshes
in the .glb; ``--individuals 0``: every tree its own seed, like ``--forest
N``), bakes ``--seconds`` at ``--fps`` and writes the .glb with the export
defaults. Prints the machine, the bake and export times, the file size and
its parts (meshes, animation). Timings are wall-clock and CPU (this
process, all its threads) with the load average at the start, and the
process's peak resident memory: on a shared machine the CPU time is the
better figure.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from treesway.export.glb import glb_bytes
from treesway.export.motion import bake
from treesway.export.options import GltfOptions
from treesway.model import forest
from treesway.scene import Scene
from treesway.trees.presets import make_tree


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trees", type=int, default=100)
    ap.add_argument("--individuals", type=int, default=5)
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--max-joints", type=int, default=256)
    ap.add_argument("--spacing", type=float, default=8.0)
    args = ap.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} CPUs, Python {sys.version.split()[0]}")
    n = args.trees
    seeds = [k % args.individuals if args.individuals > 0 else k for k in range(n)]
    t0 = time.perf_counter()
    kinds = {s: make_tree(args.preset, seed=s) for s in sorted(set(seeds))}
    side = int(np.ceil(np.sqrt(n)))
    offsets = np.array([[(k % side) * args.spacing, 0.0, (k // side) * args.spacing] for k in range(n)])
    yaw = np.random.default_rng(0).uniform(0, 2 * np.pi, n)
    model = forest([kinds[s] for s in seeds], offsets, yaw=yaw, name=f"{args.preset}-{n}")
    print(f"{n} trees ({len(kinds)} individuals), {model.n_branch} branches, {model.n_leaf} leaves; "
          f"built in {time.perf_counter() - t0:.1f} s")
    t0, c0, load = time.perf_counter(), time.process_time(), os.getloadavg()[0]
    motion = bake(Scene(model), args.seconds, args.fps, warmup_s=2.0)
    print(f"bake {args.seconds:g} s at {args.fps:g} fps ({motion.n_frames} frames): {time.perf_counter() - t0:.1f} s "
          f"wall, {time.process_time() - c0:.1f} s CPU (load {load:.2f})")
    t0, c0, load = time.perf_counter(), time.process_time(), os.getloadavg()[0]
    data, st = glb_bytes(motion, GltfOptions(max_joints=args.max_joints))
    dt = time.perf_counter() - t0
    print(f"export: {dt:.1f} s wall, {time.process_time() - c0:.1f} s CPU (load {load:.2f}); peak memory "
          f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6:.2f} GB")
    import pygltflib

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "forest.glb"
        p.write_bytes(data)
        doc = pygltflib.GLTF2().load(str(p))
    anim_views = {doc.accessors[s.output].bufferView for s in doc.animations[0].samplers}
    anim_bytes = sum(doc.bufferViews[v].byteLength for v in anim_views)
    print(f"glb: {len(data) / 1e6:.1f} MB ({len(data)} bytes) in {dt:.1f} s; {len(doc.meshes)} meshes, "
          f"{len(doc.skins)} skins, joints per tree {min(st.n_joints)}-{max(st.n_joints)}; "
          f"animation {anim_bytes / 1e6:.1f} MB, the rest (meshes, textures) {(len(data) - anim_bytes) / 1e6:.1f} MB; "
          f"tip error RMS {st.tip_error_rms_cm:.2f} cm, max {st.tip_error_max_cm:.2f} cm")
    return 0


if __name__ == "__main__":
    sys.exit(main())
