"""Command-line options shared by every command, and their conversion to
library parameters. Imports nothing heavy: every command module uses it."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from treesway import validate
from treesway.dynamics import METHODS, MODELS, DynamicsParams, max_threads, set_threads
from treesway.scene import file as scenefile
from treesway.trees.presets import PRESETS
from treesway.validate import ParameterError
from treesway.wind import (
    NAMED_WINDS,
    WIND_MODELS,
    WindParams,
    named_wind,
    wind_names,
    with_given,
)


def add_tree_options(p: argparse.ArgumentParser, default_preset: str = "paper", forest: bool = True) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--preset", default=None, metavar="P",
                   help=f"named tree: {', '.join(PRESETS)} (default: {default_preset})")
    g.add_argument("--tree", type=Path, default=None, metavar="FILE",
                   help="a tree file (.json or .npz, see docs/tree-format.md)")
    p.add_argument("--scene", type=Path, default=None, metavar="FILE.toml",
                   help="a scene file: trees, a forest, wind, dynamics, camera (docs/scene-format.md); "
                        "flags given on the command line override it")
    if forest:
        p.add_argument("--forest", default=None, metavar="N",
                       help="N trees of the preset, each its own tree seed, scattered "
                            f"{scenefile.DEFAULT_MIN_SPACING_M:g} m apart (with --scene: the forest's count)")
    p.add_argument("--planes-per-cluster", default=None, metavar="K",
                   help="leaf-cluster planes per terminal branch for a single --preset, 1-30 (default 1, as the "
                        "paper); refused with --tree, --scene and --forest")
    p.add_argument("--tree-seed", default=None, metavar="N",
                   help="which individual of the preset: the tree generator's seed, >= 0 (default 0; "
                        "--seed is the wind's)")
    p.add_argument("--tree-params", type=Path, default=None, metavar="FILE.toml",
                   help="override the preset's generator parameters: TreeParams fields, wood and leaf "
                        "properties in a [materials] table (docs/species.md)")
    p.set_defaults(_default_preset=default_preset)


WIND_REPORT = "\0wind-report"
"""``--wind`` given without a name (``treesway analyze --wind``): the wind report."""

DEFAULT_REPORT_WIND = "fresh breeze"
"""The named wind the wind report measures when given none (nor a scene file)."""


def add_wind_options(p: argparse.ArgumentParser, report: bool = False) -> None:
    """The wind flags. ``report``: ``--wind`` may come without a name, which
    asks for the wind report (``treesway analyze --wind``), and
    ``--wind-report`` asks for it too."""
    d = WindParams()
    g = p.add_argument_group("wind (explicit flags override --wind and the scene file)")
    names = ("a named wind of the Beaufort scale: " + ", ".join(wind_names())
             + " (quote names with spaces, or use hyphens: fresh-breeze)")
    if report:
        g.add_argument("--wind", default=None, metavar="NAME", nargs="?", const=WIND_REPORT,
                       help=names + "; default: the paper's wind. --wind with no name: the wind report instead "
                            "of the paper's analysis (see --wind-report)")
        g.add_argument("--wind-report", action="store_true",
                       help="measure the wind field itself instead of simulating trees: spectra, coherence, "
                            "autocorrelation, profile and travelling gusts against the atmosphere's, into "
                            "DIR/wind.json, DIR/wind_*.png and DIR/wind.html, PASS/FAIL per goal; the wind: "
                            f"--wind NAME, else the scene file's, else {DEFAULT_REPORT_WIND.replace(' ', '-')}. "
                            "Same as --wind with no name")
    else:
        g.add_argument("--wind", default=None, metavar="NAME",
                       help=names + "; default: the paper's wind")
    g.add_argument("--wind-speed", type=float, default=None, metavar="V",
                   help=f"directional wind |W1|, m/s, 0-100 (default {d.speed})")
    g.add_argument("--wind-dir", type=float, default=None, metavar="DEG",
                   help="direction the wind blows toward, degrees, 0 = +X, 90 = +Z (default 0)")
    g.add_argument("--turbulence", type=float, default=None, metavar="T",
                   help=f"largest turbulence value per component, m/s, 0-100 (default: the paper wind's "
                        f"{d.turbulence}; the atmospheric wind, --wind NAME or --forest N, takes it as the intensity "
                        "T / (3.7 speed), default its named wind's, IEC 61400-1, e.g. 0.35 at 3.8 m/s)")
    g.add_argument("--gust", type=float, default=None, metavar="G",
                   help="largest relative change of the wind speed over time, 0-1 (default 0: steady W1)")
    g.add_argument("--gust-dir", type=float, default=None, metavar="DEG",
                   help="largest swing of the wind direction over time, degrees, 0-90 (default 0)")
    g.add_argument("--wind-model", default=None, metavar="M",
                   help="the wind model: paper (Eqs. 20-21, 2-D textures) or atmospheric (a 3-D Mann box, "
                        "a height profile, gusts that travel); default atmospheric with --wind NAME, a "
                        "scene file or --forest N, else paper")
    g.add_argument("--canopy-height", type=float, default=None, metavar="H",
                   help="canopy height of the atmospheric wind, m, 0.5-200 (default: the trees' mean height; "
                        "refused in the paper wind model, which has no height profile)")
    g.add_argument("--beta", type=float, default=None, metavar="B",
                   help=f"spectral exponent of the turbulence in the paper wind model, 0-6 (default {d.beta:g}; "
                        "real wind ~5/3; refused in the atmospheric wind, whose spectrum is Mann's)")


def add_method_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--method", default=None, metavar="M",
                   help=f"branch dynamics: {' or '.join(METHODS)} (default aero; spring, the baseline, has only "
                        "the paper model)")
    p.add_argument("--model", default=None, metavar="full|paper",
                   help="mechanics of the aero method: full (whole-tree dynamics: moving bases, inertial "
                        "reactions, relative wind of the world velocity; the trunk sways unless --hold-trunk) or "
                        "paper (each branch on its own spring, the trunk held unless --sway-trunk: the paper's "
                        "model, what treesway analyze measures) (default: the scene file's [dynamics] "
                        "model, else full; with --method spring, paper)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--sway-trunk", action="store_true",
                   help="let the trunk sway (the default in the full model; the paper model holds it)")
    g.add_argument("--hold-trunk", action="store_true",
                   help="hold the trunk still, as the paper does (the default in the paper model)")
    p.add_argument("--collisions", default=None, metavar="on|off",
                   help="branch-branch contact: branches that touch are pushed apart instead of passing through "
                        "each other (default on)")
    p.add_argument("--threads", default=None, metavar="N",
                   help="threads for the branch dynamics, one tree per thread at a time; the results do not "
                        "depend on it (default: all cores)")


def add_motion_lod_option(p: argparse.ArgumentParser, picture: bool) -> None:
    which = ("the trees farther than --lod-distance from the camera at the start, and a scene file's lod = true "
             "trees (default 2; 0: every tree in full; --no-lod: every tree in full)") if picture else \
        "every tree when given (0: none), else a scene file's lod = true trees at 2"
    p.add_argument("--motion-lod", default=None, metavar="LEVELS",
                   help="motion level of detail: a tree steps a reduced skeleton whose last LEVELS twig "
                        "generations (1-8) ride rigidly on the branches they grow on, their leaves, planes and "
                        f"wood lumped there (docs/physics.md); which trees: {which}")


def motion_lod_from_args(args: argparse.Namespace, n_tree: int, picture: bool = False) -> tuple[Any, int]:
    """``(marks, levels)`` for :class:`~treesway.scene.Scene`'s ``motion_lod``
    and ``lod_levels`` from --motion-lod and the scene file's ``lod`` marks:
    marks None (no tree reduced), True (all) or one bool per tree; ``levels``
    0 when motion LOD is off (``picture``: render and view add the far trees
    to the marks later, by the camera)."""
    raw = getattr(args, "motion_lod", None)
    if picture and raw is not None and getattr(args, "no_lod", False):
        raise validate.ParameterError("--no-lod: cannot be combined with --motion-lod")
    levels = 2 if raw is None else validate.integer("--motion-lod", raw, min=0, max=8, text=True)
    if levels == 0 or (picture and getattr(args, "no_lod", False)):
        return None, 0
    spec = scene_from_args(args)
    marks = list(spec.lod_marks()) if spec is not None else [False] * n_tree
    if raw is not None and not picture:
        return True, levels
    return (marks if any(marks) else None), levels


def keep_full_from_args(args: argparse.Namespace) -> tuple[bool, ...] | None:
    """The trees a scene file marks ``lod = false`` (render and view never
    reduce them for their distance), or None."""
    spec = scene_from_args(args)
    keep = spec.full_marks() if spec is not None else ()
    return keep if any(keep) else None


def add_seed_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seed", default=None, metavar="N", help="random seed of wind and noise (default 0)")


def scene_from_args(args: argparse.Namespace) -> scenefile.SceneSpec | None:
    """The scene file (--scene) or the --forest scatter, checked once and kept
    on ``args``; None for a single --preset or --tree."""
    if hasattr(args, "_scene_spec"):
        return args._scene_spec
    spec = None
    scene_path = getattr(args, "scene", None)
    count = getattr(args, "forest", None)
    if scene_path is not None:
        if getattr(args, "preset", None) is not None or getattr(args, "tree", None) is not None:
            raise ParameterError("--scene: cannot be combined with --preset or --tree (the scene file names its "
                                 "trees)")
        if str(scene_path).lower().endswith((".json", ".npz")):
            raise ParameterError(f"--scene: got {str(scene_path)!r}, a tree file by its extension; a tree file goes "
                                 "with --tree (docs/tree-format.md), a scene file is TOML (docs/scene-format.md)")
        spec = scenefile.load_scene(scene_path, name="--scene")
        if count is not None:
            if spec.forest is None:
                raise ParameterError(f"--forest: the scene file {str(scene_path)!r} has no [forest] table to "
                                     "set the count of")
            n = validate.integer("--forest", count, min=1, max=scenefile.MAX_TREES, text=True)
            spec = replace(spec, forest=replace(spec.forest, count=n))
            if spec.n_trees > scenefile.MAX_TREES:
                raise ParameterError(f"--forest: {spec.n_trees} trees in all, expected at most "
                                     f"{scenefile.MAX_TREES}")
    elif count is not None:
        if getattr(args, "tree", None) is not None:
            raise ParameterError("--forest: scatters copies of a preset; cannot be combined with --tree")
        name = args.preset or args._default_preset
        if name not in PRESETS:
            raise ParameterError(f"--preset: got {name!r}{validate.close_hint(name, PRESETS)}, expected one of "
                             f"{', '.join(PRESETS)}")
        spec = scenefile.forest_spec(count, name, seed=0)
    args._scene_spec = spec
    if spec is not None and spec.path is not None:
        _note_off_the_ground(args, spec)
        _note_strays(args, spec)
    return spec


def _who(args: argparse.Namespace) -> str:
    """Who says a note: ``treesway CMD`` (``treesway`` without a command)."""
    return f"treesway {args.command}" if getattr(args, "command", None) else "treesway"


GROUND_NOTE_M = 0.5
"""A scene file's tree whose base stands more than this above or below the ground plane (y = 0) gets a note."""


