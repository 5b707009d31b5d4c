"""``treesway simulate``: run a scene headless and print tip-motion statistics and speed."""

from __future__ import annotations

import argparse
import json
import time

from treesway import validate
from treesway.cli import options
from treesway.validate import ParameterError


def add_parser(sub) -> None:
    p = sub.add_parser("simulate", help="run a scene headless and print tip-motion statistics")
    options.add_tree_options(p)
    options.add_method_options(p)
    options.add_motion_lod_option(p, picture=False)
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
    p.set_defaults(func=run)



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
    from treesway.dynamics import get_threads
    from treesway.measure import TipStats, TopSway, tree_tops
    from treesway.measure import warm_up as warm_stats
    from treesway.progress import bar
    from treesway.scene import warm_up

    warm_up(scene.sim.method, scene.model.n_tree, leaves=leaves, model=scene.sim.params.model)  # not timed: compiling,
    warm_stats()
    scene.sim.substeps(dt)  # nor the once-per-frame-step plan (each branch's propagator)

    n_frames, n_warm = frames_of_run(seconds, dt, warmup)
    term = scene.model.terminal
    stats = TipStats(scene.wind.params.direction)
    top = tree_tops(scene.model, term)  # rows of the tips read: each tree's top
    sway = TopSway(scene.model.branch_tip[term[top]], scene.wind.params.direction)
    finite = True
    dyn_time = leaf_time = stat_time = contact = 0.0
    steps0 = scene.sim.state.n_steps  # (the simulator's: with motion LOD, scene.state would pose the full trees)
    read_tips = scene.tip_reader(term)  # (the rows checked once, not every frame)
    buf = read_tips()  # the tips' buffer, written again every frame (TipStats keeps none of it)
    t_start = time.perf_counter()
    for k in bar(range(n_frames), desc="simulate", unit="frame", enabled=progress):
        t0 = time.perf_counter()
        c0 = scene.sim.contact_s  # (frame by frame: a scene may build its simulator again between frames)
        scene.advance(dt)
        dyn_time += time.perf_counter() - t0
        contact += scene.sim.contact_s - c0
        if leaves:
            t1 = time.perf_counter()
            scene.leaf_matrices()
            leaf_time += time.perf_counter() - t1
        if k >= n_warm:
            t2 = time.perf_counter()
            tips = read_tips(buf)  # (with motion LOD: without posing every twig)
            finite = stats.add(tips) and finite
            if finite:
                sway.add(tips[top])
            stat_time += time.perf_counter() - t2
    wall = time.perf_counter() - t_start
    per_frame = 1e3 / max(n_frames, 1)
    out: dict = stats.result()
    out.update(sway.result() if sway.n else dict.fromkeys(("top_lean_downwind_m", "top_rms_m", "top_rms_max_m")))
    n_sub, h = scene.sim.substeps(dt)
    out.update({
        "steps_per_s": (scene.sim.state.n_steps - steps0) / max(dyn_time, 1e-12),
        "substep_dt_s": h,
        "realtime_factor": n_frames * dt / max(wall, 1e-12),
        # where a frame's wall time went, ms: the simulator's kernels, its contact pass, the CPU
        # leaf transforms (--leaves), each over every frame, and the tips read for the statistics,
        # over the frames after the warm-up that read them (the rest: the loop itself)
        "frame_ms": {"total": wall * per_frame, "dynamics": (dyn_time - contact) * per_frame,
                     "contact": contact * per_frame, "leaves": leaf_time * per_frame,
                     "statistics": stat_time * 1e3 / max(n_frames - n_warm, 1)},
        "seconds": n_frames * dt,
        "warmup_s": n_warm * dt,
        "dt_s": dt,
        "method": scene.sim.method,
        "model": scene.sim.params.model,
        "trunk_held": bool(scene.sim.params.fix_roots),
        "tree": scene.model.name,
        "n_trees": scene.model.n_tree,
        "finite": finite,
        "threads": min(get_threads(), scene.model.n_tree),
        "leaves": bool(leaves),
        "motion_lod": None if scene.lod is None else {
            "levels": scene.lod.levels, "trees": int(scene.lod.trees.sum()),
            "branches_stepped": scene.sim.model.n_branch, "branches": scene.model.n_branch},
    })
    return out


def run(args: argparse.Namespace) -> int:
    from treesway.cli import budget
    from treesway.scene import Scene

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
    marks, levels = options.motion_lod_from_args(args, model.n_tree)
    scene = Scene(model, wind, dyn, seed=seed, motion_lod=marks, lod_levels=max(levels, 1))
    budget.check("simulate", scene.sim, budget.substeps(scene.sim, dt, n_frames), model.n_leaf if args.leaves else 0,
                 n_frames)
    out = run_summary(scene, seconds, dt, warmup=warmup, progress=True,
                      leaves=args.leaves)
    out["wind"] = options.wind_summary(wind, args)
    out["seed"] = seed
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        trees = f" ({out['n_trees']} trees)" if out["n_trees"] > 1 else ""
        trunk = "held" if out["trunk_held"] else "swaying"
        print(f"{validate.printable(out['tree'])}{trees}: {out['method']} method, {out['model']} model (trunk "
              f"{trunk}), {out['seconds']:.1f} s simulated "
              f"(warm-up {out['warmup_s']:.1f} s), wind {options.wind_label(wind, args)}")
        print("terminal-branch tip RMS about the mean:")
        print(f"  downwind   {out['rms_downwind_m'] * 100:8.3f} cm")
        print(f"  crosswind  {out['rms_crosswind_m'] * 100:8.3f} cm")
        print(f"  vertical   {out['rms_vertical_m'] * 100:8.3f} cm")
        if out["top_rms_m"] is not None:
            each = " (each tree's, the mean over the trees)" if out["n_trees"] > 1 else ""
            most = f"; the most-swaying tree's {out['top_rms_max_m'] * 100:.1f} cm" if out["n_trees"] > 1 else ""
            print(f"tree top{each}: leans {out['top_lean_downwind_m'] * 100:.1f} cm downwind, sways "
                  f"{out['top_rms_m'] * 100:.1f} cm RMS about that{most}")
        what = "with CPU leaf transforms" if out["leaves"] else "without leaf transforms (--leaves to add them)"
        lod = out["motion_lod"]
        if lod is not None:
            print(f"motion LOD: {lod['trees']} of {out['n_trees']} tree(s) on reduced skeletons ({lod['levels']} "
                  f"twig generations off): {lod['branches_stepped']} of {lod['branches']} branches stepped")
        print(f"speed: {out['steps_per_s']:.0f} dynamics steps/s (sub-step {out['substep_dt_s'] * 1e3:.2f} ms), "
              f"{out['realtime_factor']:.1f}x real time {what}, {out['threads']} thread(s)")
        fm = out["frame_ms"]
        nd = 1 if fm["total"] >= 10 else 2 if fm["total"] >= 1 else 3  # the parts to a share of the whole
        leaf_part = f", leaves {fm['leaves']:.{nd}f}" if out["leaves"] else ""
        print(f"a frame: {fm['total']:.{nd}f} ms (dynamics {fm['dynamics']:.{nd}f}, contact {fm['contact']:.{nd}f}"
              f"{leaf_part}, tips and statistics {fm['statistics']:.{nd}f})")
    return 0
