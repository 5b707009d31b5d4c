"""A bake whose tasks write their own output (``treesway export --workers N
-o NAME/``; see ``docs/distributed.md``).

The scene is split as for :func:`treesway.export.distributed.distributed_bake`
(groups of trees that cannot touch, packed into tasks), with one more rule:
the copies of one tree (an *individual*, one ``tree_key``) go to one task. A
task bakes its trees, then writes one ``individual_<g>.glb`` per individual
it holds (that individual's trees, each with its own animation, in world
coordinates) into the output's staging folder, and sends back only what the
index needs: file names, sizes, joint counts, errors -- a few hundred bytes,
whatever the clip's length. The client then writes ``scene.json`` (every
tree's individual, file and placement, the clip's times) and installs the
folder as one set (:class:`treesway.fileio.FileSet`): all files appear at
once, and a bake that fails leaves the folder as it was.

Each file is the one a single process writes for the same trees
(:func:`sub_motion` of the whole scene's clip, then
:func:`treesway.export.glb.glb_file_parts`), byte for byte, for any number of
workers: a tree's motion does not depend on the trees that share its task,
and the file's BLAS products run on one thread.

The workers write to the staging folder's path: on a cluster of several
machines the output must be on a file system every worker sees at the same
path.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from treesway.validate import ParameterError

from .distributed import (
    DistributedBakeError,
    GroupTask,
    _run,
    _split_lines,
    bake_group,
    default_tasks,
    group_tasks,
    materialized,
    result_bytes,
    scene_groups,
    take_trees,
    task_series_bytes,
    tile_split,
    tile_tasks,
    worker_count,
)
from .motion import BakedMotion, BakePlan, LeafSubset, finish, settings_of
from .options import GltfOptions
from .recipe import is_spec_scene

FOREST_MARKER = ".treesway-forest"
"""The marker file of an output folder (:class:`treesway.fileio.FileSet`)."""
FOREST_NAMES = r"individual_[0-9]+\.glb|scene\.json"
"""The file names a folder's set owns."""
FILE_SUFFIXES = (".glb", ".usda", ".usdc", ".usdz", ".npz", ".csv")
"""The file formats' extensions: a folder named like one (``forest.glb/``) is refused as ambiguous."""
SCENE_FILE = "scene.json"
SCENE_FORMAT = "treesway-forest"
SCENE_FORMAT_VERSION = 1


def is_folder_output(path: str | os.PathLike) -> bool:
    """Whether ``path`` names the folder output (``NAME/``: it ends with a
    slash and is no ``.vat/`` folder)."""
    s = os.fspath(path)
    return (s.endswith("/") or s.endswith(os.sep)) and Path(s).suffix.lower() != ".vat"


def check_folder_output(path: str | os.PathLike, name: str = "-o") -> Path:
    """The folder of ``-o NAME/``, checked (ParameterError, one line): not a
    file, and absent, empty or a folder treesway wrote (it has the
    :data:`FOREST_MARKER`), not named like a file (``forest.glb/``).
    Creates nothing."""
    from treesway.fileio import read_marker

    s = os.fspath(path)
    p = Path(s.rstrip("/" + os.sep) or s).expanduser()
    if not p.name or p.name in (".", ".."):
        raise ParameterError(f"{name}: got {s!r}, expected a new folder's name, NAME/")
    if p.suffix.lower() in FILE_SUFFIXES:
        raise ParameterError(f"{name}: got {s!r}, a folder name with the extension {p.suffix!r}; expected NAME/ "
                             f"(no extension) for one .glb per individual, or a file name such as "
                             f"{p.stem + '.glb'!r} for one file")
    if os.path.lexists(p) and not p.is_dir():
        raise ParameterError(f"{name}: got {s!r}, which is a file (expected a folder, NAME/)")
    if p.is_dir():
        try:
            empty = not any(p.iterdir())
        except OSError as e:
            raise ParameterError(f"{name}: cannot read the folder {str(p)!r} ({e.strerror or e})") from None
        if not empty and read_marker(p, FOREST_MARKER, FOREST_NAMES) is None:
            raise ParameterError(f"{name}: {str(p)!r} is a folder that treesway did not write (no {FOREST_MARKER} "
                                 "marker in it); not writing into it")
    return p