def _note_off_the_ground(args: argparse.Namespace, spec) -> None:
    """A note on stderr for each scene-file tree that stands off the ground
    plane (render and view draw the ground at y = 0; an engine's terrain is
    its own: the export keeps the height): ``position`` is (x, y, z), Y up,
    where [forest] ``centre`` is (x, z), and a tree at [5, 10, 0] meant as
    (x, z) floats 10 m up."""
    from treesway.validate import printable

    far = [(k, t.position[1]) for k, t in enumerate(spec.trees) if abs(t.position[1]) > GROUND_NOTE_M]
    who = _who(args)
    for k, y in far[:3]:
        where = "above" if y > 0 else "below"
        print(f"{who}: note: scene file "
              f"{printable(str(spec.path))}: tree[{k}] stands {abs(y):.3g} m {where} the ground (position y = "
              f"{y:g}: position is [x, y, z], Y up; render and view draw the ground at y = 0)", file=sys.stderr)
    if len(far) > 3:
        print(f"{who}: note: and {len(far) - 3} more trees off the ground", file=sys.stderr)


STRAY_NOTE_M = 300.0
"""A scene file's tree standing farther than this from every other tree (and
from the forest's area) gets a note: the overview frames every tree, so the
rest of the stand draws small."""


def _note_strays(args: argparse.Namespace, spec) -> None:
    """A note on stderr for a hand-placed tree far from all the others
    (:data:`STRAY_NOTE_M`; a position's unit is the metre: 1600 meant as
    16 m, or a stray digit)."""
    import numpy as np

    from treesway.validate import printable

    xz = np.array([[t.position[0], t.position[2]] for t in spec.trees], np.float64).reshape(-1, 2)
    f = spec.forest
    if xz.shape[0] + (f.count if f is not None else 0) < 2:
        return
    who = _who(args)
    for k in range(xz.shape[0]):
        others = np.delete(xz, k, axis=0)
        near = float(np.min(np.linalg.norm(others - xz[k], axis=1))) if others.size else np.inf
        if f is not None:  # the forest's rectangle
            half = np.array(f.area) / 2.0
            gap = np.maximum(np.abs(xz[k] - np.array(f.centre)) - half, 0.0)
            near = min(near, float(np.linalg.norm(gap)))
        if near > STRAY_NOTE_M:
            print(f"{who}: note: scene file {printable(str(spec.path))}: tree[{k}] stands {near:.0f} m from the "
                  f"nearest other tree (position [{xz[k, 0]:g}, y, {xz[k, 1]:g}] m): the overview frames every "
                  "tree, so the rest of the stand draws small", file=sys.stderr)


