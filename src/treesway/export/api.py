"""One call from a scene to a file: :func:`save` plans, bakes and writes.

``treesway export`` calls :func:`save` too, so Python and the command line
share one bake path: the output checked, the joint budget checked, the leaves
rule applied, the memory of the recorded series bounded, the bake (in this
process or on a Dask cluster), the export. The command line only adds its own
checks (the cost estimate, flag names in messages) through ``check``.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from treesway import validate
from treesway.validate import ParameterError

from .motion import BakePlan, plan, series_bytes
from .options import GltfOptions
from .skin import tree_ranges
from .write import GLB_FOLDER, ExportResult, check_output_path, export

if TYPE_CHECKING:
    from treesway.scene import Scene

SKINNED = (".glb", ".vat", ".usda", ".usdc", ".usdz", "/")
"""The formats that carry a skeleton, hence a joint budget."""

MEMORY_LIMIT_GIB = 4.0
"""The most memory the recorded series of one bake may take by default, GiB."""


@dataclass(frozen=True)
class ExportPlan:
    """What :func:`save` is about to do, before anything is simulated.

    Attributes:
        path: the output. ext: its format (the lower-case extension).
        options: the glTF options, with the joint budget set for the model.
        bake: the frames to record (:class:`~treesway.export.motion.BakePlan`).
        n_leaf: leaves whose flutter angles are recorded (0: none).
        series_bytes: the memory the recorded series take, bytes (rotations,
            their sign-continuous copy and the leaf angles).
        n_bakes: the clips baked one after the other (a wind set: one per
            wind and direction; else 1).
    """

    path: Path
    ext: str
    options: GltfOptions
    bake: BakePlan
    n_leaf: int
    series_bytes: float
    n_bakes: int = 1

    @property
    def n_steps(self) -> int:
        """Frame steps simulated: the warm-up and the clip, times the clips."""
        return self.n_bakes * (self.bake.pre + self.bake.n)


def check_joint_budget(model, max_joints: int, name: str = "max_joints") -> None:
    """A ParameterError when ``max_joints`` is below the roots of a tree of
    ``model`` (every root is a joint): before anything is simulated."""
    roots = getattr(model, "tree_roots", None)  # a forest summary (treesway.export.recipe) counts them
    most = (int(max(roots)) if roots is not None else
            max(int((model.branch_parent[br] < 0).sum()) for br in tree_ranges(model)))
    if max_joints < most:
        raise ParameterError(f"{name}: got {max_joints}, expected at least {most}, the number of roots of a tree "
                             f"of {model.name!r} (every root is a joint)")


def plan_export(scene: Scene, path: str | os.PathLike, *, seconds: float = 10.0, fps: float = 30.0,
                warmup_s: float = 5.0, loop: bool = False, loop_fade_s: float = 1.0,
                gltf_options: GltfOptions | None = None, leaf_angles: bool = False,
                max_joints_name: str = "max_joints", path_name: str = "path",
                compress_name: str = "compress", distributed: bool = False) -> ExportPlan:
    """The checked plan of :func:`save` (its arguments as there;
    ``distributed``: baked on a cluster); creates nothing. For an output the
    tasks write themselves (``NAME/``; ``.usda``/``.usdc`` on a cluster)
    ``series_bytes`` is what the largest group of trees that cannot be split
    keeps (each task checks its own share before the bake)."""
    p, ext = check_output_path(path, name=path_name, create=False)
    model = scene.model
    gopt = (gltf_options or GltfOptions()).for_model(model)
    from .compress import check_compress

    if ext == GLB_FOLDER and (gopt.rig != "skin" or gopt.compress != "none"):
        raise ParameterError(f"{path_name}: a folder of .glb files (NAME/) is written with the skinned rig and no "
                             "compression (--rig skin, --compress none)")
    check_compress(gopt.compress, ext, name=compress_name)
    from .targets import check_target

    check_target(gopt.target, ext, gopt.compress, compress_name=compress_name, rig=gopt.rig)
    if ext in SKINNED:
        if not (ext == ".glb" and gopt.rig == "nodes"):
            check_joint_budget(model, gopt.joints, name=max_joints_name)
        leaves = gopt.leaves and gopt.flutter_targets > 0 and ext != ".vat"
    else:
        leaves = ext == ".npz" and leaf_angles and gopt.leaves
    pl = plan(seconds, fps, warmup_s=warmup_s, loop=loop, loop_fade_s=loop_fade_s, leaves=leaves)
    if ext == ".vat":
        from .vat import check_vat

        check_vat(model, pl.n + 1, gopt.target, path_name)
    n_leaf = model.n_leaf if leaves else 0
    # recorded per frame: rotations and what the leaves' angles are made of (branch gains, series_bytes); the
    # export then works tree by tree, making a few trees' angles at a time (a .npz table: every leaf's)
    table = ext == ".npz"
    most = _most_leaves(model) if n_leaf else 0
    tilt = bool(getattr(scene.leaves, "tilt", 0.0) > 0.0)
    series = series_bytes(pl.n_recorded, model.n_branch, n_leaf, most, leaf_table=table, tilt=tilt)
    if is_sharded(ext, distributed):
        from .distributed import scene_groups
        from .shards import individuals, merge_individuals

        groups = scene_groups(scene)
        if ext == GLB_FOLDER:
            groups = merge_individuals(groups, individuals(model), model.n_tree)
        nb = np.diff(np.asarray(model.tree_branch_start, np.int64))
        nl = np.diff(np.asarray(model.tree_leaf_start, np.int64)) if n_leaf else np.zeros(model.n_tree, np.int64)
        series = max(series_bytes(pl.n_recorded, int(nb[g].sum()), int(nl[g].sum()), most, leaf_table=table,
                                  tilt=tilt) for g in groups)
    return ExportPlan(path=p, ext=ext, options=gopt, bake=pl, n_leaf=n_leaf, series_bytes=float(series))


def _most_leaves(model) -> int:
    """The leaves of the model's largest tree."""
    return int(np.diff(np.asarray(model.tree_leaf_start, np.int64)).max(initial=0))


