"""The error of spatial tiles (``export --tiles``) against the whole-forest
bake (a benchmark, not a test).

    .venv/bin/python benchmarks/bench_tiles.py [--trees 36] [--preset paper] [--seconds 5]
                                               [--cuts 2:0,2:1,2:2,4:1,4:2]

Bakes ``--forest N`` (default spacing, contact on, the paper's wind) in one
process, then with each ``TILES:HALO`` of ``--cuts`` (the tiles' tasks run
here one after another, as a cluster would run them), and prints per cut:
the halo trees, the trees simulated in all, the "edge" trees (those with a
touching neighbour in another tile), the worst tip error over the clip of
the edge trees (largest, median) and of the others, and the RMS over every
tip and frame; then the same forest with its first trunk turned by 1e-12
rad, for the forest's own sensitivity. The machine is printed first.
"""

from __future__ import annotations

import argparse

import numpy as np

from bench_core import machine
from treesway.export.distributed import distributed_bake, tile_split, touching_pairs
from treesway.export.motion import bake, plan
from treesway.scene import Scene
from treesway.scene.file import build_forest, forest_spec

FPS, WARMUP, SEED = 30.0, 1.0, 3


def tip_errors(model, got, ref) -> tuple[np.ndarray, np.ndarray]:
    """Each tree's worst tip error over the clip (n_tree,) and every tip's error (F, n_branch), m."""
    d = np.linalg.norm(got.world()[2] - ref.world()[2], axis=2)
    tree = np.asarray(model.branch_tree)
    return np.array([d[:, tree == k].max() for k in range(model.n_tree)]), d


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trees", type=int, default=36)
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--cuts", default="2:0,2:1,2:2,4:1,4:2", help="TILES:HALO,...")
    args = ap.parse_args()
    print(machine())
    m = build_forest(forest_spec(args.trees, args.preset, seed=0))
    pairs = touching_pairs(m)
    print(f"--forest {args.trees} ({args.preset}): {m.n_branch} branches, {len(pairs)} touching pairs; "
          f"{args.seconds:g} s at {FPS:g} fps after {WARMUP:g} s")
    ref = bake(Scene(m, seed=SEED), args.seconds, FPS, warmup_s=WARMUP)
    pl = plan(args.seconds, FPS, warmup_s=WARMUP)
    print("| tiles | halo | halo trees | trees simulated | edge trees | worst tip error, edge: largest / median "
          "| worst tip error, others | RMS |")
    print("|---|---|---|---|---|---|---|---|")
    for cut_arg in args.cuts.split(","):
        tiles, halo = (int(x) for x in cut_arg.split(":"))
        cut = tile_split(m, tiles, halo)
        got, info = distributed_bake(Scene(m, seed=SEED), pl, None, tiles=tiles, halo=halo)
        per_tree, d = tip_errors(m, got, ref)
        tile_of = {k: i for i, c in enumerate(cut) for k in c.own}
        edge = sorted({k for i, j in pairs.tolist() if tile_of[i] != tile_of[j] for k in (i, j)})
        inner = sorted(set(range(m.n_tree)) - set(edge))
        e = per_tree[edge] if edge else np.zeros(1)
        o = per_tree[inner] if inner else np.zeros(1)
        print(f"| {tiles} | {halo} | {info['halo_trees']} | {m.n_tree + info['halo_trees']} | {len(edge)} | "
              f"{100 * e.max():.1f} / {100 * np.median(e):.2f} cm | {100 * o.max():.2f} cm | "
              f"{100 * np.sqrt((d ** 2).mean()):.2f} cm |", flush=True)
    s = Scene(m, seed=SEED)
    s.state.u[0, 0] += 1e-12
    per_tree, d = tip_errors(m, bake(s, args.seconds, FPS, warmup_s=WARMUP), ref)
    print(f"the whole forest, its first trunk turned by 1e-12 rad: worst {100 * per_tree.max():.3f} cm, "
          f"RMS {100 * np.sqrt((d ** 2).mean()):.4f} cm")


if __name__ == "__main__":
    main()