WIND_MODEL_FLAGS = {"beta": "--beta", "turbulence": "--turbulence", "canopy_height_m": "--canopy-height"}
"""The wind flags whose meaning depends on the wind model (:func:`treesway.wind.with_given`), by field."""


def wind_from_args(args: argparse.Namespace) -> WindParams:
    """The wind: the paper's, or the scene file's, or --wind NAME, with the
    explicit flags on top (in that order of precedence, lowest first)."""
    spec = scene_from_args(args)
    given = wind_flags_from_args(args)
    # (the file's wind keys checked against the model the run uses: --wind-model over the file's)
    base = spec.wind_params(model=given.get("model")) if spec is not None else WindParams()
    if getattr(args, "wind", None) is not None:
        base = named_wind(args.wind, arg="--wind")
    if "direction_deg" in given and getattr(args, "wind", None) is not None:
        # keeps the IEC component ratios
        base = replace(named_wind(args.wind, direction_deg=given["direction_deg"], arg="--wind"), model=base.model)
    return with_given(replace(base, **given).validated(),
                      {f: n for f, n in WIND_MODEL_FLAGS.items() if f in given}).validated()


def wind_flags_from_args(args: argparse.Namespace) -> dict[str, Any]:
    """The WindParams fields set by explicit wind flags (``--wind-speed``,
    ``--turbulence``, ...), checked; the fields not given are left out."""
    flags = (
        ("speed", "wind_speed", "--wind-speed", dict(min=0.0, max=100.0, unit="m/s")),
        ("direction_deg", "wind_dir", "--wind-dir", dict(min=-36000.0, max=36000.0, unit="degrees")),
        ("turbulence", "turbulence", "--turbulence", dict(min=0.0, max=100.0, unit="m/s")),
        ("beta", "beta", "--beta", dict(min=0.0, max=6.0)),
        ("gust", "gust", "--gust", dict(min=0.0, max=1.0)),
        ("gust_direction_deg", "gust_dir", "--gust-dir", dict(min=0.0, max=90.0, unit="degrees")),
    )
    given: dict[str, Any] = {field: validate.number(flag, getattr(args, attr), **bounds)  # type: ignore[arg-type]
             for field, attr, flag, bounds in flags if getattr(args, attr, None) is not None}
    if getattr(args, "canopy_height", None) is not None:
        given["canopy_height_m"] = validate.number("--canopy-height", args.canopy_height, min=0.5, max=200.0,
                                                   unit="m")
    if getattr(args, "wind_model", None) is not None:
        given["model"] = validate.choice("--wind-model", args.wind_model, WIND_MODELS)
    return given