def check_tiles(tiles, halo, distributed: bool, folder: bool, name: str = "tiles",
                halo_name: str = "tile_halo", cluster_name: str = "workers or scheduler") -> tuple[int, int]:
    """``tiles`` (1-4096) and ``halo`` (0-8) checked, and that they apply:
    to a distributed bake, not into a folder of .glb files (``folder``:
    whose individuals' copies share a file, so one task). ParameterError
    otherwise."""
    n = validate.integer(name, tiles, min=1, max=4096)
    h = validate.integer(halo_name, halo, min=0, max=8)
    if not distributed:
        raise ParameterError(f"{name}: splits a distributed bake (with {cluster_name}); a bake in this process "
                             "simulates the whole forest at once, exactly")
    if folder:
        raise ParameterError(f"{name}: not for a folder of .glb files (NAME/: the copies of an individual share "
                             "a file, so they bake in one task); a single file or a cluster's .usda/.usdc tree "
                             "layers take it")
    return n, h


def is_sharded(ext: str, distributed: bool) -> bool:
    """Whether the bake's tasks write the output themselves: ``NAME/``, and
    ``.usda``/``.usdc`` baked on a cluster (:mod:`treesway.export.shards`)."""
    return ext == GLB_FOLDER or (distributed and ext in (".usda", ".usdc"))