def individuals(model) -> list[list[int]]:
    """The copies of each tree (:func:`treesway.export.skin.shared_groups`)."""
    from .skin import shared_groups

    return shared_groups(model)


def individual_name(model, trees: list[int], number: int) -> str:
    """The root node's name in an individual's file: its tree's name and the
    individual's number (``birch_0``), so that the files of a folder import
    into an engine as objects of their own names; a file of several copies
    keeps the model's (its trees' nodes are ``tree_<i>``)."""
    return f"{model.tree_name[trees[0]]}_{number}" if len(trees) == 1 else model.name


def sub_motion(motion: BakedMotion, trees: list[int] | np.ndarray, name: str | None = None) -> BakedMotion:
    """The clip of the trees ``trees`` of ``motion``'s forest as a clip of
    their own (the model's arrays and the clip's series sliced, values
    unchanged); ``name``: its model's name (default the forest's)."""
    sub, part = take_trees(motion.model, trees)
    if name is not None:
        sub = replace(sub, name=name)
    ang = motion.leaf_angles_of(part.leaves) if motion.leaf_clip is None and motion.has_leaf_angles else None
    clip = LeafSubset(motion.leaf_clip, part.leaves) if motion.leaf_clip is not None else None
    return BakedMotion(sub, motion.fps, motion.local_quat[:, part.branches], ang, motion.start_time_s,
                       loop=motion.loop, loop_fade_s=motion.loop_fade_s, settings=dict(motion.settings),
                       leaf_clip=clip)


def merge_individuals(groups: list[list[int]], indiv: list[list[int]], n_tree: int) -> list[list[int]]:
    """``groups`` joined wherever one individual's copies fall in several (so
    an individual's file is written by one task); sorted as the groups are."""
    parent = list(range(n_tree))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for grp in [*groups, *indiv]:
        for k in grp[1:]:
            a, b = root(grp[0]), root(k)
            if a != b:
                parent[max(a, b)] = min(a, b)
    out: dict[int, list[int]] = {}
    for k in range(n_tree):
        out.setdefault(root(k), []).append(k)
    return sorted(out.values(), key=lambda g: g[0])


@dataclass
class ShardTask:
    """One worker's share: the bake (a :class:`GroupTask`), the individuals it
    writes (their trees as indices of the task's sub-model, and their file
    numbers), where, and how."""

    bake: GroupTask
    individuals: list[list[int]]
    numbers: list[int]
    folder: str
    options: GltfOptions
    settings: dict


def write_shards(task: ShardTask) -> dict[str, Any]:
    """Runs on a worker: bake the task's trees, write one ``.glb`` per
    individual into ``task.folder``; returns the index entries (small)."""
    from treesway.fileio import atomic_write_parts

    from .glb import glb_file_parts

    c0 = time.process_time()
    task = replace(task, bake=materialized(task.bake))  # a recipe's trees grown here
    q, leaves, start, bake_s = bake_group(task.bake, source=True)
    t0 = time.perf_counter()
    assert task.bake.model is not None
    motion = finish(task.bake.model, task.bake.plan, q, leaves, start, task.settings)
    del q, leaves
    files = []
    for number, trees in zip(task.numbers, task.individuals):
        sm = sub_motion(motion, trees, individual_name(task.bake.model, list(trees), number))
        parts, st = glb_file_parts(sm, task.options)
        fname = f"individual_{number}.glb"
        atomic_write_parts(Path(task.folder) / fname, parts, name="-o")
        size = sum(len(x) for x in parts)
        del parts
        files.append({"file": fname, "individual": number, "bytes": size, "n_joints": [int(j) for j in st.n_joints],
                      "n_leaves": int(st.n_leaves), "tip_error_rms_cm": float(st.tip_error_rms_cm),
                      "tip_error_max_cm": float(st.tip_error_max_cm), "n_samples": sm.n_frames * sm.model.n_branch})
    return {"start": start, "bake_s": bake_s, "write_s": time.perf_counter() - t0,
            "cpu_s": time.process_time() - c0, "files": files}


@dataclass
class FolderResult:
    """What :func:`write_folder` wrote: the folder, its files' total size,
    the index (``scene.json`` as a dict) and what ran where."""

    path: Path
    size_bytes: int
    index: dict
    ran: dict