def _wind_name(args: argparse.Namespace | None) -> str | None:
    """The named wind of a command (``--wind`` or the scene file's), spelt
    with spaces (``fresh breeze``), or None."""
    name = getattr(args, "wind", None) if args is not None else None
    if name is None and args is not None and getattr(args, "_scene_spec", None) is not None:
        name = args._scene_spec.wind.get("name")
    return validate.name_key(name) if name else None


def wind_label(wind: WindParams, args: argparse.Namespace | None = None) -> str:
    """How the wind reads in a command's output."""
    key = _wind_name(args)
    name = None if key is None else validate.printable(key)
    what = f"{name}: " if name else ""
    named = NAMED_WINDS.get(key or "")
    if key and named is not None:
        from treesway.wind import named_wind, turbulence_used

        changed = []
        if wind.speed != named:  # --wind-speed over a named wind's own speed
            changed.append(f"its speed changed (named {named:g} m/s)")
        own, used = turbulence_used(named_wind(key, model=wind.model))[0], turbulence_used(wind)
        # --turbulence (or a scene file's turbulence) over its own: at its own speed, its own turbulence differs
        if getattr(args, "turbulence", None) is not None or (wind.speed == named
                                                             and abs(used[0] - own) > 1e-9 * max(own, 1.0)):
            of = f", intensity {used[2]:.3g}" if used[2] is not None else ""
            changed.append(f"its turbulence changed (named {own:.3g} m/s, now {used[0]:.3g} m/s{of})")
        if changed:
            what = f"{name}, {' and '.join(changed)}: "
    gusts = ""
    if wind.gust > 0 or wind.gust_direction_deg > 0:
        gusts = f", gusts {wind.gust:g} of the speed and {wind.gust_direction_deg:g} deg"
    if wind.step_gust_mps != 0:
        gusts += f", step gust {wind.step_gust_mps:+g} m/s from {wind.step_gust_time_s:g} s"
    # as printed (:g, 6 digits), in [0, 360): 720 and -1e-4 read 0 (the JSON keeps the angle given)
    toward = float(f"{wind.direction_deg % 360.0:g}") % 360.0 + 0.0
    if wind.model == "atmospheric":
        h = "" if wind.canopy_height_m is None else f", canopy {wind.canopy_height_m:.3g} m"
        return f"{what}{wind.speed:g} m/s toward {toward:g} deg, atmospheric{h}{gusts}"
    return (f"{what}{wind.speed:g} m/s toward {toward:g} deg, turbulence {wind.turbulence:.3g}, "
            f"beta {wind.beta:.3g}{gusts}")