def save(scene: Scene, path: str | os.PathLike, *, seconds: float = 10.0, fps: float = 30.0,
         warmup_s: float = 5.0, loop: bool = False, loop_fade_s: float = 1.0, gltf_options: GltfOptions | None = None,
         leaf_angles: bool = False, progress: bool = False, memory_limit_gib: float | None = None,
         workers: int | None = None, scheduler: str | None = None,
         check: Callable[[ExportPlan], None] | None = None, max_joints_name: str = "max_joints",
         path_name: str = "path", workers_name: str = "workers", scheduler_name: str = "scheduler",
         tiles: int | None = None, tile_halo: int = 1, tiles_name: str = "tiles") -> ExportResult:
    """Bake ``seconds`` of ``scene`` and write it to ``path`` in one call.

    The same as ``treesway export``: :func:`plan_export`, then
    :func:`treesway.export.motion.bake` (or the distributed bake), then
    :func:`treesway.export.write.export`. The output's folder is created and
    proved writable before the bake; the file is written atomically.

    Args:
        scene: a :class:`~treesway.scene.Scene`, stepped in place (not with
            ``workers``/``scheduler``: the workers step copies); or a
            :class:`~treesway.export.recipe.SpecScene`, a scene spec the
            client never builds whole where the tasks write the output
            (``NAME/``, and ``.usda``/``.usdc`` on a cluster; any other
            output builds the Scene first).
        path: the output; its extension picks the format: ``.glb`` (binary
            glTF 2.0: per tree a skinned bark and leaf mesh and a skeleton, or
            a node per branch with ``GltfOptions(rig="nodes")``; leaf flutter
            as morph targets), ``NAME.vat`` (a folder of vertex animation
            textures), ``.usda``/``.usdc``/``.usdz`` (USD, needs usd-core),
            ``.npz`` or ``.csv`` (per-frame motion tables, see ``docs/export.md``).
        seconds: clip length, s (> 0). Default 10.
        fps: keyframes per second (> 0). Default 30.
        warmup_s: simulated time before the first frame, s (>= 0). Default 5.
        loop: cross-fade the end into the start so the clip loops. Default False.
        loop_fade_s: length of that cross-fade, s. Default 1.
        gltf_options: a :class:`~treesway.export.gltf.GltfOptions` (.glb,
            .vat, USD). Default ``GltfOptions()``: skinned, quantised, 256
            joints for one tree (128 per tree in a forest), leaves with 4
            flutter morph targets, 16-sided trunks.
        leaf_angles: also store every leaf's flutter angles in a .npz table.
            Default False.
        progress: show progress bars. Default False.
        memory_limit_gib: the most memory the recorded series may take, GiB
            (> 0, at most the machine's memory): a longer clip is refused
            before it starts. Default None: 4, or the machine's memory where
            that is less.
        workers: bake on a local Dask cluster of this many worker processes,
            1 to the CPU cores this process may use (needs
            ``treesway[distributed]``). Default None: in this process.
        scheduler: bake on the existing Dask cluster whose scheduler is at
            this address, ``[SCHEME://]HOST:PORT`` (``tcp://host:8786``; a
            malformed one is refused before any connection). Default None.
        tiles: with ``workers`` or ``scheduler``, cut the forest into this
            many spatial tiles, one task each, each simulating its own trees
            and ``tile_halo`` rings of the trees whose crowns can touch them
            (:func:`treesway.export.distributed.tile_split`): a dense forest
            with contact spreads over the workers, and contact across a
            tile's edge is approximate (docs/distributed.md). Not for
            ``NAME/``. Default None: the groups of trees that cannot touch,
            exact.
        tile_halo: rings of neighbours a tile simulates, 0-8. Default 1.
        check: called with the :class:`ExportPlan` once it is planned, before
            the memory check and before anything is created or simulated (the
            command line's cost estimate and its own memory message). Default None.
        max_joints_name: how errors name the joint budget. Default ``max_joints``.
        path_name: how errors name the output. Default ``path`` (the command
            line passes ``-o``). ``workers_name``, ``scheduler_name`` likewise.

    Returns:
        what was written (:class:`~treesway.export.write.ExportResult`: path,
        format, size in bytes, glTF statistics, and for a distributed bake
        what ran where in ``distributed``).

    Raises:
        ParameterError: an unknown extension, a place where no file can be
            made, a joint budget below a tree's roots, a clip over the memory
            limit, or a bad clip setting (before anything is simulated).
        DistributedBakeError: a tree failed on the cluster, or the cluster did
            (:mod:`treesway.export.distributed`); nothing is written.
    """
    ep = plan_export(scene, path, seconds=seconds, fps=fps, warmup_s=warmup_s, loop=loop, loop_fade_s=loop_fade_s,
                     gltf_options=gltf_options, leaf_angles=leaf_angles, max_joints_name=max_joints_name,
                     path_name=path_name, distributed=workers is not None or scheduler is not None)
    if check is not None:  # the caller's checks first: their messages name what the caller was given
        check(ep)
    if memory_limit_gib is None:
        phys = validate.physical_memory_bytes()
        memory_limit_gib = MEMORY_LIMIT_GIB if phys is None else min(MEMORY_LIMIT_GIB, phys / 2**30)
    else:
        memory_limit_gib = validate.memory_limit_gib("memory_limit_gib", memory_limit_gib)  # > 0, within the machine
    if ep.series_bytes > memory_limit_gib * 2**30:
        raise ParameterError(f"seconds/fps: the run would keep about {ep.series_bytes / 2**30:.3g} GiB of series in "
                             f"memory, over memory_limit_gib {memory_limit_gib:g} GiB; shorten the run")
    if workers is not None or scheduler is not None:
        from .distributed import check_scheduler, check_workers, need_distributed

        if scheduler is not None:
            check_scheduler(scheduler, name=scheduler_name)
        if workers is not None:
            check_workers(workers, name=workers_name)
        need_distributed(scheduler_name if scheduler is not None else workers_name)
    if tiles is not None:
        cli = tiles_name == "--tiles"
        check_tiles(tiles, tile_halo, workers is not None or scheduler is not None, ep.ext == GLB_FOLDER,
                    tiles_name, "--tile-halo" if cli else "tile_halo",
                    "--workers or --scheduler" if cli else "workers or scheduler")
    elif tile_halo != 1:
        raise ParameterError("tile_halo: applies with tiles")
    # create the folder, prove a file can be made there: before the bake
    check_output_path(str(ep.path) + "/" if ep.ext == GLB_FOLDER else ep.path, name=path_name)
    ran = None
    if is_sharded(ep.ext, workers is not None or scheduler is not None):
        return _save_sharded(scene, ep, workers, scheduler, memory_limit_gib, progress, path_name, scheduler_name,
                             tiles, tile_halo)
    from .recipe import is_spec_scene

    if is_spec_scene(scene):  # an output the client writes: the forest built here after all
        scene = scene.scene(progress=progress)  # type: ignore[attr-defined]
    if workers is None and scheduler is None:
        from .motion import bake

        motion = bake(scene, seconds, fps, warmup_s=warmup_s, loop=loop, loop_fade_s=loop_fade_s,
                      leaves=ep.bake.leaves, progress=progress)
    else:
        from .distributed import distributed_bake, open_client

        # an unreachable scheduler: one line, nothing baked
        client, cluster = open_client(workers, scheduler, scheduler_name=scheduler_name)
        try:
            n_workers = len(client.scheduler_info().get("workers", {}))
            motion, ran = distributed_bake(scene, ep.bake, client, progress=progress, tiles=tiles, halo=tile_halo,
                                           memory_limit_bytes=memory_limit_gib * 2**30)
            ran["workers"] = n_workers
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    res = export(motion, ep.path, ep.options, progress=progress, path_name=path_name,
                 leaf_angles=bool(ep.bake.leaves))
    res.distributed = ran
    return res