def write_folder(scene, pl: BakePlan, path: str | os.PathLike, options: GltfOptions | None = None, client=None,
                 n_tasks: int | None = None, progress: bool = False, path_name: str = "-o",
                 on_submitted=None, memory_limit_bytes: float | None = None) -> FolderResult:
    """Bake ``scene`` (never stepped here) on the cluster of ``client`` (None:
    here, the tasks one after another) and write the folder ``path``: one
    ``individual_<g>.glb`` per individual, written by the task that baked it,
    and ``scene.json``, the index (see the module docstring). The client
    receives only the index entries. A failure leaves the folder as it was."""
    from treesway.fileio import FileSet
    from treesway.progress import bar as progress_bar


    folder = check_folder_output(path, path_name)
    m = scene.model
    opt = (options or GltfOptions()).for_model(m)  # the forest's joint budget, also in a file of one tree
    if opt.rig != "skin" or opt.compress != "none":
        raise ParameterError(f"{path_name}: a folder of .glb files is written with the skinned rig and no "
                             "compression (--rig skin, --compress none)")
    indiv = individuals(m)
    number_of = {k: g for g, grp in enumerate(indiv) for k in grp}
    groups = merge_individuals(scene_groups(scene), indiv, m.n_tree)
    tasks = group_tasks(scene, pl, groups, default_tasks(client) if n_tasks is None else n_tasks)
    if memory_limit_bytes is not None:
        _check_task_memory(pl, tasks, memory_limit_bytes)
    settings = settings_of(scene, pl)
    start_time = scene.time + pl.pre * pl.dt
    fs: FileSet | None = FileSet(folder, FOREST_MARKER, FOREST_NAMES, kind=SCENE_FORMAT, name=path_name)
    assert fs is not None
    try:
        jobs = []
        for part, gt in tasks:
            local = {int(k): i for i, k in enumerate(part.trees.tolist())}
            mine = sorted({number_of[int(k)] for k in part.trees.tolist()})
            jobs.append((part, ShardTask(bake=gt, individuals=[[local[k] for k in indiv[g]] for g in mine],
                                         numbers=mine, folder=str(fs.tmp), options=opt, settings=settings)))
        bar = progress_bar(total=m.n_tree, desc="export: trees baked and written", unit="tree", enabled=progress,
                           start=_start(scene, groups, tasks, client, None, progress))
        try:
            got = _gather(_run(client, jobs, on_submitted, fn=write_shards), start_time, "individual",
                          lambda part: bar.update(int(part.trees.size)))
        finally:
            bar.close()
        entries = got.entries
        _check_written(fs.tmp, entries, [(g, f"individual_{g}.glb") for g in range(len(indiv))])
        for g in range(len(indiv)):
            fs.path(entries[g]["file"])
        index = scene_index(m, pl, settings, start_time, opt, indiv, entries)
        fs.write_bytes(SCENE_FILE, (json.dumps(index, indent=1) + "\n").encode("utf-8"))
        fs.commit()
        fs = None
    finally:
        if fs is not None:
            fs.discard()
    size = sum(e["bytes"] for e in entries.values())
    ran = {"groups": len(groups), "largest_group": max(len(g) for g in groups), "tasks": len(jobs),
           "worker_s": got.busy, "worker_cpu_s": got.cpu, "write_s": got.write_s, "bytes_received": got.received,
           "files": len(indiv)}
    return FolderResult(path=folder, size_bytes=size, index=index, ran=ran)


