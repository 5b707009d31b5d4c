"""``treesway export``: bake the motion and write .glb, .vat/, .usda/.usdc/.usdz, .npz or .csv.

The flags are checked here and named in errors; the work is
:func:`treesway.export.save`, the same call a Python user makes. Only
argparse and the shared option helpers load at import time; the simulation
and pygltflib load when the command runs.
"""

from __future__ import annotations

import argparse
import os
from typing import Any

from treesway.cli import options

DEFAULT_SECONDS = 10.0
DEFAULT_FPS = 30.0
DEFAULT_WARMUP_S = 5.0
DEFAULT_LOOP_FADE_S = 1.0
DEFAULT_FLUTTER_TARGETS = 4
DEFAULT_TUBE_SIDES = 16
DEFAULT_MAX_JOINTS = 256
DEFAULT_FOREST_MAX_JOINTS = 128
DEFAULT_KEYFRAME_TOLERANCE_M = 5e-4
DEFAULT_WIND_DIRS = "0"
RIGS = ("skin", "nodes")


USDA_NOTE_BYTES = 50_000_000
"""A ``.usda`` at least this large gets a note that ``.usdc`` is the binary form
(``birch``, 1 s at 30 fps: 153 MB as ``.usda``, 42 MB as ``.usdc``, written in half the time)."""


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "export", help="bake the motion into glTF 2.0 (.glb), vertex animation textures (.vat/), USD "
                       "(.usda, .usdc, .usdz) or a motion table (.npz, .csv)",
        description="Simulate the tree and write the baked animation: a binary glTF 2.0 file (.glb: per tree "
                    "one skinned bark mesh and one leaf mesh, a skin with rotation keyframes, leaf flutter as "
                    "morph targets; --rig nodes: a node and a mesh per branch), vertex animation textures in "
                    "the SideFX Labs VAT 3.0 rigid-body layout (a folder NAME.vat/), USD with UsdSkel (.usda, "
                    ".usdc, .usdz) or a per-frame table of branch rotations and tips (.npz or .csv). "
                    "See docs/export.md.")
    options.add_tree_options(p)
    options.add_method_options(p)
    options.add_seed_option(p)
    options.add_wind_options(p)
    g = p.add_argument_group("clip")
    g.add_argument("--seconds", type=float, default=DEFAULT_SECONDS, metavar="S",
                   help=f"clip length, s (default {DEFAULT_SECONDS:g})")
    g.add_argument("--fps", type=float, default=DEFAULT_FPS, metavar="F",
                   help=f"keyframes per second (default {DEFAULT_FPS:g})")
    g.add_argument("--warmup", type=float, default=DEFAULT_WARMUP_S, metavar="S",
                   help=f"simulated time before the first frame, s, so the clip starts in steady sway "
                        f"(default {DEFAULT_WARMUP_S:g})")
    g.add_argument("--loop", action="store_true",
                   help="cross-fade the end of the clip into its start so it loops without a jump")
    g.add_argument("--loop-fade", type=float, default=None, metavar="S",
                   help=f"length of that cross-fade, s (default {DEFAULT_LOOP_FADE_S:g}; only with --loop or "
                        "--winds, whose clips loop)")
    g = p.add_argument_group("wind set (one rig, an animation per wind; docs/export.md)")
    g.add_argument("--winds", default=None, metavar="NAME,NAME,...",
                   help="bake one looping clip per named wind (and per --wind-dirs direction) and write them as "
                        "animations WIND@DEG (fresh-breeze@0) of one skinned rig in one .glb, the joints chosen "
                        "over all of them, so an engine can blend them; the names as for --wind, hyphenated; "
                        "not with --wind, --wind-speed or --wind-dir (default: off, one clip)")
    g.add_argument("--wind-dirs", default=None, metavar="DEG,...",
                   help=f"with --winds: the directions the winds blow toward, degrees in [0, 360), 0 = +X, "
                        f"90 = +Z; a clip per wind and direction (default {DEFAULT_WIND_DIRS})")
    g = p.add_argument_group("glTF")
    g.add_argument("--no-leaves", action="store_true", help="leave the leaves out of the .glb")
    options.add_leaf_tilt_option(g)
    g.add_argument("--flutter-targets", default=None, metavar="K",
                   help=f"morph targets for the leaf flutter (per tree leaf mesh; per cluster with --rig nodes), "
                        f"0 for rigid leaves, at most the clip's frames (default {DEFAULT_FLUTTER_TARGETS}; 0 with "
                        "--target godot)")
    g.add_argument("--tube-sides", default=None, metavar="N",
                   help=f"vertices per ring of a trunk's tube; two fewer per depth level, at least 5 "
                        f"(default {DEFAULT_TUBE_SIDES}, as the renderer)")
    g.add_argument("--rig", default=None, metavar="R",
                   help="skin: per tree one skinned mesh per material and a skeleton; nodes: a node and a mesh "
                        "per branch (default skin; .glb only)")
    g.add_argument("--max-joints", default=None, metavar="N",
                   help=f"joint budget per tree (skinned .glb, VAT pieces, USD joints): the joints that matter "
                        f"most for the motion are kept, the other branches move rigidly with their nearest kept "
                        f"ancestor (default {DEFAULT_MAX_JOINTS} for one tree, {DEFAULT_FOREST_MAX_JOINTS} per tree "
                        f"in a forest)")
    g.add_argument("--no-quantize", action="store_true",
                   help="write the skinned .glb in float32 (no KHR_mesh_quantization, float rotations), for tools "
                        "that do not read quantised glTF; about twice the size")
    g.add_argument("--keyframe-tolerance", default=None, metavar="M",
                   help=f"skinned .glb: leave out a joint's keyframes where linear interpolation moves no tip it "
                        f"carries more than M metres from the simulation (0 keeps every frame; default "
                        f"{DEFAULT_KEYFRAME_TOLERANCE_M:g})")
    g.add_argument("--compress", default="none", metavar="C",
                   help="none, or meshopt: repack the .glb with EXT_meshopt_compression (gltfpack, from npm: "
                        "npm ci --prefix tools in a checkout, or npm install -g gltfpack; three.js needs "
                        "MeshoptDecoder) (default none)")
    g = p.add_argument_group("engine target (docs/export.md)")
    g.add_argument("--target", default=None, metavar="T",
                   help="the engine the file is for. For NAME.vat/: houdini (right-handed Y-up metres, as glTF: the "
                        "layout written without the flag), unity (left-handed Y-up metres, x negated) or unreal "
                        "(left-handed Z-up centimetres, (x, z, y) x 100): the textures and the pivots are written "
                        "in that engine's axes and units, and unity and unreal add NAME_import.json and "
                        "NAME_import.md (texture, mesh and material settings). For a skinned .glb: godot (Godot 3's "
                        "fallback: no leaf-flutter morph targets and float32, as --no-quantize --flutter-targets "
                        "0; Godot 3.2.3 draws morph targets on a skinned mesh displaced). Not for other outputs "
                        "(default: houdini for .vat/, none for .glb)")
    g = p.add_argument_group("distributed bake (pip install 'treesway[distributed]'; docs/distributed.md)")
    d = g.add_mutually_exclusive_group()
    d.add_argument("--workers", default=None, metavar="N",
                   help="bake on a local Dask cluster of N worker processes: each simulates its share of the "
                        "trees for the whole clip; the result is the same as without (unless --tiles)")
    d.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="bake on the existing Dask cluster whose scheduler is at ADDRESS (e.g. tcp://host:8786)")
    g.add_argument("--tiles", default=None, metavar="N",
                   help="with --workers or --scheduler (not -o NAME/): cut the forest into N spatial tiles of "
                        "about equal work, "
                        "one task each, each also simulating the trees whose crowns can touch its own (a halo, "
                        "--tile-halo rings): a dense forest with contact spreads over the workers, and contact "
                        "across a tile's edge is approximate (default: the groups of trees that cannot touch, "
                        "exact)")
    g.add_argument("--tile-halo", default=None, metavar="RINGS",
                   help="rings of neighbouring trees each tile simulates beside its own, 0-8 (default 1)")
    p.add_argument("--memory-limit", default=None, metavar="GIB",
                   help="the most memory the recorded motion may take, GiB: a longer run is refused before it "
                        "starts (default 4, see docs/guarantees.md; a forest of a hundred trees for 10 s needs "
                        "about 2.6)")
    p.add_argument("--leaf-angles", action="store_true",
                   help="also store every leaf's flutter angles in a .npz table (large: 12 bytes per leaf "
                        "and frame; .npz only)")
    p.add_argument("-o", "--output", required=True, metavar="FILE",
                   help="output: .glb (glTF 2.0), NAME/ (a folder: a .glb per individual and scene.json, written by "
                        "the bake's tasks), NAME.vat/ (a folder of vertex animation textures), .usda, "
                        ".usdc or .usdz (USD), .npz or .csv (motion table)")
    p.add_argument("--quiet", action="store_true", help="no progress bar or lines; print only the result")
    p.set_defaults(func=run)
    return p


