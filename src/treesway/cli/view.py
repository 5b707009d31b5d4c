"""``treesway view``: the interactive window (moderngl-window).

Parsing only at import time; GL and the window toolkit load when the command runs.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from treesway.cli import options
from treesway.validate import ParameterError


def add_parser(subparsers) -> None:
    v = subparsers.add_parser(
        "view", help="interactive window: orbit camera, live wind, method and foliage switches",
        description="Open a window showing the tree swaying in real time. Mouse: drag to orbit, right-drag "
                    "to pan, wheel to zoom; P toggles pull mode (drag a branch to pull it). Press H in the window "
                    "for the keys.")
    options.add_picture_options(v)
    v.add_argument("--size", default="1280x720", metavar="WxH", help="window size in pixels (default 1280x720)")
    v.add_argument("--screenshot-dir", default=".", metavar="DIR",
                   help="where F12 saves screenshots (default: current folder)")
    v.add_argument("--pull-log", default=None, metavar="FILE",
                   help="write every frame after the first pull (P, then drag a branch) to FILE when the window "
                        "closes: JSON lines of time, branch, picked point, cursor target and force")
    v.set_defaults(func=cmd_view)



VIEW_FRAME_S = 0.05
"""The longest frame step of the viewer, s (it advances by the real frame time, at most this)."""


def _check_realtime(model, dyn, leaves: bool = True) -> None:
    """Refuse a tree the viewer cannot step in real time: a frame of
    :data:`VIEW_FRAME_S` estimated at over a second of computing (the leaves'
    transforms counted unless ``leaves`` is False: ``--no-leaves``)."""
    from treesway.cli import budget

    n_sub = budget.model_substeps(model, dyn, VIEW_FRAME_S, 1)
    est = budget.estimate_s(model.n_branch, n_sub, model.n_leaf if leaves else 0, 1)
    if est > 1.0:
        raise ParameterError(f"this tree needs {n_sub:.3g} dynamics sub-steps for each {VIEW_FRAME_S:g} s frame, "
                             f"roughly {budget.human(est)} of computing per frame: too slow to view live; "
                             "`treesway render` makes a video of it")


SAY_BUILDING_BRANCHES = 20_000
"""A model of at least this many branches gets a line on stderr before the
viewer builds its scene and meshes (the window stays blank meanwhile: about
10 s for the 100-tree forest on a 2-core machine, over a minute for 500)."""


def building_line(model, leaves: bool) -> str | None:
    """What the viewer says before it builds a large model (None: a small one)."""
    if model.n_branch < SAY_BUILDING_BRANCHES:
        return None
    trees = f"{model.n_tree:,} trees" if model.n_tree > 1 else "the tree"
    leafy = f", {model.n_leaf:,} leaves" if leaves and model.n_leaf else ""
    return (f"treesway view: building the scene and the meshes of {trees} ({model.n_branch:,} branches{leafy}); "
            "the window draws when they are ready")


class NoDisplay(Exception):
    """No display to open a window on (the command's exit status 1)."""


def _check_display() -> None:
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) and sys.platform.startswith("linux"):
        raise NoDisplay("no display (DISPLAY is not set); for headless video use "
                        "`treesway render -o out/treesway.mp4`")


def cmd_view(args: argparse.Namespace) -> int:
    try:
        return _view(args)
    except NoDisplay as e:
        print(f"treesway view: error: {e}", file=sys.stderr)
        return 1


def _view(args: argparse.Namespace) -> int:
    from treesway.render.headless import parse_size

    size = parse_size(args.size)
    picture = options.picture_options(args)
    wind = options.wind_from_args(args)
    dyn = options.dynamics_from_args(args)
    seed = options.seed_from_args(args)
    pull_log = None
    samples = options.samples_from_args(args, 0)  # a count the driver refuses: one line before any window
    from treesway.fileio import prepare_output

    shots = Path(args.screenshot_dir).expanduser()
    if shots.exists() and not shots.is_dir():
        raise ParameterError(f"--screenshot-dir: {str(args.screenshot_dir)!r} is a file, expected a folder")
    prepare_output(shots / "treesway-0000.png", name="--screenshot-dir")  # made if missing, written to: proved
    if args.pull_log is not None:
        from treesway.fileio import recover_file
        from treesway.validate import printable

        pull_log = prepare_output(args.pull_log, name="--pull-log")
        note = recover_file(pull_log, name="--pull-log")  # a killed viewer's temporary
        if note:
            print(f"treesway view: note: {printable(note)}", file=sys.stderr)
    model = options.tree_from_args(args, before_growing=_check_display)  # (no display: said before growing)
    options.check_leaf_tilt_has_leaves(args, model)
    marks, levels = options.motion_lod_from_args(args, model.n_tree, picture=True)
    camera = options.camera_from_args(args, model)
    options.check_camera_for(args, model, camera)
    _check_realtime(model, dyn, leaves=not args.no_leaves)
    from treesway.render.viewer import run_viewer

    line = building_line(model, leaves=not args.no_leaves)
    if line:
        print(line, file=sys.stderr, flush=True)
    return run_viewer(model, wind, dyn, seed, size=size, camera=camera,
                      samples=samples, leaves=not args.no_leaves, arrow=not args.no_arrow,
                      screenshot_dir=Path(args.screenshot_dir), cpu_leaves=args.cpu_leaves,
                      pull_log=pull_log, motion_lod=levels, lod_marks=marks,
                      keep_full=options.keep_full_from_args(args), **picture)