def scene_index(m, pl: BakePlan, settings: dict, start_time: float, opt: GltfOptions, indiv: list[list[int]],
                entries: dict[int, dict]) -> dict:
    """``scene.json``: the clip's times, every individual's file, every tree's
    individual and placement (4 x 4, column vectors, world from the tree's
    own frame; its trunk base and yaw) and the error the files cost."""
    e2 = sum(e["tip_error_rms_cm"] ** 2 * e["n_samples"] for e in entries.values())
    n = sum(e["n_samples"] for e in entries.values())
    nf = pl.n + 1
    trees = []
    number_of = {k: g for g, grp in enumerate(indiv) for k in grp}
    for k in range(m.n_tree):
        g = number_of[k]
        trees.append({"index": k, "name": m.tree_name[k], "key": m.tree_key[k], "individual": g,
                      "file": entries[g]["file"],
                      "node": f"tree_{indiv[g].index(k)}" if len(indiv[g]) > 1 else individual_name(m, indiv[g], g),
                      "position_m": [round(float(v), 6) for v in m.tree_position[k]],
                      "yaw_rad": round(float(m.tree_yaw[k]), 9),
                      "placement": np.round(m.tree_placement(k), 9).tolist()})
    return {
        "format": SCENE_FORMAT, "format_version": SCENE_FORMAT_VERSION, "name": m.name,
        "clip": {"fps": pl.fps, "n_frames": nf, "duration_s": pl.n / pl.fps, "start_time_s": start_time,
                 "loop": pl.loop, "loop_fade_s": pl.nf_fade / pl.fps if pl.loop else 0.0,
                 "animation": "sway"},
        "coordinates": "glTF: Y up, metres; every file in world coordinates (place each at the origin)",
        "settings": json.loads(json.dumps(settings)),
        "max_joints": opt.joints,
        "tip_error_rms_cm": round(float(np.sqrt(e2 / max(n, 1))), 4),
        "tip_error_max_cm": round(max((e["tip_error_max_cm"] for e in entries.values()), default=0.0), 4),
        "individuals": [{"individual": g, "file": entries[g]["file"], "bytes": entries[g]["bytes"],
                         "trees": list(grp), "n_joints": entries[g]["n_joints"]} for g, grp in enumerate(indiv)],
        "trees": trees,
    }


# ---------------------------------------------------------------------------
# a USD stage of one layer per tree
# ---------------------------------------------------------------------------

USD_TREES_MARKER = ".treesway-usd-trees"
"""The marker file of a stage's folder of tree layers (:class:`treesway.fileio.FileSet`)."""
USD_TREE_NAMES = r"tree_[0-9]+\.usdc"
"""The file names a tree-layer folder's set owns."""


def tree_layer_folder(path: str | os.PathLike) -> Path:
    """The folder beside a sharded stage that holds its trees' layers:
    ``forest.usda`` -> ``forest_usda_trees/``."""
    p = Path(path)
    return p.parent / (p.name.replace(".", "_") + "_trees")


def check_tree_layer_folder(path: str | os.PathLike, name: str = "-o") -> None:
    """The tree-layer folder of the stage ``path`` must be absent, empty or one
    treesway wrote (it has the marker); otherwise ParameterError."""
    from treesway.fileio import check_side_folder

    check_side_folder(tree_layer_folder(path), path, "tree layers", USD_TREES_MARKER, USD_TREE_NAMES, name)


@dataclass
class UsdShardTask:
    """One worker's share of a sharded stage: the bake, the scene's index of
    each of its trees, where their layers go and where the textures are."""

    bake: GroupTask
    trees: list[int]
    folder: str
    textures_at: str
    options: GltfOptions
    settings: dict


def write_usd_shards(task: UsdShardTask) -> dict[str, Any]:
    """Runs on a worker: bake the task's trees, write one ``tree_<k>.usdc``
    layer per tree into ``task.folder``; returns the index entries (small)."""
    from .usd import write_usd

    c0 = time.process_time()
    task = replace(task, bake=materialized(task.bake))  # a recipe's trees grown here
    q, leaves, start, bake_s = bake_group(task.bake, source=True)
    t0 = time.perf_counter()
    assert task.bake.model is not None
    own = task.bake.model if task.bake.keep is None else take_trees(task.bake.model, task.bake.keep)[0]  # a tile's
    motion = finish(own, task.bake.plan, q, leaves, start, task.settings)
    del q, leaves
    files = []
    for local, k in enumerate(task.trees):
        sm = sub_motion(motion, [local])
        fname = f"tree_{k}.usdc"
        st = write_usd(sm, Path(task.folder) / fname, task.options, textures_at=task.textures_at)
        files.append({"tree": k, "file": fname, "bytes": (Path(task.folder) / fname).stat().st_size,
                      "n_joints": [int(j) for j in st.n_joints], "tip_error_rms_cm": float(st.tip_error_rms_cm),
                      "tip_error_max_cm": float(st.tip_error_max_cm), "n_branch": int(sm.model.n_branch)})
    out = {"start": start, "bake_s": bake_s, "write_s": time.perf_counter() - t0,
           "cpu_s": time.process_time() - c0, "files": files}
    if task.bake.recipe is not None and task.options.leaves:  # the forest's leaf colours, for its textures
        from .recipe import leaf_scales_of

        out["leaf_scales"] = leaf_scales_of(task.bake.model, task.bake.recipe)
    return out


