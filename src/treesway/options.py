"""Command-line options shared by every command, and their conversion to
library parameters. Imports nothing heavy: every command module uses it."""

from __future__ import annotations

import argparse
from pathlib import Path

from . import validate
from .dynamics import METHODS, DynamicsParams, max_threads, set_threads
from .generate import PRESETS
from .validate import ParameterError
from .wind import WindParams


def add_tree_options(p: argparse.ArgumentParser, default_preset: str = "paper") -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--preset", default=None, metavar="P",
                   help=f"named tree: {', '.join(PRESETS)} (default: {default_preset})")
    g.add_argument("--tree", type=Path, default=None, metavar="FILE",
                   help="a tree file (.json or .npz, see docs/tree-format.md)")
    p.add_argument("--planes-per-cluster", default=1, metavar="K",
                   help="leaf-cluster planes per terminal branch for a preset, 1-30 (default 1, as the paper)")
    p.set_defaults(_default_preset=default_preset)


def add_wind_options(p: argparse.ArgumentParser) -> None:
    d = WindParams()
    g = p.add_argument_group("wind")
    g.add_argument("--wind-speed", type=float, default=d.speed, metavar="V",
                   help=f"directional wind |W1|, m/s, 0-100 (default {d.speed})")
    g.add_argument("--wind-dir", type=float, default=d.direction_deg, metavar="DEG",
                   help="direction the wind blows toward, degrees, 0 = +X, 90 = +Z (default 0)")
    g.add_argument("--turbulence", type=float, default=d.turbulence, metavar="T",
                   help=f"largest turbulence value per component, m/s, 0-100 (default {d.turbulence})")
    g.add_argument("--gust", type=float, default=d.gust, metavar="G",
                   help="largest relative change of the wind speed over time, 0-1 (default 0: steady W1)")
    g.add_argument("--gust-dir", type=float, default=d.gust_direction_deg, metavar="DEG",
                   help="largest swing of the wind direction over time, degrees, 0-90 (default 0)")
    g.add_argument("--beta", type=float, default=d.beta, metavar="B",
                   help=f"spectral exponent of the turbulence, 0-6 (default {d.beta:g}; real wind ~5/3)")


def add_method_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--method", default="aero", metavar="M",
                   help=f"branch dynamics: {' or '.join(METHODS)} (default aero)")
    p.add_argument("--sway-trunk", action="store_true",
                   help="let the trunk sway too (the paper holds it fixed)")
    p.add_argument("--threads", default=None, metavar="N",
                   help="threads for the branch dynamics, one tree per thread at a time; the results do not "
                        "depend on it (default: all cores)")


def add_seed_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seed", default=0, metavar="N", help="random seed of wind and noise (default 0)")


def wind_from_args(args: argparse.Namespace) -> WindParams:
    return WindParams(
        speed=validate.number("--wind-speed", args.wind_speed, min=0.0, max=100.0, unit="m/s"),
        direction_deg=validate.number("--wind-dir", args.wind_dir, unit="degrees"),
        turbulence=validate.number("--turbulence", args.turbulence, min=0.0, max=100.0, unit="m/s"),
        beta=validate.number("--beta", args.beta, min=0.0, max=6.0),
        gust=validate.number("--gust", getattr(args, "gust", 0.0), min=0.0, max=1.0),
        gust_direction_deg=validate.number("--gust-dir", getattr(args, "gust_dir", 0.0), min=0.0, max=90.0,
                                           unit="degrees"),
    ).validated()


def dynamics_from_args(args: argparse.Namespace) -> DynamicsParams:
    """The dynamics parameters; also sets the kernels' threads (``--threads``)."""
    method = validate.choice("--method", args.method, METHODS)
    threads_from_args(args)
    return DynamicsParams(method=method, fix_roots=not getattr(args, "sway_trunk", False)).validated()


def threads_from_args(args: argparse.Namespace) -> int:
    """Set the kernels' threads from ``--threads`` (default: all cores); returns the count."""
    n = getattr(args, "threads", None)
    try:
        return set_threads(n)
    except ParameterError:
        raise ParameterError(f"--threads: got {n!r}, expected an integer from 1 to {max_threads()}") from None


def seed_from_args(args: argparse.Namespace) -> int:
    return validate.integer("--seed", args.seed, min=0)


def tree_from_args(args: argparse.Namespace):
    """The TreeModel named by --preset or --tree."""
    from .generate import preset

    if getattr(args, "tree", None) is not None:
        from .treefile import load_tree

        return load_tree(args.tree)
    name = args.preset or args._default_preset
    if name not in PRESETS:
        raise ParameterError(f"--preset: got {name!r}, expected one of {', '.join(PRESETS)}")
    k = validate.integer("--planes-per-cluster", getattr(args, "planes_per_cluster", 1), min=1, max=30)
    return preset(name, planes_per_cluster=k)

