"""``treesway analyze``: simulate the paper's cases, write metrics.json, plots and report.html.

Only argparse work happens at import; the simulation and matplotlib load inside
:func:`cmd_analyze`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from treesway import validate
from treesway.cli import options
from treesway.validate import ParameterError, SimulationError

EXIT_CLAIM_FAILED = 1
EXIT_INTERNAL_ERROR = 3


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``analyze`` subcommand."""
    p = subparsers.add_parser(
        "analyze", help="reproduce the paper: metrics.json, PNG plots and report.html, with PASS/FAIL claims",
        description="Simulate aero-leafy, aero-leafless, spring-leafy, spring-leafless and aero-leafy-nolift "
                    "with the same wind and seeds, measure tip motion, spectra, noise exponents, pluck and gust "
                    "tests and the paper's open problems, each case with and without branch-branch contact; write "
                    "DIR/metrics.json, DIR/*.png and DIR/report.html; print a PASS/FAIL line per claim and per "
                    "collision goal. Exit status: 0 all claims and goals pass, 1 a claim or goal fails (the contact "
                    "pass's cost, a timing of this machine, is reported but not counted), 2 bad "
                    "input or an output folder that cannot be written (checked before simulating), 3 an internal "
                    "error. The wind report (--wind with no name, or --wind-report): measure the wind field "
                    "itself -- spectra of u, v, w and crosswind coherence against Mann's tensor (IEC 61400-1's "
                    "coherence beside it), the autocorrelation to 10 min (no loop), gusts travelling at the "
                    "convection speed, the mean height profile and a row of trees 40 m apart across the wind "
                    "that must not sway together -- for --wind NAME, the --scene's wind or fresh-breeze "
                    "(--wind-model picks the model); write DIR/wind.json, DIR/wind_*.png and DIR/wind.html; "
                    "PASS/FAIL per goal, exit status 1 on a FAIL. `analyze --wind NAME` alone still runs the "
                    "paper's analysis in that wind.")
    options.add_tree_options(p, forest=False)
    p.add_argument("--seconds", type=float, default=None, metavar="S",
                   help="simulated seconds measured per case and seed, after the warm-up (default 40); "
                        "the wind report: seconds of wind sampled, 120-86400 (default 3600)")
    p.add_argument("--warmup", type=float, default=None, metavar="S",
                   help="simulated seconds discarded first (default 8; the field report 5)")
    p.add_argument("--seeds", default=None, metavar="N", help="number of seeds 0..N-1 (default 3)")
    p.add_argument("--dt", type=float, default=None, metavar="DT",
                   help="frame step, s (default 1/24; the field report 1/30, 0.001-0.1; the wind report: its "
                        "sample step, 0.01-0.2, default 0.1)")
    p.add_argument("--no-calm", action="store_true",
                   help="skip the calm-wind comparison (turbulence a fifth of the configured one)")
    p.add_argument("--no-full", action="store_true",
                   help="skip the check of the claims in the full model (the aero cases and the gust test again "
                        "in the full model, trunk swaying: reported, not counted in the exit status)")
    options.add_wind_options(p, report=True)
    p.add_argument("--field", action="store_true",
                   help="the field report: every species (and its leafless twin) in the full model, trunk free, "
                        "against the published bands of whole-tree motion (frequency, crown spread, damping, "
                        "moment exponents, leafy/leafless load, top sway, twig turns, trunk stress); write "
                        "DIR/field.json, DIR/field_*.png and DIR/field.html; PASS/FAIL per band, exit status 1 "
                        "on a FAIL. --seeds sets the wind seeds, 1-10 (default 3), --seconds the seconds per run, "
                        "5-600 (default 30), --warmup and --dt its warm-up (5 s) and frame step (1/30 s), --species "
                        "the species (all five on 3 seeds: about 2 min on a quiet 2-core machine, 4-5 min on a busy "
                        "one)")
    p.add_argument("--seed", default=None, metavar="N",
                   help="the wind report: the seed of the wind field sampled, >= 0 (default 0); the claims and "
                        "the field report run seeds 0..N-1 (--seeds)")
    p.add_argument("--species", default=None, metavar="A,B,...",
                   help="--field: the species to measure, comma-separated (default: all)")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="DIR", help="output folder (created)")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar (off a terminal: no progress lines)")
    p.set_defaults(func=cmd_analyze)
    return p


