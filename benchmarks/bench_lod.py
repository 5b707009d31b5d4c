"""Motion level of detail: what a reduced skeleton costs and what it changes
(a benchmark, not a test).

Prints, with the machine and library versions:

1. for each species (and the paper tree): the branches stepped at 1, 2 and 3
   twig generations off, and how far the first five whole-tree modes moved
   (``trees.modes.whole_tree_modes`` of the reduced against the full tree);
2. the same tree in a fresh breeze, full and reduced in the same wind, after
   a 2 s warm-up: the sway (rms about the mean) of the limbs' tips (depth <=
   3) and of the terminal twigs' tips, the twigs' mean displacement shift,
   and the rms difference of the same tips at the same instants (the error
   of the reduced motion, as ``--max-joints`` reports a bake's);
3. ``simulate --forest N`` (paper trees, default physics: ``full``, contact
   on, the paper's wind) and a mixed forest of the example's species mix:
   real-time factor full against 1, 2 and 3 generations off, interleaved in
   one process (the ratio of the same run is the number to track).

4. with ``--thousand N`` (default 0: not run; it needs about 11 GB at N =
   1000): the issue's 1,000-tree forest, ``examples/forest.toml`` grown to N
   trees at the example's density (its two birches and N - 2 trees of its
   60 % conifer / 40 % broadleaf mix, its moderate breeze), default physics
   (``full``, contact on), every tree reduced by 5 and by 4 twig generations:
   ``simulate``'s own run (``run_summary``: the terminal tips' statistics
   every frame), 10 s after 2 s, best of ``--repeat``; the process's peak
   memory and the time to grow the forest.

Run: ``.venv/bin/python benchmarks/bench_lod.py [--quick] [--forest N] [--mixed N] [--thousand N]``
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from bench_core import load, machine
from treesway.cli import options
from treesway.cli.main import build_parser
from treesway.cli.simulate import run_summary
from treesway.scene import Scene
from treesway.scene import file as scenefile
from treesway.trees.lod import reduce
from treesway.trees.modes import whole_tree_modes
from treesway.trees.presets import make_tree
from treesway.wind import named_wind

SPECIES = ("paper", "broadleaf", "birch", "beech", "conifer", "sapling")


def modes_table(levels: tuple[int, ...]) -> None:
    print("[1] branches stepped and the first five whole-tree modes (reduced / full - 1)")
    for name in SPECIES:
        m = make_tree(name)
        full = np.array([d["frequency_hz"] for d in whole_tree_modes(m, 5)])
        cells = []
        for lv in levels:
            r = reduce(m, lv)
            f = np.array([d["frequency_hz"] for d in whole_tree_modes(r.model, 5)])
            cells.append(f"{lv}: {r.model.n_branch:5d} br, modes {100 * np.abs(f / full - 1).max():4.1f} %")
        print(f"  {name:10s} {m.n_branch:5d} br, f1 {full[0]:.3f} Hz | " + " | ".join(cells))


def motion_table(levels: tuple[int, ...], seconds: float) -> None:
    print(f"[2] sway in a fresh breeze, {seconds:g} s after 2 s, the same wind: full -> reduced")
    for name in SPECIES:
        m = make_tree(name)
        tips = {}
        for lv in (0, *levels):
            scene = Scene(m, wind=named_wind("fresh breeze"), motion_lod=True if lv else None, lod_levels=max(lv, 1))
            rec = []
            for k in range(int(round((2.0 + seconds) * 30))):
                scene.advance(1 / 30)
                if k >= 60:
                    rec.append(scene.state.tip.copy())
            tips[lv] = np.array(rec)

        def rms(x):
            return float(np.sqrt(((x - x.mean(0)) ** 2).sum(2).mean()))

        limbs, twigs = np.flatnonzero(m.branch_depth <= 3), m.terminal
        cells = []
        for lv in levels:
            a, b = tips[0], tips[lv]
            diff = float(np.sqrt(((a[:, twigs] - b[:, twigs]) ** 2).sum(2).mean()))
            shift = float(np.linalg.norm(a[:, twigs].mean(0) - b[:, twigs].mean(0), axis=1).mean())
            cells.append(f"{lv}: limbs {100 * rms(b[:, limbs]):.1f}, twigs {100 * rms(b[:, twigs]):.1f} cm, "
                         f"shift {100 * shift:.1f}, diff {100 * diff:.1f} cm")
        print(f"  {name:10s} full: limbs {100 * rms(tips[0][:, limbs]):.1f}, twigs {100 * rms(tips[0][:, twigs]):.1f}"
              " cm | " + " | ".join(cells))


def speed_table(spec, label: str, levels: tuple[int, ...], seconds: float, repeat: int) -> None:
    model = scenefile.build_forest(spec)
    # the command line's wind: the scene's, else simulate's default (the paper's speed, atmospheric)
    wind = spec.wind_params() if spec.wind else options.wind_from_args(build_parser().parse_args(["simulate"]))
    best: dict[int, float] = {}
    branches: dict[int, int] = {}
    for _ in range(repeat):
        for lv in (0, *levels):
            scene = Scene(model, wind, seed=0, motion_lod=True if lv else None, lod_levels=max(lv, 1))
            r = run_summary(scene, seconds, 1 / 30, warmup=1.0, progress=False)
            best[lv] = max(best.get(lv, 0.0), r["realtime_factor"])
            branches[lv] = scene.sim.model.n_branch
    cells = [f"{lv}: {best[lv]:.2f}x ({branches[lv]} br, {best[lv] / best[0]:.2f} of full's)" for lv in levels]
    print(f"  {label}: full {best[0]:.2f}x ({branches[0]} br) | " + " | ".join(cells) + f"; {load()}")


def thousand_table(n: int, repeat: int) -> None:
    """Section 4: ``examples/forest.toml`` grown to ``n`` trees at its density, reduced."""
    import dataclasses
    import resource

    spec = scenefile.load_scene(Path(__file__).resolve().parent.parent / "examples" / "forest.toml")
    f = spec.forest
    assert f is not None
    grow = ((n - len(spec.trees)) / f.count) ** 0.5  # the same trees per square metre
    spec = dataclasses.replace(spec, name=f"mixed forest {n}", forest=dataclasses.replace(
        f, count=n - len(spec.trees), area=(f.area[0] * grow, f.area[1] * grow)))
    t0 = time.perf_counter()
    model = scenefile.build_forest(spec)
    built = time.perf_counter() - t0
    print(f"[4] {model.n_tree} trees ({model.n_branch:,} branches, {model.n_leaf:,} leaves) on "
          f"{spec.forest.area[0]:.0f} m square, grown in {built:.0f} s; {spec.wind['name']}, full model, contact on; "
          "simulate's run, 10 s after 2 s")
    for lv in (5, 4):
        best = 0.0
        for _ in range(repeat):
            scene = Scene(model, spec.wind_params(), seed=spec.seed, motion_lod=True, lod_levels=lv)
            r = run_summary(scene, 12.0, 1 / 30, warmup=2.0, progress=False)
            best = max(best, r["realtime_factor"])
            stepped = scene.sim.model.n_branch
            del scene
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
        print(f"  {lv} generations off: {best:.2f}x real time ({stepped:,} of {model.n_branch:,} branches stepped); "
              f"peak memory so far {peak:.1f} GB; {load()}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs, one repeat")
    ap.add_argument("--forest", type=int, default=100, help="paper trees in the forest (default 100)")
    ap.add_argument("--mixed", type=int, default=300, help="trees of the mixed forest (default 300)")
    ap.add_argument("--thousand", type=int, default=0, metavar="N",
                    help="also section 4: examples/forest.toml grown to N trees (default 0: not run; 1000 takes "
                         "about 11 GB)")
    ap.add_argument("--only", type=int, default=0, metavar="K", help="run section K alone (default: all)")
    args = ap.parse_args()
    print(machine())
    levels = (1, 2, 3)
    t0 = time.perf_counter()
    run = (lambda k: args.only in (0, k))  # noqa: E731
    if run(1):
        modes_table(levels)
    if run(2):
        motion_table(levels, 4.0 if args.quick else 10.0)
    seconds, repeat = (4.0, 1) if args.quick else (10.0, 2)
    if run(3):
        print(f"[3] real-time factor, {seconds:g} s after 1 s at 1/30 s, best of {repeat}")
        speed_table(scenefile.forest_spec(args.forest, "paper"), f"--forest {args.forest} (paper)", levels, seconds,
                    repeat)
        side = scenefile.default_forest_side(args.mixed, 6.0) * 1.6
        mixed = scenefile.SceneSpec(name="mixed", wind={"name": "moderate breeze"}, forest=scenefile.ForestSpec(
            count=args.mixed, species=(("conifer", 0.6), ("broadleaf", 0.4)), area=(side, side), seed=1))
        speed_table(mixed, f"{args.mixed} mixed (60 % conifer, {side:.0f} m square, moderate breeze)", levels,
                    seconds, repeat)
    if args.thousand and run(4):
        thousand_table(args.thousand, repeat)
    print(f"took {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