def _idle_note(ran: dict) -> str:
    """Why a distributed bake left workers idle, as its summary says it (the
    bake's own note gives the same reasons): contact joined trees into
    groups, or (every group one tree) a task holds two trees or more."""
    n_workers = ran.get("workers")
    if not n_workers or ran["tasks"] >= n_workers:
        return ""
    if ran.get("largest_group", 1) > 1:
        return (" (fewer tasks than workers: branch contact keeps trees that can touch in one task; "
                "--collisions off bakes each tree on its own)")
    return " (fewer tasks than workers: a task holds at least two trees)"


def _check_leaf_tilt(args, ep, model=None) -> None:
    """``--leaf-tilt`` where the output bakes no leaf angles (a VAT, no
    flutter targets, Godot's glb, no leaves, a table without
    ``--leaf-angles``) or the trees have no leaves would do nothing: refused
    in one line."""
    from treesway.validate import ParameterError

    if model is not None:
        options.check_leaf_tilt_has_leaves(args, model)
    if getattr(args, "leaf_tilt", None) is not None and not ep.bake.leaves:

        raise ParameterError("--leaf-tilt: this output bakes no leaf flutter (a .vat/ or .csv, --flutter-targets 0, "
                             "--target godot, --no-leaves, or a .npz without --leaf-angles), so the blades' turn "
                             "would not reach it")


