"""The ``treesway`` command: parse, build parameters, call the library.

Core commands (``info``, ``simulate``) live here; the render, analysis and
export packages register their own commands through a light ``command``
module each (``add_parser(subparsers)``), so parsing never loads GL, plots or
glTF.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import sys
import time
from collections.abc import Sequence

import numpy as np

from . import __version__, options, validate
from .contacts import rest_overlaps
from .validate import ParameterError, SimulationError

EXIT_SIMULATION_FAILED = 3

COMMAND_MODULES = ("treesway.render.command", "treesway.analysis.command", "treesway.export.command")


# ---------------------------------------------------------------------------
# info
# ---------------------------------------------------------------------------


def tree_info(model, fix_roots: bool = True) -> dict:
    """Counts, size, mass and natural frequencies of a tree (see ``treesway info``)."""
    roots = model.roots
    limbs = np.flatnonzero(np.isin(model.branch_parent, roots)) if fix_roots else roots
    f = model.branch_frequency_hz
    term = model.terminal
    over = rest_overlaps(model)
    return {
        "name": model.name,
        "n_branches": model.n_branch,
        "n_terminal": int(term.size),
        "n_leaves": model.n_leaf,
        "n_planes": model.n_plane,
        "depth": model.n_level,
        "height_m": float(model.branch_tip[:, 1].max() - model.branch_base[:, 1].min()),
        "mass_kg": float(model.branch_mass.sum() + model.branch_leaf_mass.sum()),
        "leaf_area_m2": float(model.leaf_area.sum()),
        "trunk_diameter_m": float(2 * model.branch_radius[roots].max()),
        # first natural frequency of the main limbs: the lowest among them
        "limb_frequency_hz": float(f[limbs].min()) if limbs.size else float("nan"),  # null in JSON
        # a typical terminal branch with its leaves: the median over terminals
        "twig_frequency_hz": float(np.median(f[term])),
        "trunk_fixed": bool(fix_roots),
        # branch pairs whose capsules overlap at rest: branch-branch contact leaves them out
        "overlapping_pairs_at_rest": int(over.shape[0]),
        # of them, pairs of two trees (neighbouring crowns that interlock)
        "overlapping_pairs_between_trees_at_rest": int(np.count_nonzero(
            model.branch_tree[over[:, 0]] != model.branch_tree[over[:, 1]])),
    }


def cmd_info(args: argparse.Namespace) -> int:
    model = options.tree_from_args(args)
    spec = options.scene_from_args(args)
    sway = bool(args.sway_trunk or (spec is not None and spec.dynamics.get("sway_trunk", False)))
    info = tree_info(model, fix_roots=not sway)
    if spec is not None or model.n_tree > 1:
        from .scenefile import species_counts

        info["n_trees"] = model.n_tree
        info["species"] = species_counts(model)
    if args.json:
        clean = {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in info.items()}
        print(json.dumps(clean, indent=2))
    else:
        limb_what = "main limbs (trunk fixed)" if info["trunk_fixed"] else "trunk (swaying)"
        print(f"{'forest' if info.get('n_trees', 1) > 1 else 'tree':16s}{info['name']}")
        if "n_trees" in info:
            kinds = ", ".join(f"{n} {k}" for k, n in info["species"].items())
            print(f"trees           {info['n_trees']}: {kinds}")
        print(f"branches        {info['n_branches']} ({info['n_terminal']} terminal), depth {info['depth']}")
        print(f"leaves          {info['n_leaves']} on {info['n_planes']} cluster planes, "
              f"{info['leaf_area_m2']:.1f} m^2")
        print(f"height          {info['height_m']:.2f} m, trunk diameter {info['trunk_diameter_m'] * 100:.1f} cm")
        print(f"mass            {info['mass_kg']:.1f} kg")
        print(f"first frequency {info['limb_frequency_hz']:.2f} Hz {limb_what}, "
              f"{info['twig_frequency_hz']:.2f} Hz typical terminal branch with leaves")
        n_over = info["overlapping_pairs_at_rest"]
        n_between = info["overlapping_pairs_between_trees_at_rest"]
        between = ""
        if n_between:
            between = (f", {'all' if n_between == n_over else n_between} between neighbouring trees whose crowns "
                       "interlock (a wider forest.min_spacing keeps them apart)")
        print(f"at rest         {n_over} branch pair{'' if n_over == 1 else 's'} overlapping"
              + (f" (left out of branch-branch contact){between}" if n_over else ""))
    return 0


# ---------------------------------------------------------------------------
# simulate
# ---------------------------------------------------------------------------


MIN_MEASURED_FRAMES = 2
"""``simulate`` measures at least this many frames after the warm-up (an RMS about the mean needs two)."""


def frames_of_run(seconds: float, dt: float, warmup: float | None = None) -> tuple[int, int]:
    """(frames in all, warm-up frames) of ``simulate``; ParameterError when
    fewer than :data:`MIN_MEASURED_FRAMES` would be measured, rather than a
    silent RMS of 0 from one frame."""
    n_frames = int(round(seconds / dt))
    if n_frames < MIN_MEASURED_FRAMES:
        raise ParameterError(f"--seconds: got {seconds:g} s, expected at least {MIN_MEASURED_FRAMES} frames of "
                             f"--dt {dt:g} s ({MIN_MEASURED_FRAMES * dt:g} s)")
    if warmup is None:
        return n_frames, min(n_frames - MIN_MEASURED_FRAMES, int(round(min(5.0, 0.25 * seconds) / dt)))
    n_warm = int(round(warmup / dt))
    if n_frames - n_warm < MIN_MEASURED_FRAMES:
        raise ParameterError(f"--warmup: got {warmup:g} s, expected at most --seconds ({seconds:g} s) less "
                             f"{MIN_MEASURED_FRAMES} frames of {dt:g} s: the warm-up is part of the run and "
                             "nothing would be measured")
    return n_frames, n_warm


def run_summary(scene, seconds: float, dt: float, warmup: float | None = None, progress: bool = True,
                leaves: bool = False) -> dict:
    """Run ``scene`` for ``seconds`` at frame step ``dt``; RMS of terminal tips
    about their mean after the warm-up (default ``min(5 s, seconds / 4)``),
    and the run's speed (compilation excluded: the kernels are warmed first).
    ``leaves``: also compute every frame's leaf transforms on the CPU
    (``scene.leaf_matrices()``), to measure the whole frame's work; the
    statistics need no leaves. Memory does not grow with the run's length."""
    from tqdm import tqdm

    from .dynamics import get_threads
    from .measure import TipStats
    from .measure import warm_up as warm_stats
    from .scene import warm_up

    warm_up(scene.sim.method, scene.model.n_tree, leaves=leaves)  # compilation is not timed,
    warm_stats()
    scene.sim.substeps(dt)  # nor the once-per-frame-step plan (each branch's propagator)

    n_frames, n_warm = frames_of_run(seconds, dt, warmup)
    term = scene.model.terminal
    stats = TipStats(scene.wind.params.direction)
    finite = True
    dyn_time = 0.0
    steps0 = scene.state.n_steps
    t_start = time.perf_counter()
    for k in tqdm(range(n_frames), desc="simulating", unit="frame", disable=not progress, leave=False):
        t0 = time.perf_counter()
        scene.advance(dt)
        dyn_time += time.perf_counter() - t0
        if leaves:
            scene.leaf_matrices()
        if k >= n_warm:
            tips = scene.state.tip[term]
            finite = finite and bool(np.isfinite(tips).all())
            stats.add(tips)
    wall = time.perf_counter() - t_start
    out: dict = stats.result()
    n_sub, h = scene.sim.substeps(dt)
    out.update({
        "steps_per_s": (scene.state.n_steps - steps0) / max(dyn_time, 1e-12),
        "substep_dt_s": h,
        "realtime_factor": n_frames * dt / max(wall, 1e-12),
        "seconds": n_frames * dt,
        "warmup_s": n_warm * dt,
        "dt_s": dt,
        "method": scene.sim.method,
        "tree": scene.model.name,
        "n_trees": scene.model.n_tree,
        "finite": finite,
        "threads": min(get_threads(), scene.model.n_tree),
        "leaves": bool(leaves),
    })
    return out


