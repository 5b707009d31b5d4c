"""``treesway render``: simulate and draw offscreen to MP4, GIF or PNG.

Parsing only at import time; GL, PyAV and the renderer load when the command runs.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from treesway.cli import options
from treesway.cli.options import typed as _typed
from treesway.validate import ParameterError, printable

DEFAULT_OUT = "out/treesway.mp4"


SECONDS_DEFAULT = 10.0
"""``--seconds``'s default (the object itself: a value given is a string)."""


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "render", help="render the swaying tree headless to MP4, GIF or PNG frames",
        description="Simulate and render offscreen (EGL; GPU if present, else Mesa's software renderer) "
                    "and write MP4 (H.264), GIF, one PNG still, or a folder of PNG frames, by the "
                    "extension of -o.")
    options.add_picture_options(p)
    p.add_argument("--seconds", default=SECONDS_DEFAULT, metavar="S",
                   help="video length, s of simulated time (default 10; a .png still is the picture after --warmup)")
    p.add_argument("--fps", default=30.0, metavar="F", help="frames per second (default 30)")
    p.add_argument("--size", default="1280x720", metavar="WxH", help="frame size in pixels (default 1280x720)")
    p.add_argument("--warmup", default=3.0, metavar="S",
                   help="simulated seconds before the first frame (default 3)")
    p.add_argument("--compare", default=None, metavar="A,B",
                   help="two simulations side by side, same wind and seed, each labelled: aero,spring (the "
                        "methods), paper,full (the aero method's two models, each with its own trunk default) "
                        "or leafy,leafless")
    p.add_argument("-o", "--output", default=DEFAULT_OUT, metavar="OUT",
                   help=f".mp4, .gif, .png (one still) or a folder name (PNG frames) (default {DEFAULT_OUT})")
    p.add_argument("--quiet", action="store_true",
                   help="no progress bar (off a terminal: no progress lines)")
    p.set_defaults(func=cmd_render)


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def video_frames(seconds: float, fps: float) -> int:
    """Frames of a video ``seconds`` long at ``fps``: at least one (else
    ParameterError); a note on stderr when rounding changes the length by over 1 %."""
    n = int(round(seconds * fps))
    if n < 1:
        raise ParameterError(f"--seconds: got {seconds:g} s, expected at least one frame at --fps {fps:g} "
                             f"({1 / fps:.4g} s)")
    if abs(n / fps - seconds) > 0.01 * seconds:
        print(f"treesway render: note: {seconds:g} s at {fps:g} frames/s is {seconds * fps:g} frames; "
              f"writing {_plural(n, 'frame')} ({n / fps:.4g} s)", file=sys.stderr)
    return n


def _check_cost(model, wind, dyn, seed: int, frames: int, fps: float, views: int, leaves: bool,
                drawn: int = 0, size: tuple[int, int] = (0, 0)) -> None:
    """Refuse or announce a long run before any GL work (see :mod:`treesway.cli.budget`):
    ``frames`` frame steps (the warm-up's too), ``drawn`` of them drawn at ``size``."""
    from treesway.cli import budget
    from treesway.scene import Scene

    sim = Scene(model, wind, dyn, seed=seed).sim
    budget.check("render", sim, views * budget.substeps(sim, 1.0 / fps, frames),
                 model.n_leaf * views if leaves else 0, frames, drawn=drawn, frame_pixels=float(size[0]) * size[1])


def _check_compare_flags(args) -> None:
    """``--compare aero,spring --method spring`` (or ``paper,full --model
    full``): the comparison sets each view's method (model), so the flag
    would be overridden without a word; refused in one line."""
    from treesway import validate
    from treesway.render.headless import COMPARES

    kind = COMPARES.get(str(args.compare).replace(" ", "")) if args.compare is not None else None
    for what in ("method", "model"):
        value = getattr(args, what, None)
        if kind == what and value is not None:
            raise validate.ParameterError(f"--{what}: got {value!r} with --compare {args.compare} (the comparison "
                                          f"gives each view its own {what}); leave --{what} out")