def wind_summary(wind: WindParams, args: argparse.Namespace | None = None) -> dict:
    """The wind of a run as ``--json`` reports it (``name``: the named wind, or null)."""
    from treesway.wind import turbulence_used

    turbulence, beta, intensity = turbulence_used(wind)  # (the atmospheric wind's: its intensity's, no beta)
    return {"name": _wind_name(args),
            "speed_m_s": wind.speed, "direction_deg": wind.direction_deg, "turbulence_m_s": turbulence,
            "beta": beta, "gust": wind.gust, "gust_direction_deg": wind.gust_direction_deg,
            "step_gust_m_s": wind.step_gust_mps, "step_gust_time_s": wind.step_gust_time_s,
            "model": wind.model, "canopy_height_m": wind.canopy_height_m, "intensity": intensity}


def dynamics_from_args(args: argparse.Namespace) -> DynamicsParams:
    """The dynamics parameters; also sets the kernels' threads (``--threads``)."""
    spec = scene_from_args(args)
    file = spec.dynamics if spec is not None else {}
    where = f"scene file {spec.path}: [dynamics] " if spec is not None and spec.path is not None else "[dynamics] "
    flag_method = getattr(args, "method", None) is not None
    method_name = "--method" if flag_method or "method" not in file else f"{where}method"
    method = args.method if flag_method else file.get("method", "aero")
    method = validate.choice(method_name, method, METHODS)
    flag_model = getattr(args, "model", None) is not None
    model_name = "--model" if flag_model or "model" not in file else f"{where}model"
    model = args.model if flag_model else file.get("model")
    if model is not None:  # None: the method's own (full for aero, paper for spring)
        model = validate.choice(model_name, str(model).strip().lower(), MODELS)
    if model == "full" and method != "aero":  # (each named where it was given: a flag, or the file's key)
        got = f"--method {method}" if method_name == "--method" else f"[dynamics] method = {method!r}"
        raise validate.ParameterError(f"{model_name}: full is a model of the aero method, got {got} "
                                      "(the spring baseline has only the paper model)")
    fix_roots: bool | None = None  # None: the model's own (full sways the trunk, paper holds it)
    if getattr(args, "sway_trunk", False):
        fix_roots = False
    elif getattr(args, "hold_trunk", False):
        fix_roots = True
    elif "sway_trunk" in file:
        fix_roots = not file["sway_trunk"]
    flag = getattr(args, "collisions", None)
    collisions = (validate.choice("--collisions", str(flag).strip().lower(), ("on", "off")) == "on" if flag is not None
                  else bool(file.get("collisions", True)))
    threads_from_args(args)
    return DynamicsParams(method=method, model=model, fix_roots=fix_roots, collisions=collisions).validated()