def cmd_simulate(args: argparse.Namespace) -> int:
    from . import budget
    from .scene import Scene

    seconds = validate.duration("--seconds", args.seconds)
    dt = validate.number("--dt", args.dt, min=0.0, min_inclusive=False, max=0.5, unit="s")
    if seconds / dt > 1e8:
        raise ParameterError(f"--seconds / --dt: {seconds:g} s at {dt:g} s is over 1e8 frames; use a longer --dt")
    warmup = None if args.warmup is None else validate.duration("--warmup", args.warmup, positive=False)
    n_frames, _ = frames_of_run(seconds, dt, warmup)
    wind = options.wind_from_args(args)
    dyn = options.dynamics_from_args(args)
    seed = options.seed_from_args(args)
    model = options.tree_from_args(args)
    scene = Scene(model, wind, dyn, seed=seed)
    budget.check("simulate", scene.sim, budget.substeps(scene.sim, dt, n_frames), model.n_leaf if args.leaves else 0,
                 n_frames)
    out = run_summary(scene, seconds, dt, warmup=warmup, progress=not args.json and sys.stderr.isatty(),
                      leaves=args.leaves)
    out["wind"] = options.wind_summary(wind, args)
    out["seed"] = seed
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        trees = f" ({out['n_trees']} trees)" if out["n_trees"] > 1 else ""
        print(f"{out['tree']}{trees}: {out['method']} method, {out['seconds']:.1f} s simulated "
              f"(warm-up {out['warmup_s']:.1f} s), wind {options.wind_label(wind, args)}")
        print("terminal-branch tip RMS about the mean:")
        print(f"  downwind   {out['rms_downwind_m'] * 100:8.3f} cm")
        print(f"  crosswind  {out['rms_crosswind_m'] * 100:8.3f} cm")
        print(f"  vertical   {out['rms_vertical_m'] * 100:8.3f} cm")
        what = "with CPU leaf transforms" if out["leaves"] else "without leaf transforms (--leaves to add them)"
        print(f"speed: {out['steps_per_s']:.0f} dynamics steps/s (sub-step {out['substep_dt_s'] * 1e3:.2f} ms), "
              f"{out['realtime_factor']:.1f}x real time {what}, {out['threads']} thread(s)")
    return 0


