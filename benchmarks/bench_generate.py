"""Speed of the tree generator (a benchmark, not a test).

Prints, with the machine and library versions, on one core:

1. the time to generate 100 ``paper`` trees (tree seeds 0-99: 1160 branches,
   16,380 leaves each), trees per second, and the same for the generator as
   first written (``treesway.trees.reference.generate_tree_reference``: a loop over
   forks and one over leaves) on the first few seeds, measured in the same
   run; the ratio is the number to track. Wall-clock and CPU time of this
   process are both shown: on a shared machine the wall clock also counts
   the time other processes held the core;
2. trees per second for every species preset.

Run: ``.venv/bin/python benchmarks/bench_generate.py [--old N] [--trees N]``
(``--old 100`` times the old path on all 100 seeds: minutes).
"""

from __future__ import annotations

import argparse
import os

for _var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core

import time  # noqa: E402

from bench_core import machine  # noqa: E402
from treesway.trees import generate  # noqa: E402
from treesway.trees.reference import generate_tree_reference  # noqa: E402


def time_trees(fn, params, seeds, name: str) -> tuple[float, float]:
    """Wall and CPU seconds to generate one tree per seed."""
    t0, c0 = time.perf_counter(), time.process_time()
    for s in seeds:
        fn(params, seed=s, name=name)
    return time.perf_counter() - t0, time.process_time() - c0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trees", type=int, default=100, help="paper trees to time with the vectorised generator")
    ap.add_argument("--old", type=int, default=5, help="paper trees to time with the old generator (slow)")
    args = ap.parse_args()
    print(machine())
    print("one core (NUMBA_NUM_THREADS=1, BLAS threads 1); wall-clock times, shared machine: expect noise")
    paper = generate.PRESET_PARAMS["paper"]
    generate.generate_tree(paper, seed=0, name="paper")  # compile / load the draw kernel
    new, new_cpu = time_trees(generate.generate_tree, paper, range(args.trees), "paper")
    old, old_cpu = time_trees(generate_tree_reference, paper, range(args.old), "paper")
    per_new, per_old = new / args.trees, old / max(args.old, 1)
    cpu_new, cpu_old = new_cpu / args.trees, old_cpu / max(args.old, 1)
    print(f"\npaper tree (1160 branches, 546 terminals, 16,380 leaves), seeds 0-{args.trees - 1}:")
    print(f"  vectorised        {args.trees:3d} trees: wall {new:7.2f} s ({1 / per_new:6.1f} trees/s), "
          f"CPU {new_cpu:7.2f} s ({cpu_new * 1e3:6.1f} ms/tree)")
    print(f"  as first written  {args.old:3d} trees: wall {old:7.2f} s ({1 / per_old:6.2f} trees/s), "
          f"CPU {old_cpu:7.2f} s ({cpu_old * 1e3:6.1f} ms/tree)")
    print(f"  ratio {per_old / per_new:.0f}x wall, {cpu_old / cpu_new:.0f}x CPU; 100 trees: "
          f"{per_new * 100:.2f} s wall, {cpu_new * 100:.2f} s CPU (goal: at most 5 s; "
          f"as first written {per_old * 100:.0f} s)")
    names = [n for n in generate.PRESET_PARAMS if n != "paper"]
    if names:
        print("\nother presets (10 seeds each):")
    for name in names:
        p = generate.PRESET_PARAMS[name]
        m = generate.generate_tree(p, seed=0, name=name)
        dt = time_trees(generate.generate_tree, p, range(10), name)[0] / 10
        print(f"  {name:12s} {m.n_branch:6d} branches {m.n_leaf:7d} leaves   {1 / dt:7.1f} trees/s   "
              f"{dt * 1e3:7.1f} ms/tree")


if __name__ == "__main__":
    main()
