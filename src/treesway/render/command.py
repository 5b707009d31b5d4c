"""``treesway render`` and ``treesway view``: argument parsing only. GL,
PyAV and the window toolkit are imported inside the functions that run a
command, so ``treesway --help`` and ``import treesway`` stay light."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from treesway import options

DEFAULT_OUT = "out/treesway.mp4"


def _add_common(p: argparse.ArgumentParser) -> None:
    options.add_tree_options(p)
    options.add_method_options(p)
    options.add_seed_option(p)
    options.add_wind_options(p)
    g = p.add_argument_group("picture")
    g.add_argument("--camera", default=None, metavar="CAM",
                   help="front, three-quarter, side, top, close, overview, walk, or AZIMUTH,ELEVATION,DISTANCE "
                        "(degrees, degrees, m; azimuth 0 looks along -Z) (default: the scene file's camera, "
                        "else overview for several trees, front for one)")
    g.add_argument("--samples", default=None, metavar="N",
                   help="MSAA samples per pixel, 0 = off (default 0 on a software renderer, 4 on a GPU)")
    g.add_argument("--no-leaves", action="store_true", help="simulate and draw the tree without leaves")
    g.add_argument("--no-arrow", action="store_true", help="hide the wind arrow")
    g.add_argument("--cpu-leaves", action="store_true",
                   help="compute leaf flutter on the CPU and upload every leaf's transform each frame "
                        "(default: in the vertex shader)")
    g.add_argument("--shadows", default="on", metavar="on|off",
                   help="the sun's shadows from a shadow map: leaves and bark onto the ground and each other "
                        "(default on)")
    g.add_argument("--lod-distance", default=None, metavar="M",
                   help="trees farther than M metres from the camera are drawn coarse: fewer tube sides, their "
                        "leaves as leaf-cluster cards (default 40)")
    g.add_argument("--no-lod", action="store_true", help="draw every tree in full detail, however far")


def _picture_options(args) -> dict:
    """``shadows`` and ``lod_distance`` from --shadows, --lod-distance and --no-lod (checked)."""
    from treesway import validate

    from .lod import LOD_DISTANCE_M

    shadows = validate.choice("--shadows", str(args.shadows).strip().lower(), ("on", "off")) == "on"
    if args.no_lod:
        if args.lod_distance is not None:
            raise validate.ParameterError("--no-lod: cannot be combined with --lod-distance")
        return {"shadows": shadows, "lod_distance": None}
    dist = LOD_DISTANCE_M if args.lod_distance is None else validate.number(
        "--lod-distance", _typed(args.lod_distance), min=0.0, min_inclusive=False, max=1e5, unit="m", text=True)
    return {"shadows": shadows, "lod_distance": dist}


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "render", help="render the swaying tree headless to MP4, GIF or PNG frames",
        description="Simulate and render offscreen (EGL; GPU if present, else Mesa's software renderer) "
                    "and write MP4 (H.264), GIF, one PNG still, or a folder of PNG frames, by the "
                    "extension of -o.")
    _add_common(p)
    p.add_argument("--seconds", default=10.0, metavar="S", help="video length, s of simulated time (default 10)")
    p.add_argument("--fps", default=30.0, metavar="F", help="frames per second (default 30)")
    p.add_argument("--size", default="1280x720", metavar="WxH", help="frame size in pixels (default 1280x720)")
    p.add_argument("--warmup", default=3.0, metavar="S",
                   help="simulated seconds before the first frame (default 3)")
    p.add_argument("--compare", default=None, metavar="A,B",
                   help="two simulations side by side, same wind and seed: aero,spring or leafy,leafless")
    p.add_argument("-o", "--output", default=DEFAULT_OUT, metavar="OUT",
                   help=f".mp4, .gif, .png (one still) or a folder name (PNG frames) (default {DEFAULT_OUT})")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_render)

    v = subparsers.add_parser(
        "view", help="interactive window: orbit camera, live wind, method and foliage switches",
        description="Open a window showing the tree swaying in real time. Mouse: drag to orbit, right-drag "
                    "to pan, wheel to zoom; P toggles pull mode (drag a branch to pull it). Press H in the window "
                    "for the keys.")
    _add_common(v)
    v.add_argument("--size", default="1280x720", metavar="WxH", help="window size in pixels (default 1280x720)")
    v.add_argument("--screenshot-dir", default=".", metavar="DIR",
                   help="where F12 saves screenshots (default: current folder)")
    v.add_argument("--pull-log", default=None, metavar="FILE",
                   help="write every frame after the first pull (P, then drag a branch) to FILE when the window "
                        "closes: JSON lines of time, branch, picked point, cursor target and force")
    v.set_defaults(func=cmd_view)


def _samples(args, default: int) -> int:
    from treesway.validate import integer

    if args.samples is None:
        return default
    return integer("--samples", args.samples, min=0, max=16, text=True)


class _Typed(float):
    """A number parsed from the command line that shows as the user typed it
    (``--fps: got -1, expected ...``, not ``got '-1'``)."""

    text: str

    def __new__(cls, text: str) -> _Typed:
        obj = super().__new__(cls, text)
        obj.text = text.strip()
        return obj

    def __repr__(self) -> str:
        return self.text

    __str__ = __repr__


def _typed(value: object) -> object:
    """``value`` as a :class:`_Typed` if it is text that reads as a number;
    anything else unchanged, for the validator to refuse by name."""
    if isinstance(value, str):
        try:
            return _Typed(value)
        except ValueError:
            return value
    return value


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def video_frames(seconds: float, fps: float) -> int:
    """Frames of a video ``seconds`` long at ``fps``: at least one (else
    ParameterError); a note on stderr when rounding changes the length by over 1 %."""
    from treesway.validate import ParameterError

    n = int(round(seconds * fps))
    if n < 1:
        raise ParameterError(f"--seconds: got {seconds:g} s, expected at least one frame at --fps {fps:g} "
                             f"({1 / fps:.4g} s)")
    if abs(n / fps - seconds) > 0.01 * seconds:
        print(f"treesway render: note: {seconds:g} s at {fps:g} frames/s is {seconds * fps:g} frames; "
              f"writing {_plural(n, 'frame')} ({n / fps:.4g} s)", file=sys.stderr)
    return n


def _check_cost(model, wind, dyn, seed: int, frames: int, fps: float, views: int, leaves: bool) -> None:
    """Refuse or announce a long run before any GL work (see :mod:`treesway.budget`)."""
    from treesway import budget
    from treesway.scene import Scene

    sim = Scene(model, wind, dyn, seed=seed).sim
    budget.check("render", sim, views * budget.substeps(sim, 1.0 / fps, frames),
                 model.n_leaf * views if leaves else 0, frames)


VIEW_FRAME_S = 0.05
"""The longest frame step of the viewer, s (it advances by the real frame time, at most this)."""


def _check_realtime(model, wind, dyn, seed: int, leaves: bool = True) -> None:
    """Refuse a tree the viewer cannot step in real time: a frame of
    :data:`VIEW_FRAME_S` estimated at over a second of computing (the leaves'
    transforms counted unless ``leaves`` is False: ``--no-leaves``)."""
    from treesway import budget
    from treesway.scene import Scene
    from treesway.validate import ParameterError

    sim = Scene(model, wind, dyn, seed=seed).sim
    n_sub = budget.substeps(sim, VIEW_FRAME_S, 1)
    est = budget.estimate_s(model.n_branch, n_sub, model.n_leaf if leaves else 0, 1)
    if est > 1.0:
        raise ParameterError(f"this tree needs {n_sub:.3g} dynamics sub-steps for each {VIEW_FRAME_S:g} s frame, "
                             f"roughly {budget.human(est)} of computing per frame: too slow to view live; "
                             "`treesway render` makes a video of it")


def cmd_render(args: argparse.Namespace) -> int:
    from treesway import validate

    from .context import GLUnavailable, is_software
    from .headless import RenderSettings, parse_size, render_video
    from .video import check_writable, output_kind

    seconds = validate.duration("--seconds", _typed(args.seconds), text=True)
    fps = validate.number("--fps", _typed(args.fps), min=1.0, max=240.0, unit="frames/s", text=True)
    warmup = validate.duration("--warmup", _typed(args.warmup), positive=False, text=True)
    size = parse_size(args.size)
    picture = _picture_options(args)
    out = Path(args.output)
    kind = output_kind(out)
    n_frames = 1 if kind == "png" else video_frames(seconds, fps)
    wind = options.wind_from_args(args)
    dyn = options.dynamics_from_args(args)
    seed = options.seed_from_args(args)
    model = options.tree_from_args(args)
    from .camera import camera_for

    camera = options.camera_from_args(args, model)
    camera_for(model, camera)  # validate before any work
    _check_cost(model, wind, dyn, seed, n_frames + int(round(warmup * fps)), fps,
                views=1 if args.compare is None else 2, leaves=not args.no_leaves)
    check_writable(out)
    try:
        from .context import create_headless_context, renderer_string

        ctx = create_headless_context()
    except GLUnavailable as e:
        print(f"treesway render: error: {e}", file=sys.stderr)
        return 1
    samples = _samples(args, 0 if is_software(ctx) else 4)
    settings = RenderSettings(seconds=seconds, fps=fps, size=size, camera=camera, compare=args.compare,
                              samples=samples, warmup=warmup, leaves=not args.no_leaves, arrow=not args.no_arrow,
                              cpu_leaves=args.cpu_leaves, progress=not args.quiet and sys.stderr.isatty(),
                              **picture)
    try:
        stats = render_video(out, model, wind, dyn, seed, settings, ctx=ctx)
    finally:
        gl = renderer_string(ctx)
        ctx.release()
    print(f"wrote {stats['path']}: {_plural(stats['frames'], 'frame')}, {size[0]}x{size[1]}, "
          f"{stats['fps']:.1f} frames/s ({gl})")
    trees = _plural(model.n_tree, "tree")
    methods = f"{dyn.method} method" if args.compare is None else \
        "side by side: " + " | ".join(m.strip() for m in str(args.compare).split(","))
    print(f"  {model.name}, {trees}, {methods}, wind {options.wind_label(wind, args)}")
    return 0


def cmd_view(args: argparse.Namespace) -> int:
    import os

    from .headless import parse_size

    size = parse_size(args.size)
    picture = _picture_options(args)
    wind = options.wind_from_args(args)
    dyn = options.dynamics_from_args(args)
    seed = options.seed_from_args(args)
    model = options.tree_from_args(args)
    from .camera import camera_for

    camera = options.camera_from_args(args, model)
    camera_for(model, camera)
    _check_realtime(model, wind, dyn, seed, leaves=not args.no_leaves)
    pull_log = None
    if args.pull_log is not None:
        from treesway.fileio import prepare_output

        pull_log = prepare_output(args.pull_log, name="--pull-log")
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) and sys.platform.startswith("linux"):
        print("treesway view: error: no display (DISPLAY is not set); for headless video use "
              "`treesway render -o out/treesway.mp4`", file=sys.stderr)
        return 1
    from .viewer import run_viewer

    return run_viewer(model, wind, dyn, seed, size=size, camera=camera,
                      samples=_samples(args, 0), leaves=not args.no_leaves, arrow=not args.no_arrow,
                      screenshot_dir=Path(args.screenshot_dir), cpu_leaves=args.cpu_leaves,
                      pull_log=pull_log, **picture)