def cmd_render(args: argparse.Namespace) -> int:
    from treesway import validate
    from treesway.render.context import GLUnavailable, is_software
    from treesway.render.headless import RenderSettings, parse_size, render_video
    from treesway.render.video import check_writable, output_kind

    seconds = validate.duration("--seconds", _typed(args.seconds), text=True)
    fps = validate.number("--fps", _typed(args.fps), min=1.0, max=240.0, unit="frames/s", text=True)
    warmup = validate.duration("--warmup", _typed(args.warmup), positive=False, text=True)
    size = parse_size(args.size)
    picture = options.picture_options(args)
    kind = output_kind(args.output)  # (before the Path: 'x.gif/' is a folder asked for, not x.gif)
    out = Path(args.output)
    n_frames = 1 if kind == "png" else video_frames(seconds, fps)
    _check_compare_flags(args)
    wind = options.wind_from_args(args)
    dyn = options.dynamics_from_args(args)
    seed = options.seed_from_args(args)
    model = options.tree_from_args(args)
    options.check_leaf_tilt_has_leaves(args, model)
    marks, levels = options.motion_lod_from_args(args, model.n_tree, picture=True)
    camera = options.camera_from_args(args, model)
    options.check_camera_for(args, model, camera)  # before any work
    if kind == "png" and args.seconds is not SECONDS_DEFAULT:
        from treesway.progress import note as still_note

        still_note(f"a .png is one still, the picture after --warmup ({warmup:g} s, in steps of 1/--fps): "
                   "--seconds applies to videos and frame folders only")
    _check_cost(model, wind, dyn, seed, n_frames + int(round(warmup * fps)), fps,
                views=1 if args.compare is None else 2, leaves=not args.no_leaves, drawn=n_frames, size=size)
    # what a killed run left: a frames folder's set finished or removed, a file's temporary removed, and said
    from treesway.fileio import recover_file, recover_sets

    note = recover_sets(out) if kind == "frames" else recover_file(out)
    if note:
        print(f"treesway render: note: {validate.printable(note)}", file=sys.stderr)
    check_writable(out)
    try:
        from treesway.render.context import create_headless_context, renderer_string

        ctx = create_headless_context()
    except GLUnavailable as e:
        print(f"treesway render: error: {printable(e)}", file=sys.stderr)
        return 1
    try:
        samples = options.samples_from_args(args, 0 if is_software(ctx) else 4,
                                            max_samples=getattr(ctx, "max_samples", None))
    except ParameterError:
        ctx.release()
        raise
    settings = RenderSettings(seconds=seconds, fps=fps, size=size, camera=camera, compare=args.compare,
                              samples=samples, warmup=warmup, leaves=not args.no_leaves, arrow=not args.no_arrow,
                              cpu_leaves=args.cpu_leaves, progress=not args.quiet, motion_lod=levels,
                              keep_full=options.keep_full_from_args(args), **picture)
    try:
        stats = render_video(out, model, wind, dyn, seed, settings, ctx=ctx, motion_lod=marks)
    finally:
        gl = renderer_string(ctx)
        ctx.release()
    padded = ""
    if str(stats["path"]).lower().endswith(".mp4") and (size[0] % 2 or size[1] % 2):
        padded = f" (encoded {size[0] + size[0] % 2}x{size[1] + size[1] % 2}: H.264's yuv420p needs even sizes)"
    print(f"wrote {printable(stats['path'])}: {_plural(stats['frames'], 'frame')}, {size[0]}x{size[1]}{padded}, "
          f"{stats['fps']:.1f} frames/s ({gl})")
    trees = _plural(model.n_tree, "tree")
    methods = f"{dyn.method} method, {dyn.model} model" if args.compare is None else \
        "side by side: " + " | ".join(m.strip() for m in str(args.compare).split(","))
    print(f"  {printable(model.name)}, {trees}, {methods}, wind {options.wind_label(wind, args)}")
    if stats["motion_lod_trees"]:
        print(f"  motion LOD: {_plural(stats['motion_lod_trees'], 'tree')} of {model.n_tree} on reduced skeletons "
              f"({stats['motion_lod_levels']} twig generations off; --motion-lod 0 steps every tree in full)")
    return 0