def _recover(out_dir) -> None:
    """Finish or remove what a killed run left in the output folder, and say so in one line."""
    import sys

    from treesway.fileio import recover_sets
    from treesway.validate import printable

    note = recover_sets(out_dir)
    if note:
        print(f"treesway analyze: note: {printable(note)}", file=sys.stderr)


def check_cost(model, wind, params) -> None:
    """Refuse, before simulating, an analysis whose series would not fit in
    memory or that would run for days; announce a long one (:mod:`treesway.cli.budget`)."""
    from treesway.cli import budget
    from treesway.dynamics import DynamicsParams, Simulator
    from treesway.wind import WindField

    n_meas = max(16, int(round(params.seconds / params.dt)))
    n_warm = int(round(params.warmup / params.dt))
    runs = 5 * params.seeds * (1 + int(params.calm) + int(params.compare_collisions))  # with, without contact, calm
    kept = 5 * (2 if params.calm else 1)  # seed 0 of each case keeps tips, winds and depth series for the plots
    n_term, n_plane = int(model.terminal.size), model.n_plane
    per_frame = (kept * (2 * n_term * 24 + model.n_level * 8)
                 + 6 * n_term * 24 + 2 * n_plane * 24)  # one run at work: tips, winds, the neighbour pass, planes
    budget.check_memory("--seconds", n_meas * per_frame)
    sim = Simulator(model, WindField(wind), DynamicsParams(method="aero", model="paper", collisions=False))  # sub-steps
    n_gust = params.gust_seconds / params.gust_dt
    steps = runs * (n_warm + n_meas) + params.seeds * (n_warm + 2 * n_gust)  # the cases; the gust test
    sub = runs * budget.substeps(sim, params.dt, n_warm + n_meas) + params.seeds * (
        budget.substeps(sim, params.dt, n_warm) + 2 * budget.substeps(sim, params.gust_dt, n_gust))
    from treesway.analysis.probes import pick_pluck_branches, pluck_schedule

    for b in pick_pluck_branches(model).values():  # each pluck test: leafy and leafless, held then ringing
        dt, hold, ring = pluck_schedule(model, b, params)
        budget.check_memory("the pluck test", 8 * ring / dt)
        steps += 2 * (hold / 0.05 + ring / dt)
        sub += 2 * (budget.substeps(sim, 0.05, hold / 0.05) + budget.substeps(sim, dt, ring / dt))
    if params.compare_collisions:  # the timing of the contact pass: warm-up, then cost_seconds
        n_cost = n_warm + params.cost_seconds / params.dt
        steps += n_cost
        sub += budget.substeps(sim, params.dt, n_cost)
    budget.check("analyze", sim, sub, 0, steps)