def threads_from_args(args: argparse.Namespace) -> int:
    """Set the kernels' threads from ``--threads`` (default: all cores); returns the count."""
    n = getattr(args, "threads", None)
    try:
        return set_threads(None if n is None else validate.integer("--threads", n, min=1, text=True))
    except ParameterError:
        raise ParameterError(f"--threads: got {n!r}, expected an integer from 1 to "
                             f"{max_threads()} (the threads numba may start on this machine)") from None


def seed_from_args(args: argparse.Namespace) -> int:
    if getattr(args, "seed", None) is not None:
        return validate.integer("--seed", args.seed, min=0, max=validate.MAX_SEED, text=True)
    spec = scene_from_args(args)
    return spec.seed if spec is not None else 0


def camera_from_args(args: argparse.Namespace, model) -> str:
    """--camera, else the scene file's camera, else ``overview`` for several
    trees and ``front`` for one."""
    if getattr(args, "camera", None) is not None:
        return str(args.camera)
    spec = scene_from_args(args)
    if spec is not None and spec.camera is not None:
        return spec.camera
    return "overview" if model.n_tree > 1 else "front"


def check_camera_for(args: argparse.Namespace, model, camera: str) -> None:
    """The camera of :func:`camera_from_args` framed on ``model`` (an eye
    below the ground refused), its errors naming where it came from:
    ``--camera``, or the scene file's ``camera.preset`` (a scene file's
    camera was blamed on the flag)."""
    from treesway.render.camera import camera_for

    name = "--camera"
    if getattr(args, "camera", None) is None and getattr(args, "scene", None) is not None:
        name = f"{scenefile._where(Path(args.scene))}camera.preset"  # (as the file's other keys are named)
    camera_for(model, camera, name)


def spec_scene_from_args(args: argparse.Namespace, wind, dynamics, seed: int, leaves):
    """--scene / --forest as a :class:`~treesway.export.recipe.SpecScene`
    (the forest summed up tree by tree, never built whole; the same checks
    as :func:`tree_from_args`), or None: no spec, or trees a summary cannot
    stand for (then :func:`tree_from_args` builds them)."""
    spec = scene_from_args(args)
    if spec is None:
        return None
    what = "--scene" if getattr(args, "scene", None) is not None else "--forest"
    for flag, value in (("--tree-seed", getattr(args, "tree_seed", None)),
                        ("--tree-params", getattr(args, "tree_params", None)),
                        ("--planes-per-cluster", getattr(args, "planes_per_cluster", None))):
        if value is not None:
            raise ParameterError(f"{flag}: applies to a single --preset, not to {what} (a scene file sets "
                                 "tree_seed and params per [[tree]])")
    from treesway.cli import budget
    from treesway.export.recipe import NotSummarized, SpecScene

    budget.check_scene_memory(what, spec)
    budget.check_generator(getattr(args, "command", "") or "", scenefile.generated_params(spec))
    try:
        return SpecScene(spec, wind, dynamics, leaves, seed,
                         progress=not (getattr(args, "quiet", False) or getattr(args, "no_progress", False)))
    except NotSummarized:
        return None