def write_usd_layers(scene, pl: BakePlan, path: str | os.PathLike, options: GltfOptions | None = None, client=None,
                     n_tasks: int | None = None, progress: bool = False, path_name: str = "-o",
                     memory_limit_bytes: float | None = None, tiles: int | None = None,
                     halo: int = 1) -> FolderResult:
    """``-o NAME.usda`` (or ``.usdc``) on a cluster: each task writes its
    trees' layers (``NAME_usda_trees/tree_<k>.usdc``, each as
    :func:`treesway.export.usd.write_usd` writes that one tree), the client
    the textures once (``NAME_usda_textures/``) and the stage ``NAME.usda``,
    whose ``/<name>/Tree_<k>`` prims hold each tree's layer as a payload.
    The two folders are installed as sets, then the stage; a failure leaves
    all three as they were. ``tiles``, ``halo``: the tasks are spatial tiles
    (:func:`treesway.export.distributed.tile_split`), each writing its own
    trees' layers."""
    from treesway.fileio import FileSet, atomic_path

    from .usd import TEXTURE_NAMES, TEXTURES_MARKER, texture_files, texture_folder, write_payload_stage

    p = Path(path)
    m = scene.model
    opt = (options or GltfOptions()).for_model(m)
    groups = scene_groups(scene)
    if tiles is not None:
        cut = tile_split(m, tiles, halo, collisions=bool(getattr(scene.sim.params, "collisions", False)))
        tasks = tile_tasks(scene, pl, cut)
    else:
        tasks = group_tasks(scene, pl, groups, default_tasks(client) if n_tasks is None else n_tasks)
    if memory_limit_bytes is not None:
        _check_task_memory(pl, tasks, memory_limit_bytes)
    settings = settings_of(scene, pl)
    start_time = scene.time + pl.pre * pl.dt
    layers, textures = tree_layer_folder(p), texture_folder(p)
    tex_fs: FileSet | None = FileSet(textures, TEXTURES_MARKER, TEXTURE_NAMES, kind="treesway-usd-textures",
                                     name=path_name)
    assert tex_fs is not None
    fs: FileSet | None = None
    try:
        fs = FileSet(layers, USD_TREES_MARKER, USD_TREE_NAMES, kind="treesway-usd-trees", name=path_name)
        jobs = [(part, UsdShardTask(bake=gt, trees=part.trees.tolist(), folder=str(fs.tmp),
                                    textures_at=f"../{textures.name}", options=opt, settings=settings))
                for part, gt in tasks]
        from treesway.progress import bar as progress_bar

        bar = progress_bar(total=m.n_tree, desc="export: trees baked and written", unit="tree", enabled=progress,
                           start=_start(scene, groups, tasks, client, cut if tiles is not None else None, progress))
        try:
            got = _gather(_run(client, jobs, fn=write_usd_shards), start_time, "tree",
                          lambda part: bar.update(int(part.trees.size)))
        finally:
            bar.close()
        entries = got.entries
        _check_written(fs.tmp, entries, [(k, f"tree_{k}.usdc") for k in range(m.n_tree)])
        scales = None
        if is_spec_scene(scene):  # the forest is not held here: its looks' leaf colours from the tasks
            from .recipe import merge_scales

            scales = merge_scales(got.scales)
        for fname, blob in texture_files(m, opt.leaves, scales).items():
            tex_fs.write_bytes(fname, blob)
        for k in range(m.n_tree):
            fs.path(entries[k]["file"])
        e2 = sum(e["tip_error_rms_cm"] ** 2 * e["n_branch"] for e in entries.values())
        rms = float(np.sqrt(e2 / max(m.n_branch, 1)))
        top = max((e["tip_error_max_cm"] for e in entries.values()), default=0.0)
        with atomic_path(p, name=path_name) as tmp:
            write_payload_stage(tmp, m.name, pl.fps, pl.n, [f"./{layers.name}/{entries[k]['file']}"
                                                             for k in range(m.n_tree)],
                                {"max_joints": opt.joints, "tip_error_rms_cm": round(rms, 4),
                                 "tip_error_max_cm": round(top, 4), "fps": float(pl.fps), "n_trees": m.n_tree,
                                 "layers": layers.name, "start_time_s": start_time})
            tex_fs.commit()
            tex_fs = None
            fs.commit()
            fs = None
    finally:
        if fs is not None:
            fs.discard()
        if tex_fs is not None:
            tex_fs.discard()
    size = p.stat().st_size + sum(e["bytes"] for e in entries.values())
    index = {"trees": [entries[k] for k in range(m.n_tree)], "tip_error_rms_cm": round(rms, 4),
             "tip_error_max_cm": round(top, 4)}
    ran = {"groups": len(groups), "largest_group": max(len(g) for g in groups), "tasks": len(jobs),
           "worker_s": got.busy, "worker_cpu_s": got.cpu, "write_s": got.write_s, "bytes_received": got.received,
           "files": m.n_tree}
    if tiles is not None:
        ran["tiles"] = len(cut)
        ran["halo_trees"] = sum(len(t.halo) for t in cut)
    return FolderResult(path=p, size_bytes=size, index=index, ran=ran)


