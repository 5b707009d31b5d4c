"""Speed of the distributed bake (``treesway export --workers N``) against the
single-process bake, in the same run.

    .venv/bin/python benchmarks/bench_distributed.py [--trees 16] [--preset paper] [--seconds 5] [--fps 30]
                                                     [--workers 1 2] [--repeat 2] [--collisions on|off]
                                                     [--spacing M] [--sharded] [--scheduler ADDRESS]
                                                     [--out DIR]

Builds ``--trees`` trees of one preset (each its own tree seed, as
``--forest N``), then bakes the clip (leaf angles included, as a .glb export
needs them): once in this process, then on a local Dask cluster of each
worker count (one thread per worker; the cluster is started and its workers'
kernels loaded before the clock starts). Prints the machine, its load, and
for each run the wall time, the worker time and the speed-up over one worker
and over the single process. The machine is shared: rerun when it matters.

With branch contact (the default) trees whose crowns can touch are baked in
one task (docs/distributed.md): at the default 6 m spacing the paper trees'
crowns interlock and the whole forest is one group, one task, so a second
worker has nothing to do. ``--collisions off`` (every tree its own group) or
a wider ``--spacing`` measure how the bake scales when it can split.

``--sharded`` measures the export the tasks write themselves instead
(``treesway export -o NAME/``, :func:`treesway.export.shards.write_folder`):
bake and .glb files per individual, in this process (the tasks one after
another) and on each cluster, with the tasks' wall and CPU time, the bytes
the client received from the tasks, the client's own peak memory and the
throughput in trees per second. The forest is baked as the command line
bakes a ``--forest N``: from its spec (:class:`treesway.export.recipe.SpecScene`:
the client sums the trees up one at a time, the tasks carry the trees'
recipe and the workers grow them; in the Scene's default wind, as the
other runs), the summing up inside the wall time; the
client's peak memory (tracemalloc) is counted from before the scene is
made, and beside it the model path's (the forest built on the client, the
Scene made from it and its arrays sliced into the tasks), also from before
the forest is built, and the spec path's with the trees summed up on the
workers (``SpecScene(spec, client=client)``, the client growing none). On a machine shared with other work the
wall times follow the cores left over; the CPU time says whether a second
worker adds work. ``--scheduler`` adds a run on an existing cluster (``dask
scheduler`` / ``dask worker``), ``--out DIR`` puts the folders in ``DIR``
(for a cluster: on a file system every worker sees at the same path).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

from treesway.dynamics import DynamicsParams
from treesway.export.distributed import distributed_bake, interaction_groups, open_client
from treesway.export.motion import bake, plan
from treesway.scene import Scene
from treesway.scene.file import build_forest, forest_spec


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trees", type=int, default=16)
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--warmup", type=float, default=2.0)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--collisions", choices=["on", "off"], default="on",
                    help="branch-branch contact (default on: trees that can touch go in one task)")
    ap.add_argument("--spacing", type=float, default=None, help="least distance between trunks, m (default 6)")
    ap.add_argument("--sharded", action="store_true", help="measure -o NAME/ (the tasks bake and write the files)")
    ap.add_argument("--scheduler", default=None, help="with --sharded: also run on this existing Dask cluster")
    ap.add_argument("--out", default=None, help="with --sharded: where the folders go (default a temporary folder; "
                    "for --scheduler one that every worker sees at the same path)")
    args = ap.parse_args()
    dyn = DynamicsParams(collisions=args.collisions == "on")
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, Python "
          f"{sys.version.split()[0]}; load average {os.getloadavg()[0]:.1f} (shared machine: timings are noisy)")
    t0 = time.perf_counter()
    spec = forest_spec(args.trees, args.preset, spacing=args.spacing, seed=0)
    model = build_forest(spec)
    groups = interaction_groups(model) if dyn.collisions else [[t] for t in range(model.n_tree)]
    print(f"{model.n_tree} {args.preset} trees, {model.n_branch} branches, {model.n_leaf} leaves "
          f"(built in {time.perf_counter() - t0:.1f} s); {args.seconds:g} s at {args.fps:g} fps after "
          f"{args.warmup:g} s of warm-up; contact {args.collisions}: {len(groups)} group(s) that cannot "
          f"touch, the largest of {max(len(g) for g in groups)} trees")
    n_tree = model.n_tree
    pl = plan(args.seconds, args.fps, warmup_s=args.warmup)
    bake(Scene(build_forest(forest_spec(2, "small", seed=0))), 0.2, args.fps, warmup_s=0.0)  # kernels compiled
    if args.sharded:
        del model  # the sharded runs build what they need, the client's memory counted from nothing
        return sharded(args, spec, n_tree, dyn, pl)
    single = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        bake(Scene(model, dynamics=dyn), args.seconds, args.fps, warmup_s=args.warmup)
        single.append(time.perf_counter() - t0)
    base = min(single)
    print("\n| bake | wall, s (best of runs) | worker time, s | tasks | bytes received | speed-up vs 1 worker | "
          "vs one process |")
    print("|---|---|---|---|---|---|---|")
    print(f"| one process | {base:.1f} ({', '.join(f'{t:.1f}' for t in single)}) | | | | | 1.00 |")
    one_worker = None
    for n in args.workers:
        t0 = time.perf_counter()
        client, cluster = open_client(n)
        try:
            distributed_bake(Scene(build_forest(forest_spec(2, "small", seed=0))), plan(0.2, args.fps, warmup_s=0.0),
                             client)  # every worker's kernels loaded
            start = time.perf_counter() - t0
            walls, info = [], {}
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                _, info = distributed_bake(Scene(model, dynamics=dyn), pl, client)
                walls.append(time.perf_counter() - t0)
        finally:
            client.close()
            cluster.close()
        best = min(walls)
        one_worker = one_worker or best
        print(f"| {n} worker{'s' if n > 1 else ''} | {best:.1f} ({', '.join(f'{t:.1f}' for t in walls)}) | "
              f"{info['worker_s']:.1f} | {info['tasks']} | {info['bytes_received'] / 1e6:.0f} MB | "
              f"{one_worker / best:.2f} | {base / best:.2f} |")
        print(f"  (cluster of {n} started and warmed in {start:.1f} s, not counted)")
    return 0


def sharded(args, spec, n_tree: int, dyn, pl) -> int:
    """The tasks bake and write one .glb per individual (``-o NAME/``), from the spec."""
    import gc
    import tempfile
    import tracemalloc
    from pathlib import Path

    from treesway.export.recipe import SpecScene
    from treesway.export.shards import write_folder
    from treesway.wind import WindParams

    small = SpecScene(forest_spec(2, "small", seed=0))

    def spec_scene():  # the Scene's default wind, as the model path's
        return SpecScene(spec, wind=WindParams(), dynamics=dyn)

    def model_scene():
        return Scene(build_forest(spec), dynamics=dyn)

    def peak_of(make, out, client) -> int:
        """The client's tracemalloc peak over making the scene and writing the folder, bytes."""
        gc.collect()
        tracemalloc.start()
        try:
            write_folder(make(), pl, out, client=client)
            return tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    print(f"\n-o NAME/ (bake and write one .glb per individual), {n_tree} trees, from the spec (as --forest "
          f"{n_tree}); load average before: {' '.join(f'{v:.1f}' for v in os.getloadavg())}")
    print("\n| run | wall, s (best of runs) | worker time, s (CPU) | tasks | bytes received by the client | "
          "client's peak memory, spec path (tracemalloc, from before the scene) | the same, the trees summed up on "
          "the workers | the model path's | trees/s | speed-up vs 1 worker |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    runs: list[tuple[str, int | str | None]] = [("one process", None), *((f"{n} worker{'s' if n > 1 else ''}", n)
                                                                        for n in args.workers)]
    if args.scheduler:
        runs.append((f"cluster at {args.scheduler}", args.scheduler))
    one_worker = None
    with tempfile.TemporaryDirectory(dir=args.out) as d:
        for label, how in runs:
            client = cluster = None
            t0 = time.perf_counter()
            if how is not None:
                client, cluster = open_client(how, None) if isinstance(how, int) else open_client(None, how)
            try:
                write_folder(small, plan(0.2, args.fps, warmup_s=0.0), Path(d) / "warm/", client=client)
                start = time.perf_counter() - t0
                walls, ran = [], {}
                for i in range(args.repeat):
                    t0 = time.perf_counter()
                    res = write_folder(spec_scene(), pl, Path(d) / f"{label[:1]}{i}/", client=client)
                    walls.append(time.perf_counter() - t0)
                    if walls[-1] == min(walls):
                        ran = res.ran  # the best run's
                # the client's own memory over one more run of each path (not timed)
                peak = peak_of(spec_scene, Path(d) / f"{label[:1]}m/", client)
                summed_there = None if client is None else peak_of(
                    lambda c=client: SpecScene(spec, wind=WindParams(), dynamics=dyn, client=c),
                    Path(d) / f"{label[:1]}w/", client)
                model_peak = peak_of(model_scene, Path(d) / f"{label[:1]}n/", client)
                same = all((Path(d) / f"{label[:1]}m" / f).read_bytes() == (Path(d) / f"{label[:1]}n" / f).read_bytes()
                           for f in os.listdir(Path(d) / f"{label[:1]}m"))
            finally:
                if client is not None:
                    client.close()
                if cluster is not None:
                    cluster.close()
            best = min(walls)
            there = ("" if summed_there is None else
                     f"{summed_there / 1e6:.2f} MB ({summed_there / 1e3 / n_tree:.0f} kB a tree)")
            if how == 1:
                one_worker = best
            vs = f"{one_worker / best:.2f}" if one_worker and how not in (None,) else ""
            print(f"| {label} | {best:.1f} ({', '.join(f'{t:.1f}' for t in walls)}) | {ran['worker_s']:.1f} "
                  f"({ran['worker_cpu_s']:.1f}) | "
                  f"{ran['tasks']} | {ran['bytes_received']} ({ran['bytes_received'] / n_tree:.0f} a tree) | "
                  f"{peak / 1e6:.1f} MB ({peak / 1e3 / n_tree:.0f} kB a tree) | "
                  f"{there} | {model_peak / 1e6:.1f} MB "
                  f"({model_peak / 1e3 / n_tree:.0f} kB a tree) | {n_tree / best:.2f} | {vs} |")
            if how is not None:
                print(f"  (cluster started and warmed in {start:.1f} s, not counted)")
            if not same:
                print("  the spec path's files differ from the model path's!")
    print(f"load average after: {' '.join(f'{v:.1f}' for v in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