def tree_from_args(args: argparse.Namespace, before_growing: Callable[[], None] | None = None):
    """The TreeModel named by --preset (with --tree-seed, --tree-params) or
    --tree, or every tree of --scene / --forest as one model in the forest
    layout. ``before_growing``: called once the flags are checked, before
    the trees are grown or read (a check of its own that should not wait
    for them: the viewer's display)."""
    ready = before_growing or (lambda: None)
    from treesway.trees.presets import load_tree_params, make_tree

    tree_seed = getattr(args, "tree_seed", None)
    params_file = getattr(args, "tree_params", None)
    planes = getattr(args, "planes_per_cluster", None)
    spec = scene_from_args(args)
    if spec is not None:

        for flag, value in (("--tree-seed", tree_seed), ("--tree-params", params_file),
                            ("--planes-per-cluster", planes)):
            if value is not None:
                what = "--scene" if getattr(args, "scene", None) is not None else "--forest"
                raise ParameterError(f"{flag}: applies to a single --preset, not to {what} (a scene file sets "
                                     "tree_seed and params per [[tree]])")
        from treesway.cli import budget

        budget.check_scene_memory("--scene" if getattr(args, "scene", None) is not None else "--forest", spec)
        budget.check_generator(getattr(args, "command", "") or "", scenefile.generated_params(spec))
        ready()
        return scenefile.build_forest(spec, progress=not (getattr(args, "quiet", False)
                                                           or getattr(args, "no_progress", False)))
    if getattr(args, "tree", None) is not None:
        from treesway.trees.treefile import load_tree

        for flag, value in (("--tree-seed", tree_seed), ("--tree-params", params_file),
                            ("--planes-per-cluster", planes)):
            if value is not None:
                raise ParameterError(f"{flag}: applies to a --preset, not to a tree file (--tree), whose "
                                     "branches and cluster planes are fixed")
        ready()
        try:
            return load_tree(args.tree)
        except ParameterError as e:  # say which flag gave the file
            raise ParameterError(f"--tree: {e}") from None
    name = args.preset or args._default_preset
    if name not in PRESETS:
        raise ParameterError(f"--preset: got {name!r}{validate.close_hint(name, PRESETS)}, expected one of "
                             f"{', '.join(PRESETS)}")
    k = 1 if planes is None else validate.integer("--planes-per-cluster", planes, min=1, max=30, text=True)
    seed = 0 if tree_seed is None else validate.integer("--tree-seed", tree_seed, min=0, max=validate.MAX_SEED,
                                                        text=True)
    overrides = load_tree_params(params_file, name="--tree-params") if params_file is not None else {}
    where = f"--tree-params {params_file}: " if params_file is not None else ""
    from treesway.cli import budget
    from treesway.trees.presets import tree_params

    budget.check_generator(getattr(args, "command", "") or "", tree_params(name, overrides, where=where))
    ready()
    return make_tree(name, seed=seed, overrides=overrides, planes_per_cluster=k, where=where)


# ---- the picture: render and view ------------------------------------------


def add_picture_options(p: argparse.ArgumentParser) -> None:
    add_tree_options(p)
    add_method_options(p)
    add_motion_lod_option(p, picture=True)
    add_seed_option(p)
    add_wind_options(p)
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
    g.add_argument("--wind-sheen", default="on", metavar="on|off",
                   help="the gusts as paler foliage: leaves and leaf-cluster cards lighten toward their underside "
                        "colour where the wind at their branch beats the stand's mean at that height (default on)")
    g.add_argument("--lod-distance", default=None, metavar="M",
                   help="trees farther than M metres from the camera are drawn coarse: fewer tube sides, their "
                        "leaves as leaf-cluster cards (default 40)")
    g.add_argument("--no-lod", action="store_true",
                   help="draw and step every tree in full detail, however far (not with --motion-lod)")
    add_leaf_tilt_option(g)


def add_leaf_tilt_option(g) -> None:
    g.add_argument("--leaf-tilt", default=None, metavar="DEG",
                   help="the largest turn of a leaf blade away from the wind across it, degrees 0-90 "
                        "(LeafParams.tilt_deg: half of it where that wind is 3 m/s; in render and view the near "
                        "trees only, the leaf-cluster cards of far ones do not turn) (default 0, the paper's leaves)")