# the outputs each option changes ("skin", "nodes": a .glb of that rig; "usd": .usda, .usdc, .usdz; "/": a NAME/
# folder of skinned .glb files); given for any other output it would do nothing, so it is refused
_OUTPUT_NAMES = {"skin": "a skinned .glb", "nodes": "a .glb with --rig nodes", ".vat": "a NAME.vat/ folder",
                 "usd": "USD", ".npz": "a .npz table", ".csv": "a .csv table", "/": "a NAME/ folder of .glb files"}
_APPLIES = {
    "--no-leaves": ("skin", "nodes", ".vat", "usd", "/"),
    "--tube-sides": ("skin", "nodes", ".vat", "usd", "/"),
    "--rig": ("skin", "nodes", "/"),  # (a folder takes skin only: refused by its own check)
    "--max-joints": ("skin", ".vat", "usd", "/"),
    "--no-quantize": ("skin", "/"),
    "--keyframe-tolerance": ("skin", "/"),
    "--flutter-targets": ("skin", "nodes", "usd", "/"),
    "--leaf-angles": (".npz",),
}


def _check_options_apply(args, ext: str, rig: str) -> None:
    """An option given for an output it does not change (``--tube-sides``
    for a .npz table, ``--max-joints`` with ``--rig nodes``, ...): refused in
    one line that says which outputs it is for, rather than ignored."""
    from treesway.validate import ParameterError

    kind = {".glb": rig, ".usda": "usd", ".usdc": "usd", ".usdz": "usd"}.get(ext, ext)
    if args.no_leaves and args.leaf_angles:
        raise ParameterError("--leaf-angles: asks for every leaf's angles, and --no-leaves leaves the leaves out; "
                             "leave one out")
    given = {"--no-leaves": args.no_leaves, "--tube-sides": args.tube_sides is not None,
             "--rig": args.rig is not None, "--max-joints": args.max_joints is not None,
             "--no-quantize": args.no_quantize, "--keyframe-tolerance": args.keyframe_tolerance is not None,
             "--flutter-targets": args.flutter_targets is not None, "--leaf-angles": args.leaf_angles}
    for flag, outputs in _APPLIES.items():
        if given[flag] and kind not in outputs:
            where = ", ".join(_OUTPUT_NAMES[k] for k in outputs)
            raise ParameterError(f"{flag}: does nothing for {_OUTPUT_NAMES.get(kind, ext)} (it is for {where}); "
                                 "leave it out")
    if args.no_leaves and args.flutter_targets is not None:
        raise ParameterError(f"--flutter-targets: got {args.flutter_targets!r} with --no-leaves (no leaves to "
                             "flutter); leave one out")