@dataclass
class _Gathered:
    """What the client keeps of the workers' results: each written file's
    entry by individual or tree, the workers' seconds (bake and write, write
    alone, CPU) and the bytes received."""

    entries: dict[int, dict]
    scales: list = field(default_factory=list)
    """Each result's ``leaf_scales`` (a spec's USD tasks: the leaves' colours)."""
    busy: float = 0.0
    write_s: float = 0.0
    cpu: float = 0.0
    received: int = 0


def _start(scene, groups, tasks, client, cut, progress: bool) -> str | None:
    """How the bake split the scene (the distributed bake's first lines,
    :func:`~treesway.export.distributed._split_lines`), for its progress."""
    if not progress:
        return None
    return "\n".join(_split_lines(scene, groups, len(tasks), worker_count(client), cut)) or None


def _gather(results, start_time: float, key: str, on_part=None) -> _Gathered:
    """Collect ``(part, result)`` pairs as they arrive: every clip must start
    at ``start_time``; each file entry is kept under ``entry[key]``."""
    got = _Gathered({})
    for part, result in results:
        got.received += result_bytes(result)
        if result["start"] != start_time:
            raise DistributedBakeError(f"a worker's clip starts at {result['start']!r} s, expected {start_time!r} s")
        for e in result["files"]:
            got.entries[e[key]] = e
        if "leaf_scales" in result:
            got.scales.append(result["leaf_scales"])
        got.busy += result["bake_s"] + result["write_s"]
        got.write_s += result["write_s"]
        got.cpu += result["cpu_s"]
        if on_part is not None:
            on_part(part)
    return got


def _check_written(folder: Path, entries: dict[int, dict], expected: list[tuple[int, str]]) -> None:
    """Every expected ``(key, file name)`` reported by a worker and present in ``folder``."""
    missing = [fname for k, fname in expected if k not in entries or not (folder / entries[k]["file"]).is_file()]
    if missing:
        raise DistributedBakeError(f"the workers did not write {', '.join(missing[:3])}"
                                   f"{' ...' if len(missing) > 3 else ''} into {str(folder)!r} (is the output "
                                   "on a file system every worker sees at the same path?)")


def _check_task_memory(pl: BakePlan, tasks, limit: float) -> None:
    """ParameterError when the largest task would keep more than ``limit``
    bytes of series (:func:`treesway.export.motion.series_bytes`)."""
    most = max(task_series_bytes(pl, gt) for _, gt in tasks)
    if most > limit:
        raise ParameterError(f"seconds/fps: a task would keep about {most / 2**30:.3g} GiB of series in memory, over "
                             f"the memory limit {limit / 2**30:g} GiB; shorten the run, or bake on more workers")