def leaf_params_from_args(args):
    """The LeafParams of --leaf-tilt (None: the defaults)."""
    from treesway import validate
    from treesway.leaves import LeafParams

    if getattr(args, "leaf_tilt", None) is None:
        return None
    deg = validate.number("--leaf-tilt", typed(args.leaf_tilt), min=0.0, max=90.0, unit="degrees", text=True)
    return LeafParams(tilt_deg=deg)


def check_leaf_tilt_has_leaves(args, model) -> None:
    """``--leaf-tilt`` for trees without leaves (a leafless preset or tree
    file) would do nothing: refused in one line."""
    from treesway import validate

    if getattr(args, "leaf_tilt", None) is not None and model.n_leaf == 0:
        raise validate.ParameterError(f"--leaf-tilt: {validate.printable(model.name)!r} has no leaves to tilt")


def picture_options(args) -> dict:
    """``shadows``, ``wind_sheen``, ``lod_distance`` and ``leaf_params`` from
    --shadows, --wind-sheen, --lod-distance, --no-lod and --leaf-tilt (checked)."""
    from treesway import validate
    from treesway.render.lod import LOD_DISTANCE_M

    if getattr(args, "leaf_tilt", None) is not None and getattr(args, "no_leaves", False):
        raise validate.ParameterError("--leaf-tilt: with --no-leaves no leaf is drawn to tilt (as export refuses "
                                      "it where no leaf flutter is baked)")
    shadows = validate.choice("--shadows", str(args.shadows).strip().lower(), ("on", "off")) == "on"
    sheen = validate.choice("--wind-sheen", str(args.wind_sheen).strip().lower(), ("on", "off")) == "on"
    if args.no_lod:
        if args.lod_distance is not None:
            raise validate.ParameterError("--no-lod: cannot be combined with --lod-distance")
        return {"shadows": shadows, "wind_sheen": sheen, "lod_distance": None,
                "leaf_params": leaf_params_from_args(args)}
    dist = LOD_DISTANCE_M if args.lod_distance is None else validate.number(
        "--lod-distance", typed(args.lod_distance), min=0.0, min_inclusive=False, max=1e5, unit="m", text=True)
    return {"shadows": shadows, "wind_sheen": sheen, "lod_distance": dist, "leaf_params": leaf_params_from_args(args)}


SAMPLE_COUNTS = (0, 1, 2, 4, 8, 16)
"""The multisample counts ``--samples`` takes (0 and 1: off); OpenGL drivers
take powers of two and refuse the rest when the framebuffer is made."""


def samples_from_args(args, default: int, max_samples: int | None = None) -> int:
    """``--samples``, checked: one of :data:`SAMPLE_COUNTS` and, where the
    OpenGL context is known, at most what it supports (``max_samples``)."""
    from treesway.validate import ParameterError, integer

    if args.samples is None:
        return default if max_samples is None else min(default, max_samples)
    n = integer("--samples", args.samples, min=0, max=16, text=True)
    if n not in SAMPLE_COUNTS:
        raise ParameterError(f"--samples: got {n}, expected 0 (off) or a power of two: 2, 4, 8 or 16")
    if max_samples is not None and n > max(int(max_samples), 1):
        raise ParameterError(f"--samples: got {n}, expected at most {int(max_samples)}, the most this OpenGL "
                             "context supports (0 turns multisampling off)")
    return n


class Typed(float):
    """A number parsed from the command line that shows as the user typed it
    (``--fps: got -1, expected ...``, not ``got '-1'``)."""

    text: str

    def __new__(cls, text: str) -> Typed:
        obj = super().__new__(cls, text)
        obj.text = text.strip()
        return obj

    def __repr__(self) -> str:
        return self.text

    __str__ = __repr__


def typed(value: object) -> object:
    """``value`` as a :class:`Typed` if it is text that reads as a number;
    anything else unchanged, for the validator to refuse by name."""
    if isinstance(value, str):
        try:
            return Typed(value)
        except ValueError:
            return value
    return value