def run(args: argparse.Namespace) -> int:
    import sys
    import time

    from treesway import validate
    from treesway.cli import budget
    from treesway.export.api import check_joint_budget, save
    from treesway.export.distributed import DistributedBakeError, groups_phrase
    from treesway.export.motion import PLAN_FLAGS, frame_count, plan
    from treesway.export.options import GltfOptions
    from treesway.export.write import check_output_path
    from treesway.scene import Scene

    path, ext = check_output_path(args.output, name="-o", create=False)  # the name only; the folder after the options
    seconds = validate.duration("--seconds", args.seconds)
    fps = validate.positive("--fps", args.fps, "frames/s")
    warmup = validate.duration("--warmup", args.warmup, positive=False)
    makes_a_wind_set = getattr(args, "winds", None) is not None or getattr(args, "wind_dirs", None) is not None
    if args.winds is not None and ext != ".glb":  # (before the clip's checks: the output is the first thing wrong)
        raise validate.ParameterError(f"-o: got {args.output!r}, expected a .glb file with --winds (one skinned rig "
                                      "with an animation per wind)")
    if args.loop_fade is not None and not args.loop and not makes_a_wind_set:  # (a wind set's clips loop)
        raise validate.ParameterError(f"--loop-fade: got {args.loop_fade:g} s without --loop (the cross-fade is the "
                                      "loop's; add --loop, or leave --loop-fade out)")
    fade = validate.duration("--loop-fade", DEFAULT_LOOP_FADE_S if args.loop_fade is None else args.loop_fade)
    options.leaf_params_from_args(args)  # --leaf-tilt, checked before any work
    # a clip's bounds, as every bake checks them (at most 1000 frames/s, ...), named by the flags
    plan(seconds, fps, warmup_s=warmup, loop=bool(args.loop) or makes_a_wind_set, loop_fade_s=fade, names=PLAN_FLAGS)
    n_frames = frame_count(seconds, fps) + 1
    length = (n_frames - 1) / fps
    if abs(length - seconds) > 0.01 * seconds and not args.quiet:
        print(f"treesway export: note: {seconds:g} s at {fps:g} frames/s is {seconds * fps:g} frame intervals; "
              f"the clip is {n_frames - 1} intervals ({length:.4g} s)", file=sys.stderr)
    from treesway.export.targets import ALL as TARGETS
    from treesway.export.targets import GODOT, check_target

    target = None if args.target is None else validate.choice("--target", args.target, TARGETS)
    flutter = (DEFAULT_FLUTTER_TARGETS if args.flutter_targets is None else
               validate.integer("--flutter-targets", args.flutter_targets, min=0, max=32, text=True))
    if args.flutter_targets is not None and flutter > n_frames and not makes_a_wind_set:  # (a set: its clips' frames)
        raise validate.ParameterError(f"--flutter-targets: got {args.flutter_targets!r}, expected at most the clip's "
                                      f"{n_frames} frames (a motion of {n_frames} frames has no more than {n_frames} "
                                      "shapes; more would be empty targets an engine still draws)")
    if target == GODOT and args.flutter_targets is not None and flutter > 0:
        raise validate.ParameterError(f"--flutter-targets: got {args.flutter_targets!r}, expected 0 with --target "
                                      "godot (Godot 3 draws morph targets on a skinned mesh displaced)")
    gopt = GltfOptions(leaves=not args.no_leaves,
                       flutter_targets=flutter,
                       tube_sides=DEFAULT_TUBE_SIDES if args.tube_sides is None else
                       validate.integer("--tube-sides", args.tube_sides, min=3, max=64, text=True),
                       rig="skin" if args.rig is None else validate.choice("--rig", args.rig, RIGS),
                       max_joints=None if args.max_joints is None else
                       validate.integer("--max-joints", args.max_joints, min=1, max=65535, text=True),
                       quantize=not args.no_quantize,
                       keyframe_tolerance_m=DEFAULT_KEYFRAME_TOLERANCE_M if args.keyframe_tolerance is None else
                       validate.number("--keyframe-tolerance", args.keyframe_tolerance, min=0.0, max=1.0, unit="m",
                                       text=True),
                       compress=validate.choice("--compress", args.compress, ("none", "meshopt")),
                       target=target)
    check_target(gopt.target, ext, gopt.compress, name="--target", compress_name="--compress", rig=gopt.rig)
    _check_options_apply(args, ext, gopt.rig)
    if gopt.compress != "none":
        from treesway.export.compress import check_compress

        check_compress(gopt.compress, ext, name="--compress")
    workers = None if args.workers is None else validate.integer("--workers", args.workers, min=1, max=1024,
                                                                 text=True)
    if workers is not None or args.scheduler is not None:
        from treesway.export.distributed import check_scheduler, check_workers, need_distributed

        if args.scheduler is not None:  # its form, before anything is imported or connected
            check_scheduler(args.scheduler, name="--scheduler")
        if workers is not None:
            check_workers(workers, name="--workers")

        need_distributed("--scheduler" if args.scheduler is not None else "--workers")
    tiles = None
    halo = 1 if args.tile_halo is None else validate.integer("--tile-halo", args.tile_halo, min=0, max=8, text=True)
    if args.tiles is not None:
        from treesway.export.api import check_tiles

        distributed = workers is not None or args.scheduler is not None
        tiles, halo = check_tiles(validate.integer("--tiles", args.tiles, min=1, max=4096, text=True), halo,
                                  distributed, ext == "/", "--tiles", "--tile-halo", "--workers or --scheduler")
    elif args.tile_halo is not None:
        raise validate.ParameterError("--tile-halo: applies with --tiles")
    limit = None if args.memory_limit is None else validate.memory_limit_gib("--memory-limit", args.memory_limit,
                                                                             text=True)
    if args.winds is not None or args.wind_dirs is not None:
        return _run_wind_set(args, path, ext, seconds, fps, warmup, fade, n_frames, gopt, workers, limit)
    wind = options.wind_from_args(args)
    dyn = options.dynamics_from_args(args)
    seed = options.seed_from_args(args)
    leaves = options.leaf_params_from_args(args)
    from treesway.export.api import is_sharded

    scene: Any = None
    if is_sharded(ext, workers is not None or args.scheduler is not None):
        # the tasks write the output: a scene spec's forest is summed up tree by tree, never built here
        scene = options.spec_scene_from_args(args, wind, dyn, seed, leaves)
    model = scene.model if scene is not None else options.tree_from_args(args)
    gopt_model = gopt.for_model(model)
    if ext in (".glb", ".vat", ".usda", ".usdc", ".usdz", "/") and not (ext == ".glb" and gopt_model.rig == "nodes"):
        check_joint_budget(model, gopt_model.joints, name="--max-joints")  # before the scene is built
    if scene is None:
        scene = Scene(model, wind, dyn, seed=seed, leaves=leaves)

    def check(ep) -> None:  # the command line's own checks, named by its flags, before anything is made
        _check_leaf_tilt(args, ep, scene.model)
        if limit is None:
            budget.check_memory("--seconds/--fps", ep.series_bytes, limit_flag="--memory-limit")
        elif ep.series_bytes > limit * 2**30:
            raise validate.ParameterError(f"--seconds/--fps: the run would keep about {ep.series_bytes / 2**30:.3g} "
                                          f"GiB of series in memory, over --memory-limit {limit:g} GiB; shorten "
                                          "the run")
        budget.check("export", scene.sim, budget.substeps(scene.sim, 1.0 / fps, ep.n_steps), ep.n_leaf, ep.n_steps)

    # what a killed run left: the VAT folder's set finished or removed, a file's temporary removed, and said
    from treesway.fileio import recover_file, recover_sets

    note = recover_sets(path) if ext in (".vat", "/") else recover_file(path)
    if note:
        print(f"treesway export: note: {validate.printable(note)}", file=sys.stderr)
    t0 = time.perf_counter()
    try:
        out = str(path) + "/" if ext == "/" else path  # NAME/: the folder output
        res = save(scene, out, seconds=seconds, fps=fps, warmup_s=warmup, loop=args.loop, loop_fade_s=fade,
                   gltf_options=gopt, leaf_angles=args.leaf_angles, progress=not args.quiet,
                   memory_limit_gib=limit,
                   workers=workers, scheduler=args.scheduler, check=check, max_joints_name="--max-joints",
                   path_name="-o", workers_name="--workers", scheduler_name="--scheduler",
                   tiles=tiles, tile_halo=halo, tiles_name="--tiles")
    except DistributedBakeError as e:
        print(f"treesway export: error: {validate.printable(e)}", file=sys.stderr)
        return 3
    motion_frames, clip_s = n_frames, (n_frames - 1) / fps
    ran = res.distributed
    gopt = gopt_model
    wall = time.perf_counter() - t0
    size = res.size_bytes
    human = f"{size / 1e6:.2f} MB" if size >= 1e5 else f"{size / 1e3:.1f} kB"
    what = f"{motion_frames} frames at {fps:g} fps ({clip_s:g} s{', looped' if args.loop else ''})"
    packed = ", meshopt-compressed" if getattr(gopt, "compress", "none") == "meshopt" else ""
    print(f"wrote {validate.printable(path)} ({human}, {size} bytes{packed}): {validate.printable(model.name)}, "
          f"{model.n_branch} branches, {what}, "
          f"baked and written in {wall:.1f} s")
    if ran is not None:
        def s(n: int) -> str:
            return "s" if n != 1 else ""

        n_workers = ran.get("workers")
        idle = _idle_note(ran)
        where = f"on {n_workers} Dask worker{s(n_workers)}" if n_workers else "in this process"
        if "tiles" in ran:
            print(f"  baked {where}: {model.n_tree} tree{s(model.n_tree)} in {ran['tiles']} tile{s(ran['tiles'])} "
                  f"({ran['halo_trees']} halo simulation{s(ran['halo_trees'])} beside the tiles' own trees), "
                  f"{ran['worker_s']:.1f} s of worker time")
        else:
            print(f"  baked {where}: {model.n_tree} tree{s(model.n_tree)} in "
                  f"{groups_phrase(ran['groups'], ran['largest_group'])}, "
                  f"{ran['tasks']} task{s(ran['tasks'])}, {ran['worker_s']:.1f} s of worker time{idle}")
    if res.index is not None and ran is not None:
        idx = res.index
        if res.format == "/":
            n_ind = len(idx["individuals"])
            what = f"{n_ind} .glb file{'s' if n_ind != 1 else ''} (one per individual) and scene.json"
        else:
            from treesway.export.shards import tree_layer_folder
            from treesway.export.usd import texture_folder

            what = (f"{len(idx['trees'])} tree layers (payloads) in {validate.printable(tree_layer_folder(path))}"
                    f"{os.sep}, textures in {validate.printable(texture_folder(path))}{os.sep}")
        print(f"  {what}; tip error RMS {idx['tip_error_rms_cm']:.2f} cm, max {idx['tip_error_max_cm']:.2f} cm; "
              f"the client received {ran['bytes_received']} bytes from the tasks "
              f"({ran['bytes_received'] / model.n_tree:.0f} a tree)")
    st = res.stats
    if st is not None and getattr(st, "n_joints", None):
        joints = ", ".join(str(j) for j in st.n_joints) if len(st.n_joints) <= 4 else f"{max(st.n_joints)} at most"
        print(f"  joints: {joints} (budget {gopt.joints}) for {model.n_branch} branches; tip error against the "
              f"full simulation over the clip: RMS {st.tip_error_rms_cm:.2f} cm, max {st.tip_error_max_cm:.2f} cm")
        if getattr(st, "keyframes_total", 0):
            what = "quantised, " if gopt.quantize else ""
            print(f"  {what}{st.keyframes_kept} of {st.keyframes_total} joint keyframes kept "
                  f"(tolerance {gopt.keyframe_tolerance_m:g} m); the joint budget alone: RMS "
                  f"{st.joint_budget_error_rms_cm:.2f} cm, max {st.joint_budget_error_max_cm:.2f} cm")
    if gopt.target == GODOT:
        print("  target godot: no leaf-flutter morph targets, float32 (what Godot 3 draws right)")
    elif gopt.target is not None and ext == ".vat":
        from treesway.export.targets import TARGETS as VAT_TARGETS

        t = VAT_TARGETS[gopt.target]
        extra = (f"; import settings in {validate.printable(path.stem)}_import.md" if gopt.target != "houdini"
                 else "")
        print(f"  target {t.name}: textures and pivots in {t.axis_system}{extra}")
    if st is not None and hasattr(st, "n_individuals"):
        from treesway.export.usd import texture_folder

        inst = (f"{st.n_trees} trees of {st.n_individuals} individual{'s' if st.n_individuals != 1 else ''} "
                + (f"({st.n_instanced} copies, instances of a shared prototype), " if st.n_instanced else
                   "(no copies, no instances), ") if st.n_trees > 1 else "")
        where = ("inside the package" if ext == ".usdz" else
                 f"in {validate.printable(texture_folder(path))}{os.sep}")
        print(f"  {inst}materials: UsdPreviewSurface, textures {where}")
        if ext == ".usda" and size >= USDA_NOTE_BYTES and not args.quiet:
            print(f"treesway export: note: a .usda is text ({size / 1e6:.0f} MB here); -o "
                  f"{validate.printable(path.with_suffix('.usdc').name)} writes the same stage in USD's binary "
                  "form, about a quarter of the size", file=sys.stderr)
    if st is not None and not args.quiet and hasattr(st, "n_leaf_nodes"):
        if st.n_leaves:
            where = (f"{st.n_leaf_nodes} cluster meshes" if st.rig == "nodes" else
                     f"{st.n_leaf_meshes} leaf mesh{'es' if st.n_leaf_meshes != 1 else ''}")
            per = " per cluster" if st.rig == "nodes" else ""
            fl = (f"flutter as {st.flutter_targets} morph targets{per} "
                  f"({100 * st.flutter_variance_captured:.0f}% of the flutter's variance kept)"
                  if st.flutter_targets else "rigid (no flutter)")
            print(f"  {st.n_leaves} leaves in {where}, {fl}")
        else:
            print("  no leaves")
    return 0