class _made_here:
    """Whether this run creates the output folder; :meth:`undo` removes it
    again where it is still empty (a run interrupted or refused before it
    wrote anything leaves no folder behind)."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.made = not folder.exists()

    def undo(self) -> None:
        if self.made:
            try:
                self.folder.rmdir()
            except OSError:  # not empty (another writer), or gone
                pass


def _output_folder(args: argparse.Namespace, first: str) -> tuple[Path, _made_here]:
    """``-o``, checked before any work: not a file, a killed run's leftovers
    recovered, the folder created (remembering whether this run made it) and
    proved writable by ``first``, the first file the report writes."""
    from treesway.fileio import prepare_output

    out_dir = Path(args.output).expanduser()
    if out_dir.exists() and not out_dir.is_dir():
        raise ParameterError(f"-o: got {str(args.output)!r}, which is a file; expected a folder")
    _recover(out_dir)
    made = _made_here(out_dir)
    prepare_output(out_dir / first, name="-o")
    return out_dir, made


_TREE_FLAGS = (("preset", "--preset"), ("tree", "--tree"), ("tree_seed", "--tree-seed"),
               ("tree_params", "--tree-params"), ("planes_per_cluster", "--planes-per-cluster"))
_WIND_FLAGS = (("wind", "--wind"), ("wind_speed", "--wind-speed"), ("wind_dir", "--wind-dir"),
               ("turbulence", "--turbulence"), ("gust", "--gust"), ("gust_dir", "--gust-dir"),
               ("wind_model", "--wind-model"), ("canopy_height", "--canopy-height"), ("beta", "--beta"))


def _refuse_given(args, flags, why: str) -> None:
    """The first of ``flags`` ((dest, flag) pairs) given on the command line:
    a ParameterError ``FLAG: not with ...`` (an option that cannot apply is
    refused, not ignored)."""
    for dest, flag in flags:
        v = getattr(args, dest, None)
        if v is not None and v is not False:
            raise ParameterError(f"{flag}: not with {why}")


def cmd_analyze(args: argparse.Namespace) -> int:
    """Run the analysis; 0 if every claim and collision goal passes, 1 if one fails, 3 on an
    internal error (a traceback is printed). Bad input, or an output folder
    that cannot be created or written, is a ParameterError (exit 2) raised
    before anything is simulated."""
    from treesway.analysis.common import AnalysisParams
    from treesway.analysis.report import check_output_folder, write_outputs
    from treesway.analysis.run import run_analysis

    if args.seed is not None and not (args.wind == options.WIND_REPORT or args.wind_report):
        raise ParameterError("--seed: only with the wind report (--wind with no name, or --wind-report); the claims "
                             "and the field report run seeds 0..N-1: --seeds N")
    if args.field:
        return cmd_field_report(args)
    if args.species is not None:
        raise ParameterError("--species: only with --field (the species the field report measures)")
    if args.wind == options.WIND_REPORT or args.wind_report:
        return cmd_wind_report(args)
    seeds = validate.integer("--seeds", 3 if args.seeds is None else args.seeds, min=1, max=100, text=True)
    seconds = 40.0 if args.seconds is None else args.seconds
    params = AnalysisParams(seconds=seconds, warmup=8.0 if args.warmup is None else args.warmup, seeds=seeds,
                            dt=1 / 24 if args.dt is None else args.dt,
                            calm=not args.no_calm, check_full=not args.no_full).validated()
    wind = options.wind_from_args(args)
    spec = options.scene_from_args(args)
    if spec is not None and spec.n_trees > 1:
        raise ParameterError(f"--scene: analyze measures one tree, and the scene holds {spec.n_trees}; "
                             "give a scene file with a single [[tree]]")
    model = options.tree_from_args(args)
    check_cost(model, wind, params)
    out_dir, made = _output_folder(args, "metrics.json")
    progress = not args.no_progress
    def work():
        check_output_folder(out_dir)  # the user's own report.html, metrics.json or plots are never replaced
        result = run_analysis(model, wind, params, progress=progress)
        return result, write_outputs(result, out_dir)

    done = _report(work, made, "treesway analyze")
    if done is None:
        return EXIT_INTERNAL_ERROR
    result, paths = done
    m = result.metrics
    tree = validate.printable(m["settings"]["tree"])
    print(f"{tree}: {len(m['cases'])} cases x {seeds} seed(s), {params.seconds:g} s each "
          f"(warm-up {params.warmup:g} s); wind {options.wind_label(wind, args)}")
    for name, c in m["cases"].items():
        print(f"  {name:18s} RMS down {c['rms_downwind_m'] * 100:6.2f}  cross {c['rms_crosswind_m'] * 100:6.2f}  "
              f"vert {c['rms_vertical_m'] * 100:6.2f} cm   vertical_ratio {c['vertical_ratio']:.2f}")
    if not m["settings"]["is_paper_setup"]:
        print("note: the claims are stated for the paper preset, the paper's wind and 3 seeds; checked here anyway")
    for claim in m["claims"]:
        print(claim["line"])
    for claim in m.get("claims_full", []):
        print("in the full model (reported, not counted): " + claim["line"])
    by_case = m["collisions"]["by_case"]
    if by_case:
        print("collisions (interpenetrations/s without -> with contact; contacts/s):")
        for name, c in by_case.items():
            ip = c["interpenetrations_per_s"]
            print(f"  {name:18s} {ip['off']:7.2f} -> {ip['on']:5.2f}   contacts {c['contacts_per_s']:7.1f}/s   "
                  f"RMS total {c['rms_total_m']['off'] * 100:5.2f} -> {c['rms_total_m']['on'] * 100:5.2f} cm")
    for goal in m["goals"]:
        print(goal["line"])
    print(f"wrote {validate.printable(paths['metrics'])}, {validate.printable(paths['report'])} and "
          f"{len(paths['plots'])} plots")
    passed = all_passed(m)
    if not passed and params.seconds < SHORT_RUN_S:
        print(f"note: {params.seconds:g} s a case is a short run: the claims and goals are statistics of the "
              f"motion and need about {SHORT_RUN_S:g} s or more to settle (default 40 s, --seconds)")
    return 0 if passed else EXIT_CLAIM_FAILED


SHORT_RUN_S = 10.0
"""Below this many seconds a case, a failed claim or goal gets a note that the run may be too short."""


def _report(work, made: _made_here, label: str):
    """Run ``work()`` (measure, then write the report's files) and return what
    it returns. Bad input, a simulation error, a signal or a closed pipe undo
    the folder this run made and propagate (a signal wrapped in another
    exception too: the command line unwraps it); any other exception is printed
    with its traceback and gives None (exit status 3: a crash must not look
    like a failed claim, exit 1)."""
    try:
        return work()
    except (ParameterError, SimulationError, KeyboardInterrupt, BrokenPipeError):
        made.undo()
        raise
    except Exception as e:
        from treesway.signals import wrapped_interrupt

        if wrapped_interrupt(e) is not None:  # a signal, wrapped by a C callback: not a crash
            made.undo()
            raise
        import traceback

        traceback.print_exc()
        print(f"{label}: internal error (traceback above); exit status 3", file=sys.stderr)
        return None


def all_passed(m: dict) -> bool:
    """Every claim and every collision goal of metrics ``m`` passed, leaving
    out the goals marked ``timing`` (a speed on this machine, not physics)."""
    return all(c["passed"] for c in m["claims"]) and all(g["passed"] for g in m["goals"] if not g.get("timing"))


def cmd_field_report(args: argparse.Namespace) -> int:
    """``analyze --field``: every species against the field bands
    (:mod:`treesway.analysis.field`); 0 if every band passes, 1 if one
    fails, 3 on an internal error."""
    from treesway.analysis.field import FieldParams, band_line, measure_field, n_ticks
    from treesway.analysis.field_report import write_field_report
    from treesway.trees.species import SPECIES

    # the field report measures the species presets in its own winds: a tree, a wind or the claims' options
    # given here would be dropped (a report about other trees than the ones named)
    _refuse_given(args, (("scene", "--scene"), *_TREE_FLAGS, *_WIND_FLAGS, ("wind_report", "--wind-report"),
                         ("no_calm", "--no-calm"), ("no_full", "--no-full")),
                  "--field (the field report runs its own named winds and steady winds on the species presets: "
                  "--species picks them)")
    names = tuple(SPECIES) if args.species is None else tuple(
        x.strip() for x in str(args.species).split(",") if x.strip())
    seeds = validate.integer("--seeds", 3 if args.seeds is None else args.seeds, min=1, max=10, text=True)
    seconds = 30.0 if args.seconds is None else args.seconds
    try:
        params = FieldParams(species=names, seeds=seeds, seconds=seconds,
                             warmup=5.0 if args.warmup is None else args.warmup,
                             dt=1.0 / 30.0 if args.dt is None else args.dt).validated()
    except ParameterError as e:
        key = str(e).split(":", 1)[0]
        flags = {"species": "--species", "seconds": "--seconds", "warmup": "--warmup", "dt": "--dt"}
        raise ParameterError(f"{flags[key]}{str(e)[len(key):]}" if key in flags else str(e)) from None
    out_dir, made = _output_folder(args, "field.json")
    from treesway.progress import bar as progress_bar

    bar = progress_bar(total=n_ticks(params), desc="analyze --field", unit="run", enabled=not args.no_progress,
                       start=f"treesway analyze --field: {len(names)} species x (pluck, moments, {3 * seeds} wind "
                             f"runs of {seconds:g} s) ...")
    def work():
        result = measure_field(params, tick=bar.update)
        return result, write_field_report(result, out_dir)

    try:
        done = _report(work, made, "treesway analyze --field")
    finally:
        bar.close()
    if done is None:
        return EXIT_INTERNAL_ERROR
    result, paths = done
    s = result.metrics["settings"]
    print(f"field report: model {s['model']}, trunk {s['trunk']}, {s['seeds']} wind seeds x {s['seconds']:g} s")
    for b in result.metrics["bands"]:
        print(band_line(b))
    print(f"wrote {validate.printable(paths['json'])}, {validate.printable(paths['report'])} and "
          f"{len(paths['plots'])} plots")
    return 0 if all(b["pass"] for b in result.metrics["bands"]) else EXIT_CLAIM_FAILED


def cmd_wind_report(args: argparse.Namespace) -> int:
    """``analyze --wind`` / ``--wind-report``: sample the wind field and check it
    against the atmosphere's (:mod:`treesway.analysis.windfield`); 0 if every
    goal passes, 1 if one fails, 3 on an internal error."""
    from dataclasses import replace

    from treesway.analysis.wind_report import write_wind_report
    from treesway.analysis.windfield import WindReportParams, measure_wind

    _refuse_given(args, (("seeds", "--seeds"), ("warmup", "--warmup"), ("no_calm", "--no-calm"),
                         ("no_full", "--no-full")),
                  "the wind report (it samples one wind field: --seed picks it, --seconds its length, --dt its "
                  "sample step)")
    if args.wind == options.WIND_REPORT:
        args.wind = None
    spec = options.scene_from_args(args)
    if args.wind is None and spec is None:
        args.wind = options.DEFAULT_REPORT_WIND
    wind = options.wind_from_args(args)
    if args.seed is not None:
        wind = replace(wind, seed=validate.integer("--seed", args.seed, min=0, max=validate.MAX_SEED, text=True))
    if wind.model == "atmospheric" and wind.canopy_height_m is None and (
            spec is not None or args.preset is not None or args.tree is not None):
        from treesway.scene.scene import canopy_height

        wind = replace(wind, canopy_height_m=canopy_height(options.tree_from_args(args)))
    try:
        params = WindReportParams(seconds=3600.0 if args.seconds is None else args.seconds,
                                  **({} if args.dt is None else {"dt": float(args.dt)})).validated()
    except ParameterError as e:
        msg = str(e)
        raise ParameterError("--dt" + msg[len("sample step"):] if msg.startswith("sample step") else msg) from None
    out_dir, made = _output_folder(args, "wind.json")
    def work():
        result = measure_wind(wind, params)
        return result, write_wind_report(result, out_dir)

    done = _report(work, made, "treesway analyze --wind")
    if done is None:
        return EXIT_INTERNAL_ERROR
    result, paths = done
    m = result.metrics
    s = m["settings"]
    canopy = f"canopy {s['canopy_height_m']:.3g} m, " if wind.canopy_height_m is None else ""
    print(f"wind {options.wind_label(wind, args)}: {canopy}U_c "
          f"{s['convection_speed_m_s']:.3g} m/s; {s['seconds']:g} s sampled every {s['dt_s']:g} s")
    for g in m["goals"]:
        print(g["line"])
    for note in m["notes"]:
        print(f"note: {note}")
    print(f"wrote {validate.printable(paths['json'])}, {validate.printable(paths['report'])} and "
          f"{len(paths['plots'])} plots")
    return 0 if all(g["passed"] for g in m["goals"]) else EXIT_CLAIM_FAILED