def _save_sharded(scene, ep: ExportPlan, workers, scheduler, memory_limit_gib: float, progress: bool,
                  path_name: str, scheduler_name: str, tiles: int | None = None, halo: int = 1) -> ExportResult:
    """``-o NAME/`` (on the cluster or here) and ``-o NAME.usda`` on a
    cluster: the tasks bake and write their own files
    (:func:`treesway.export.shards.write_folder`,
    :func:`~treesway.export.shards.write_usd_layers`), the client the index."""
    from .shards import write_folder, write_usd_layers

    client = cluster = None
    if workers is not None or scheduler is not None:
        from .distributed import open_client

        client, cluster = open_client(workers, scheduler, scheduler_name=scheduler_name)
    try:
        if ep.ext == GLB_FOLDER:
            res = write_folder(scene, ep.bake, ep.path, ep.options, client, progress=progress, path_name=path_name,
                               memory_limit_bytes=memory_limit_gib * 2**30)
        else:
            res = write_usd_layers(scene, ep.bake, ep.path, ep.options, client, progress=progress,
                                   path_name=path_name, memory_limit_bytes=memory_limit_gib * 2**30, tiles=tiles,
                                   halo=halo)
        if client is not None:
            res.ran["workers"] = len(client.scheduler_info().get("workers", {}))
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    return ExportResult(path=res.path, format=ep.ext, size_bytes=res.size_bytes, distributed=res.ran,
                        index=res.index)