# ---------------------------------------------------------------------------
# parser
# ---------------------------------------------------------------------------


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line, like every other bad input:
    ``treesway CMD: error: ...`` (the usage is one ``--help`` away), exit 2."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="treesway", description="Trees swaying in wind, with aerodynamic branch motion.")
    parser.add_argument("--version", action="version", version=f"treesway {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("info", help="counts, size, mass and natural frequencies of a tree")
    options.add_tree_options(p)
    p.add_argument("--sway-trunk", action="store_true", help="report the trunk's frequency (trunk not fixed)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("simulate", help="run a scene headless and print tip-motion statistics")
    options.add_tree_options(p)
    options.add_method_options(p)
    p.add_argument("--seconds", type=float, default=30.0, metavar="S", help="simulated time, s (default 30)")
    p.add_argument("--dt", type=float, default=1 / 30, metavar="DT",
                   help="frame step, s, at most 0.5 (default 1/30; sub-stepping is internal)")
    p.add_argument("--warmup", type=float, default=None, metavar="S",
                   help="simulated seconds left out of the statistics (default: 5 s or a quarter of the run)")
    p.add_argument("--leaves", action="store_true",
                   help="also compute the leaf transforms every frame (CPU), to time the whole frame's work")
    options.add_seed_option(p)
    options.add_wind_options(p)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_simulate)

    for name in COMMAND_MODULES:
        if importlib.util.find_spec(name.rsplit(".", 1)[0]) is None:
            continue
        if importlib.util.find_spec(name) is None:
            continue
        importlib.import_module(name).add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    from .signals import Terminated, exit_status, handle_signals

    try:
        with handle_signals():  # SIGTERM and SIGHUP clean up like Ctrl-C
            return int(args.func(args) or 0)
    except ParameterError as e:
        print(f"treesway {args.command}: error: {e}", file=sys.stderr)
        return 2
    except SimulationError as e:  # the state went non-finite: one line, not a traceback
        print(f"treesway {args.command}: error: {e}", file=sys.stderr)
        return EXIT_SIMULATION_FAILED
    except KeyboardInterrupt as e:
        what = "terminated" if isinstance(e, Terminated) else "interrupted"
        print(f"treesway {args.command}: {what}", file=sys.stderr)
        return exit_status(e)
    except BrokenPipeError:  # output piped into `head` and the like
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as e:  # a file system problem no check caught: still one line
        print(f"treesway {args.command}: error: {e.strerror or e}"
              f"{': ' + str(e.filename) if getattr(e, 'filename', None) else ''}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