def _run_wind_set(args: argparse.Namespace, path, ext: str, seconds: float, fps: float, warmup: float, fade: float,
                  n_frames: int, gopt, workers, limit) -> int:
    """``--winds``: one rig, a looping animation per wind and direction (see
    :func:`treesway.export.api.save_winds`). Every flag is checked before the
    tree is built, nothing is written until the file is whole."""
    import sys
    import time

    from treesway import validate
    from treesway.cli import budget
    from treesway.export.api import check_joint_budget, save_winds
    from treesway.export.winds import parse_directions, parse_winds, wind_set
    from treesway.scene import Scene

    if args.winds is None:
        raise validate.ParameterError(f"--wind-dirs: got {args.wind_dirs!r}, expected it only with --winds "
                                      "(the directions of a wind set; one clip's is --wind-dir)")
    for flag, value in (("--wind", args.wind), ("--wind-speed", args.wind_speed), ("--wind-dir", args.wind_dir)):
        if value is not None:
            raise validate.ParameterError(f"--winds: cannot be combined with {flag} (a wind set takes its speeds "
                                          f"from the named winds of --winds and its directions from --wind-dirs)")
    names = parse_winds(args.winds, "--winds")
    dirs = parse_directions(args.wind_dirs if args.wind_dirs is not None else DEFAULT_WIND_DIRS, "--wind-dirs")
    if gopt.rig != "skin":
        raise validate.ParameterError(f"--rig: got {gopt.rig!r}, expected skin with --winds (one skeleton for every "
                                      "clip)")
    if workers is not None or args.scheduler is not None:
        flag = "--workers" if workers is not None else "--scheduler"
        raise validate.ParameterError(f"{flag}: not with --winds (a wind set is baked in this process)")
    overrides = options.wind_flags_from_args(args)
    clips = wind_set(names, dirs, overrides, winds_name="--winds", directions_name="--wind-dirs",
                     override_names=options.WIND_MODEL_FLAGS)  # checked whole
    dyn = options.dynamics_from_args(args)
    seed = options.seed_from_args(args)
    model = options.tree_from_args(args)
    gopt_model = gopt.for_model(model)
    check_joint_budget(model, gopt_model.joints, name="--max-joints")
    probe = Scene(model, clips[-1].params, dyn, seed=seed)  # the cost estimate, in the last (a strong) wind

    def check(ep) -> None:
        _check_leaf_tilt(args, ep, model)
        if limit is None:
            budget.check_memory("--seconds/--fps/--winds", ep.series_bytes, limit_flag="--memory-limit")
        elif ep.series_bytes > limit * 2**30:
            raise validate.ParameterError(f"--winds: the {len(clips)} clips would keep about "
                                          f"{ep.series_bytes / 2**30:.3g} GiB of series in memory, over "
                                          f"--memory-limit {limit:g} GiB; shorten the clips or ask for fewer")
        budget.check("export", probe.sim, budget.substeps(probe.sim, 1.0 / fps, ep.n_steps), ep.n_leaf,
                     ep.n_steps)

    from treesway.fileio import recover_file

    note = recover_file(path)
    if note:
        print(f"treesway export: note: {validate.printable(note)}", file=sys.stderr)
    progress = not args.quiet

    def on_clip(i: int, clip) -> None:
        if progress:
            print(f"baking {clip.name} ({i + 1} of {len(clips)})", file=sys.stderr)

    t0 = time.perf_counter()
    res = save_winds(model, path, names, dirs, dynamics=dyn, seed=seed,
                     wind_overrides=overrides, seconds=seconds, fps=fps, warmup_s=warmup, loop_fade_s=fade,
                     gltf_options=gopt, progress=progress, memory_limit_gib=limit, check=check, on_clip=on_clip,
                     max_joints_name="--max-joints", path_name="-o", winds_name="--winds",
                     directions_name="--wind-dirs", leaf_params=options.leaf_params_from_args(args))
    wall = time.perf_counter() - t0
    size = res.size_bytes
    human = f"{size / 1e6:.2f} MB" if size >= 1e5 else f"{size / 1e3:.1f} kB"
    clip_s = (n_frames - 1) / fps
    def n_of(n: int, word: str) -> str:
        return f"{n} {word}{'s' if n != 1 else ''}"

    print(f"wrote {validate.printable(path)} ({human}, {size} bytes): {validate.printable(model.name)}, "
          f"{model.n_branch} branches, {n_of(len(clips), 'looping animation')} ({n_of(len(names), 'wind')} x "
          f"{n_of(len(dirs), 'direction')}) of {n_frames} frames at {fps:g} fps ({clip_s:g} s) on one "
          f"skin, baked and written in {wall:.1f} s")
    st = res.stats
    joints = ", ".join(str(j) for j in st.n_joints) if len(st.n_joints) <= 4 else f"{max(st.n_joints)} at most"
    print(f"  joints: {joints} (budget {gopt_model.joints}) for {model.n_branch} branches, the same for every "
          f"animation; tip error over all of them: RMS {st.tip_error_rms_cm:.2f} cm, max {st.tip_error_max_cm:.2f} cm")
    for ex in res.clips or []:
        print(f"  animation {validate.printable(ex['name'])}: {ex['wind_speed_m_s']:g} m/s toward "
              f"{ex['wind_direction_deg']:g} deg, tip error RMS {ex['tip_error_rms_cm']:.2f} cm, max "
              f"{ex['tip_error_max_cm']:.2f} cm, {ex['keyframes_kept']} of {ex['keyframes_total']} keyframes")
    return 0