def save_winds(model, path: str | os.PathLike, winds, directions=(0.0,), *, dynamics=None, seed: int = 0,
               wind_overrides: dict | None = None, seconds: float = 10.0, fps: float = 30.0, warmup_s: float = 5.0,
               loop_fade_s: float = 1.0, gltf_options: GltfOptions | None = None, progress: bool = False,
               memory_limit_gib: float | None = None, check: Callable[[ExportPlan], None] | None = None,
               on_clip: Callable[[int, object], None] | None = None, max_joints_name: str = "max_joints",
               path_name: str = "path", winds_name: str = "winds",
               directions_name: str = "directions", leaf_params=None) -> ExportResult:
    """A wind set in one .glb: one rig, one looping animation per wind and
    direction (:mod:`treesway.export.winds`).

    Every clip is a fresh scene of ``model`` in the named wind toward the
    direction, with the same ``dynamics`` and ``seed``, warmed up and baked
    with a loop (the end cross-faded into the start over ``loop_fade_s``).
    The joints (``gltf_options.max_joints``), the meshes and the flutter
    morph targets are chosen once, over the frames of every clip, so every
    animation drives the same skin. Animations are named ``WIND@DEG``
    (``fresh-breeze@0``), wind-major in the order given, with the wind's
    speed and direction in their ``extras``.

    Args:
        model: the tree (a :class:`~treesway.model.TreeModel`).
        path: the output, a ``.glb``.
        winds: named winds of :data:`treesway.wind.NAMED_WINDS` (a list, or
            ``"light-breeze,fresh-breeze"``).
        directions: directions the winds blow toward, degrees in [0, 360)
            (a list, or ``"0,90"``). Default 0 only.
        dynamics: a :class:`~treesway.dynamics.DynamicsParams`. Default None:
            the default dynamics.
        seed: seed of the wind and every noise, the same for every clip.
        leaf_params: the leaves' :class:`~treesway.leaves.LeafParams` in
            every clip. Default None: the defaults.
        wind_overrides: WindParams fields (other than speed and direction)
            set on top of every named wind. Default None.
        seconds: clip length, s (> 0), the same for every clip. Default 10.
        fps: keyframes per second (> 0). Default 30.
        warmup_s: simulated time before each clip's first frame, s. Default 5.
        loop_fade_s: length of each clip's loop cross-fade, s. Default 1.
        gltf_options: as :func:`save` (``rig`` must be ``"skin"``).
        progress: show progress bars. Default False.
        memory_limit_gib: as :func:`save`, for all clips together.
        check: as :func:`save`; its :class:`ExportPlan` has ``n_bakes``, the
            number of clips.
        on_clip: called with the index and the
            :class:`~treesway.export.winds.WindClip` before each clip is baked.
        max_joints_name: how errors name the joint budget (the command line
            passes ``--max-joints``); ``path_name``, ``winds_name`` and
            ``directions_name`` likewise.

    Returns:
        what was written; ``stats`` over all clips, ``clips`` each
        animation's extras.

    Raises:
        ParameterError: an unknown or repeated wind, a direction outside [0,
            360) or repeated, an output that is not a ``.glb``, ``rig="nodes"``,
            a joint budget below the tree's roots, a set over the memory
            limit (all before anything is simulated or created).
    """
    from .winds import bake_winds, wind_set

    clips = wind_set(winds, directions, wind_overrides, winds_name=winds_name, directions_name=directions_name)
    p, ext = check_output_path(path, name=path_name, create=False)
    if ext != ".glb":
        raise ParameterError(f"{path_name}: got {str(path)!r}, expected a .glb file for a wind set (one skinned "
                             f"rig with an animation per wind)")
    gopt = (gltf_options or GltfOptions()).for_model(model)
    if gopt.rig != "skin":
        raise ParameterError(f"rig: got {gopt.rig!r}, expected 'skin' for a wind set (one skeleton for every clip)")
    check_joint_budget(model, gopt.joints, name=max_joints_name)
    leaves = gopt.leaves and gopt.flutter_targets > 0
    pl = plan(seconds, fps, warmup_s=warmup_s, loop=True, loop_fade_s=loop_fade_s, leaves=leaves)
    n_leaf = model.n_leaf if leaves else 0
    # per clip as save's, and the clips together once more while the set is fitted and written
    series = 2 * series_bytes(len(clips) * pl.n_recorded, model.n_branch, n_leaf,
                              _most_leaves(model) if n_leaf else 0,
                              tilt=bool(leaf_params is not None and leaf_params.tilt_deg > 0))
    ep = ExportPlan(path=p, ext=ext, options=gopt, bake=pl, n_leaf=n_leaf, series_bytes=float(series),
                    n_bakes=len(clips))
    if check is not None:
        check(ep)
    if memory_limit_gib is None:
        phys = validate.physical_memory_bytes()
        memory_limit_gib = MEMORY_LIMIT_GIB if phys is None else min(MEMORY_LIMIT_GIB, phys / 2**30)
    else:
        memory_limit_gib = validate.memory_limit_gib("memory_limit_gib", memory_limit_gib)
    if ep.series_bytes > memory_limit_gib * 2**30:
        raise ParameterError(f"seconds/fps: the {len(clips)} clips would keep about {ep.series_bytes / 2**30:.3g} "
                             f"GiB of series in memory, over memory_limit_gib {memory_limit_gib:g} GiB; shorten "
                             "the clips or ask for fewer")
    from .compress import check_compress, meshopt
    from .targets import check_target

    check_compress(gopt.compress, ext)
    check_target(gopt.target, ext, gopt.compress, rig=gopt.rig)
    check_output_path(ep.path, name=path_name)  # create the folder, prove a file can be made there: before the bake
    motions = bake_winds(model, clips, seconds, fps, dynamics=dynamics, seed=seed, warmup_s=warmup_s,
                         loop_fade_s=loop_fade_s, leaves=leaves, progress=progress, on_clip=on_clip,
                         leaf_params=leaf_params)
    from treesway.fileio import atomic_write_bytes

    from .glb import wind_set_glb_bytes

    data, stats, extras = wind_set_glb_bytes(clips, motions, gopt, progress=progress)
    if gopt.compress != "none":
        data = meshopt(data)
    atomic_write_bytes(ep.path, data, name=path_name)
    return ExportResult(path=ep.path, format=ext, size_bytes=len(data), stats=stats, clips=extras)
