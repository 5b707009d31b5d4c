"""The bake spread over a Dask cluster (``treesway export --workers N`` /
``--scheduler ADDRESS``; see ``docs/distributed.md``).

A scene's wind is a function of position and time, so trees that cannot
touch move independently: the scene is split into **groups of trees that
cannot interact** (:func:`scene_groups`: with branch-branch contact in the
dynamics, trees whose crowns' bounding discs, widened by a sway margin,
overlap go to the same group, a connected-components split,
:func:`interaction_groups`; without contact every tree is its own group),
the groups are packed into tasks (:func:`pack`), each simulated for the whole clip as a
sub-model built from the same trees (:func:`take_trees`: the model's arrays
sliced, not rebuilt) on a worker, and the client assembles the clip and
writes the output as a single-process export does. Each entity's noise (the
leaves' flutter, the spring method's load) is the full scene's: a sub-scene
takes its rows of the full scene's noise banks, so a tree's motion is the
same whichever trees share its worker.

A forest whose crowns interlock is one group, so one task. **Spatial tiles**
(:func:`tile_split`, ``tiles=N``, ``treesway export --tiles N``) split it
anyway: the forest is cut into ``N`` tiles of about equal work, and each
tile's task simulates its own trees together with a halo of the trees whose
crowns can touch them (``halo`` rings of neighbours), and records only its
own. A tree whose neighbours all lie in its task moves as in the whole
forest for as long as those neighbours do; at a tile's edge the halo's own
outer neighbours are missing, so contact across the edge is approximate (the
error is measured in ``docs/distributed.md``). Tiles that no crown crosses
bake exactly as without tiles.

Dask redoes the tasks of a worker that dies; a task that fails (a tree whose
simulation breaks down) stops the bake with one line and no output.
"""

from __future__ import annotations

import os
import re
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from treesway.model import Lump, TreeModel
from treesway.validate import ParameterError

from .motion import BakedMotion, BakePlan, LeafRecord, finish, record, series_bytes, settings_of

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

SWAY_MARGIN = 0.1
"""Widening of a crown's bounding disc for its sway, as a fraction of the tree's height."""
CONNECT_TIMEOUT_S = 5.0
"""How long ``--scheduler`` waits for the scheduler to answer, s."""


class DistributedBakeError(RuntimeError):
    """The distributed bake failed (a tree's simulation, or the cluster): one line."""


SCHEDULER_SCHEMES = ("tcp", "tls", "ucx", "ws", "wss")
"""The address schemes of a Dask scheduler that a client can reach over a network."""
_SCHEDULER = re.compile(rf"(?:(?:{'|'.join(SCHEDULER_SCHEMES)})://)?"
                        r"(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9](?:[A-Za-z0-9._-]*[A-Za-z0-9])?):([0-9]{1,5})", re.ASCII)


def check_scheduler(address: Any, name: str = "scheduler") -> str:
    """``address`` if it has the form of a Dask scheduler's address,
    ``[SCHEME://]HOST:PORT`` (``tcp://10.0.0.5:8786``; scheme tcp, tls, ucx,
    ws or wss, tcp when left out; a port 1-65535), else a ParameterError that
    says what one looks like -- before any connection is tried."""
    m = _SCHEDULER.fullmatch(address) if isinstance(address, str) else None
    if m is None or not 1 <= int(m.group(2)) <= 65535:
        raise ParameterError(f"{name}: got {address!r}, expected a Dask scheduler address tcp://HOST:PORT "
                             "(e.g. tcp://10.0.0.5:8786, the address the scheduler prints; tls://, ucx://, ws:// "
                             "and wss:// likewise)")
    return address


def usable_cores() -> int:
    """The CPU cores this process may run on (its affinity; else ``os.cpu_count()``)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def check_workers(workers: Any, name: str = "workers") -> int:
    """A local cluster's worker count: an integer from 1 to :func:`usable_cores`
    (each worker process bakes on one core; more would only compete for
    them). ParameterError otherwise."""
    from treesway import validate

    n = validate.integer(name, workers, min=1)
    cores = usable_cores()
    if n > cores:
        raise ParameterError(f"{name}: got {n}, expected at most {cores}, the CPU cores this process may use "
                             "(each worker process bakes on one core: more would only compete for them)")
    return n


def need_distributed(name: str = "--workers") -> None:
    """A ParameterError when Dask's distributed scheduler is not installed."""
    import importlib.util

    if importlib.util.find_spec("distributed") is None or importlib.util.find_spec("dask") is None:
        raise ParameterError(f"{name}: the distributed bake needs dask and distributed, which are not installed "
                             "(pip install 'treesway[distributed]')")


# ---------------------------------------------------------------------------
# splitting a scene
# ---------------------------------------------------------------------------


def crown_discs(model, margin: float = SWAY_MARGIN) -> tuple[F64, F64]:
    """Per tree, the horizontal (X, Z) disc that holds its crown at rest: the
    centre (n_tree, 2) at the trunk's base and the radius (n_tree,) to its
    farthest branch tip, base or leaf, widened by ``margin`` x the tree's
    height, m."""
    centre, radius, span = crown_extent(model)
    return centre, radius + margin * span


def crown_extent(model) -> tuple[F64, F64, F64]:
    """Per tree, what :func:`crown_discs` is made of: the disc's centre
    (n_tree, 2), its radius before the sway margin (n_tree,) and the crown's
    height span (n_tree,), m; a forest summary
    (:class:`treesway.export.recipe.ForestSummary`) holds them."""
    if not isinstance(model, TreeModel):
        return model.crown_centre, model.crown_radius, model.crown_span
    n = model.n_tree
    starts = np.asarray(model.tree_branch_start, np.int64)
    tree = np.asarray(model.branch_tree, np.int64)
    centre = model.branch_base[starts[:-1]][:, (0, 2)]
    pts = np.concatenate([model.branch_tip, model.branch_base])
    owner = np.concatenate([tree, tree])
    if model.n_leaf:
        lb = model.leaf_branch
        leaf = model.branch_base[lb] + np.einsum("nij,nj->ni", model.branch_frame[lb], model.leaf_offset)
        leaf = leaf + model.leaf_length[:, None] * np.abs(model.branch_frame[lb][:, :, 1])  # a leaf's reach
        pts = np.concatenate([pts, leaf])
        owner = np.concatenate([owner, tree[lb]])
    d = np.linalg.norm(pts[:, (0, 2)] - centre[owner], axis=1)
    radius = np.zeros(n)
    np.maximum.at(radius, owner, d)
    low = np.full(n, np.inf)
    high = np.full(n, -np.inf)
    np.minimum.at(low, owner, pts[:, 1])
    np.maximum.at(high, owner, pts[:, 1])
    return centre, radius, high - low


def touching_pairs(model: TreeModel, margin: float = SWAY_MARGIN) -> I64:
    """(k, 2) pairs of trees ``i < j`` whose :func:`crown_discs` overlap: the
    trees that may touch."""
    from scipy.spatial import cKDTree

    if model.n_tree < 2:
        return np.zeros((0, 2), np.int64)
    centre, radius = crown_discs(model, margin)
    pairs = cKDTree(centre).query_pairs(2.0 * float(radius.max()), output_type="ndarray")
    if len(pairs):
        dist = np.linalg.norm(centre[pairs[:, 0]] - centre[pairs[:, 1]], axis=1)
        pairs = pairs[dist < radius[pairs[:, 0]] + radius[pairs[:, 1]]]
    return np.asarray(pairs, np.int64).reshape(-1, 2)


def interaction_groups(model: TreeModel, margin: float = SWAY_MARGIN) -> list[list[int]]:
    """Trees that may touch, as groups (lists of tree indices, each sorted;
    groups ordered by their first tree): the connected components of the
    graph whose edges join trees with overlapping :func:`crown_discs`."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = model.n_tree
    if n == 1:
        return [[0]]
    pairs = touching_pairs(model, margin)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n)) if len(pairs) else \
        coo_matrix((n, n))
    _, label = connected_components(graph, directed=False)
    groups: dict[int, list[int]] = {}
    for k, lab in enumerate(label.tolist()):
        groups.setdefault(lab, []).append(k)
    return sorted(groups.values(), key=lambda g: g[0])


def pack(groups: list[list[int]], sizes: NDArray, n_tasks: int) -> list[list[int]]:
    """Groups into at most ``n_tasks`` tasks of about equal work (``sizes``:
    the branches of each tree; the largest groups placed first, each on the
    lightest task), every task with at least two trees where the scene has
    two (a model of one tree steps on a path of its own in the dynamics, so a
    task of one tree could round differently from the same tree in the
    scene). A task's trees, sorted, are simulated together; its groups still
    cannot touch each other."""
    order = sorted(groups, key=lambda g: -int(np.asarray(sizes)[g].sum()))
    n = max(1, min(int(n_tasks), len(order)))
    bins: list[list[int]] = [[] for _ in range(n)]
    load = np.zeros(n)
    for g in order:
        i = int(np.argmin(load))
        bins[i].extend(g)
        load[i] += float(np.asarray(sizes)[g].sum())
    bins = [b for b in bins if b]
    while len(bins) > 1 and min(len(b) for b in bins) < 2:
        lone = min(range(len(bins)), key=lambda i: len(bins[i]))
        rest = [i for i in range(len(bins)) if i != lone]
        into = min(rest, key=lambda i: (sum(int(sizes[k]) for k in bins[i]), i))
        bins[into].extend(bins.pop(lone))
    return [sorted(b) for b in bins]


TILE_HALO = 1
"""Rings of neighbours a tile's task simulates beside its own trees (``halo``)."""


@dataclass(frozen=True)
class Tile:
    """A tile of a forest: the trees it records (``own``) and the trees it
    also simulates (``halo``: those within ``halo`` rings of touching crowns
    of its own), sorted tree indices of the whole scene."""

    own: list[int]
    halo: list[int]


def tile_split(model: TreeModel, n_tiles: int, halo: int = TILE_HALO, collisions: bool = True,
               margin: float = SWAY_MARGIN) -> list[Tile]:
    """The forest cut into at most ``n_tiles`` spatial tiles of about equal
    work (branches), by halving the trees' crown centres along the longer
    horizontal side of their box, again and again (a k-d split; at least two
    trees a tile, so no tile is a model of one tree); each tile with the
    trees within ``halo`` rings of touching crowns (:func:`touching_pairs`)
    of its own, when ``collisions`` (without contact trees never act on each
    other: no halo)."""
    from treesway import validate

    n_tiles = validate.integer("tiles", n_tiles, min=1)
    halo = validate.integer("tile halo", halo, min=0, max=8)
    n = model.n_tree
    centre, _ = crown_discs(model, margin)
    sizes = np.diff(np.asarray(model.tree_branch_start, np.int64)).astype(np.float64)

    def cut(trees: I64, k: int) -> list[I64]:
        if k <= 1 or trees.size < 4:
            return [trees]
        span = centre[trees].max(0) - centre[trees].min(0)
        axis = int(np.argmax(span))
        order = trees[np.lexsort((trees, centre[trees, axis]))]  # along the axis, ties by index
        k_left = k // 2
        share = np.cumsum(sizes[order]) / sizes[order].sum()
        at = int(np.searchsorted(share, k_left / k)) + 1
        at = min(max(at, 2), order.size - 2)
        return cut(np.sort(order[:at]), k_left) + cut(np.sort(order[at:]), k - k_left)

    own = cut(np.arange(n, dtype=np.int64), min(n_tiles, max(1, n // 2)))
    neighbours: list[set[int]] = [set() for _ in range(n)]
    if collisions:
        for i, j in touching_pairs(model, margin).tolist():
            neighbours[i].add(j)
            neighbours[j].add(i)
    out = []
    for t in own:
        mine = set(t.tolist())
        ring, seen = set(mine), set(mine)
        for _ in range(halo):
            ring = {w for v in ring for w in neighbours[v]} - seen
            seen |= ring
        out.append(Tile(own=sorted(mine), halo=sorted(seen - mine)))
    return out


def scene_groups(scene, margin: float = SWAY_MARGIN) -> list[list[int]]:
    """The groups a scene's bake may be split into: with branch-branch
    contact in the dynamics (``DynamicsParams.collisions``), trees whose
    crowns can touch (:func:`interaction_groups`); without it, every tree on
    its own (trees then never act on each other)."""
    if getattr(scene.sim.params, "collisions", False):
        return interaction_groups(scene.model, margin)
    return [[k] for k in range(scene.model.n_tree)]


@dataclass
class Part:
    """Where a sub-model's rows sit in the full model: branch, leaf and plane
    indices (each the concatenation of its trees' contiguous ranges)."""

    trees: I64
    branches: I64
    leaves: I64
    planes: I64


def _ranges(starts: NDArray, trees: I64) -> I64:
    s = np.asarray(starts, np.int64)
    parts = [np.arange(s[k], s[k + 1], dtype=np.int64) for k in trees.tolist()]
    return np.concatenate(parts) if parts else np.zeros(0, np.int64)


def part_of(model: TreeModel, trees: list[int] | NDArray) -> Part:
    """Where the trees ``trees`` (sorted) sit in ``model``: their rows."""
    t = np.asarray(sorted(int(k) for k in trees), np.int64)
    return Part(trees=t, branches=_ranges(model.tree_branch_start, t), leaves=_ranges(model.tree_leaf_start, t),
                planes=_ranges(model.tree_plane_start, t))


def take_trees(model: TreeModel, trees: list[int] | NDArray) -> tuple[TreeModel, Part]:
    """The trees ``trees`` (sorted) of a forest-layout model as a model of
    their own: every array is the full model's, sliced (values unchanged, so
    each tree's data is bit for bit the same), indices renumbered."""
    t = np.asarray(sorted(int(k) for k in trees), np.int64)
    b = _ranges(model.tree_branch_start, t)
    lv = _ranges(model.tree_leaf_start, t)
    pl = _ranges(model.tree_plane_start, t)
    new_b = np.full(model.n_branch, -1, np.int64)
    new_b[b] = np.arange(b.size)
    new_t = np.full(model.n_tree, -1, np.int64)
    new_t[t] = np.arange(t.size)
    par = model.branch_parent[b]
    depth = model.branch_depth[b]
    level_order = np.argsort(depth, kind="stable").astype(np.int32)
    level_start = np.searchsorted(depth[level_order], np.arange(int(depth.max()) + 2)).astype(np.int32)

    def starts(full: NDArray) -> NDArray[np.int32]:
        counts = np.diff(np.asarray(full, np.int64))[t]
        return np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)

    sub = replace(
        model,
        branch_parent=np.where(par >= 0, new_b[np.maximum(par, 0)], -1).astype(np.int32),
        branch_depth=depth, level_start=level_start, level_order=level_order,
        branch_n_children=model.branch_n_children[b], branch_base=model.branch_base[b],
        branch_frame=model.branch_frame[b], branch_rel_rot=model.branch_rel_rot[b],
        branch_attach=model.branch_attach[b], branch_length=model.branch_length[b],
        branch_radius=model.branch_radius[b], branch_mass=model.branch_mass[b],
        branch_leaf_mass=model.branch_leaf_mass[b], branch_stiffness=model.branch_stiffness[b],
        branch_stiffness_factor=(None if model.branch_stiffness_factor is None
                                 else model.branch_stiffness_factor[b]),
        branch_eff_mass=model.branch_eff_mass[b], branch_damping=model.branch_damping[b],
        plane_branch=new_b[model.plane_branch[pl]].astype(np.int32), plane_area=model.plane_area[pl],
        plane_normal=model.plane_normal[pl],
        leaf_branch=new_b[model.leaf_branch[lv]].astype(np.int32), leaf_offset=model.leaf_offset[lv],
        leaf_rot=model.leaf_rot[lv], leaf_length=model.leaf_length[lv], leaf_width=model.leaf_width[lv],
        tree_branch_start=starts(model.tree_branch_start), tree_leaf_start=starts(model.tree_leaf_start),
        tree_plane_start=starts(model.tree_plane_start),
        branch_tree=new_t[model.branch_tree[b]].astype(np.int32),
        tree_position=model.tree_position[t], tree_yaw=model.tree_yaw[t],
        tree_name=tuple(model.tree_name[k] for k in t.tolist()),
        tree_key=tuple(model.tree_key[k] for k in t.tolist()),
        lump=(None if model.lump is None else
              Lump(*(np.asarray(a)[b] for a in (model.lump.mass, model.lump.first, model.lump.second,
                                                  model.lump.wood_area)))),
    )
    return sub, Part(trees=t, branches=b, leaves=lv, planes=pl)


# ---------------------------------------------------------------------------
# the full scene's noise
# ---------------------------------------------------------------------------


def noise_banks(scene) -> dict[str, Any]:
    """Every :class:`~treesway.noise.NoiseBank` a scene holds, by attribute
    path (``leaves.noise``, the spring method's per-branch noise, ...),
    looked up two levels deep (wherever the simulator keeps them)."""
    from treesway.noise import NoiseBank

    out: dict[str, Any] = {}

    def walk(obj, path: str, depth: int) -> None:
        for name, val in sorted(vars(obj).items()):
            where = f"{path}.{name}" if path else name
            if isinstance(val, NoiseBank):
                out[where] = val
            elif depth > 0 and hasattr(val, "__dict__") and not isinstance(val, (type, TreeModel, np.ndarray)) \
                    and type(val).__module__.startswith("treesway"):
                walk(val, where, depth - 1)

    walk(scene, "", 3)
    return out


def noise_rows(scene, part: Part) -> dict[str, tuple[NDArray, NDArray]]:
    """The rows of the full scene's noise banks that belong to ``part``:
    per bank, its table indices and offsets (entities are the model's leaves
    or branches, by the bank's size)."""
    m = scene.model
    out = {}
    for path, bank in noise_banks(scene).items():
        n = bank.index.shape[0]
        rows = part.leaves if path.startswith("leaves.") and n == m.n_leaf else \
            part.branches if n == m.n_branch else None
        if rows is None:
            raise DistributedBakeError(f"noise bank {path!r} has {n} rows, neither the model's leaves nor its "
                                       "branches: cannot split the scene")
        out[path] = (bank.index[rows], bank.offset[rows])
    return out


def _use_rows(scene, rows: dict[str, tuple[NDArray, NDArray]]) -> None:
    banks = noise_banks(scene)
    if set(banks) != set(rows):
        raise DistributedBakeError(f"the worker's scene holds noise banks {sorted(banks)}, the client's "
                                   f"{sorted(rows)}: different treesway versions?")
    for path, (index, offset) in rows.items():
        bank = banks[path]
        if bank.index.shape != index.shape:
            raise DistributedBakeError(f"noise bank {path!r}: {index.shape[0]} rows sent for {bank.index.shape[0]}")
        bank.index = np.ascontiguousarray(index)
        bank.offset = np.ascontiguousarray(offset)
    scene.leaves.refresh_layout()  # the leaf kernels read their rows from the bank once


# ---------------------------------------------------------------------------
# the task and the client
# ---------------------------------------------------------------------------


@dataclass
class GroupTask:
    """One worker's share: a sub-model, the scene's settings, its noise rows,
    the plan; or, for a scene made from a spec
    (:class:`treesway.export.recipe.SpecScene`), no model and no rows but
    the ``recipe`` the worker grows its trees and draws their rows from
    (:func:`materialized`)."""

    model: TreeModel | None
    wind: Any
    dynamics: Any
    leaves: Any
    seed: int
    rows: dict | None
    plan: BakePlan
    n_threads: int | None = None
    keep: Any = None
    """The sub-model's trees whose motion the task returns (a tile's own,
    not its halo): None, all of them."""
    recipe: Any = None
    """A :class:`treesway.export.recipe.TreeRecipe` (``sub_model()``,
    ``rows(scene)``, ``series_shape()``), or None (the model and rows are given)."""


def materialized(task: GroupTask) -> GroupTask:
    """Runs on a worker: ``task`` with its sub-model grown from its recipe
    (:meth:`treesway.export.recipe.TreeRecipe.sub_model`; itself when it has its model)."""
    if task.model is not None or task.recipe is None:
        return task
    return replace(task, model=task.recipe.sub_model())


def _kept(model: TreeModel, keep) -> tuple[I64, I64]:
    """The branch and leaf rows of the trees ``keep`` of ``model`` (all with None)."""
    if keep is None:
        return np.arange(model.n_branch, dtype=np.int64), np.arange(model.n_leaf, dtype=np.int64)
    t = np.asarray(keep, np.int64)
    return _ranges(model.tree_branch_start, t), _ranges(model.tree_leaf_start, t)


def bake_group(task: GroupTask, source: bool = False) -> tuple[NDArray, LeafRecord | None, float, float]:
    """Runs on a worker: the group's recorded local rotations and leaf record
    (as :func:`treesway.export.motion.record`: the times and branch gains of
    the frames; with the leaves' source only with ``source``, the client has
    the full scene's), the simulation time of frame 0, and the wall time it
    took, s."""
    from treesway.scene import Scene

    t0 = time.perf_counter()
    task = materialized(task)
    assert task.model is not None
    scene = Scene(task.model, task.wind, task.dynamics, task.leaves, seed=task.seed)
    if task.rows is None:  # a recipe's: the whole scene's rows, drawn here
        _use_rows(scene, task.recipe.rows(scene))
    else:
        _use_rows(scene, task.rows)
    start = scene.time + task.plan.pre * task.plan.dt
    q, leaves = record(scene, task.plan)
    if task.keep is not None:  # a tile: its own trees' rows, not its halo's
        b, lv = _kept(task.model, task.keep)
        q = np.ascontiguousarray(q[:, b])
        leaves = None if leaves is None else leaves.keep(b, lv)
    if leaves is not None and not source:
        leaves = LeafRecord(leaves.time, leaves.gain, None, leaves.across)
    return q, leaves, start, time.perf_counter() - t0


def _scene_wind(scene):
    """The WindParams that, offset by the scene's seed, give the scene's wind
    (its own params; for a scene blowing another scene's field, their seed
    moved by the difference of the two scenes' seeds)."""
    wp = scene.wind.params
    offset = int(getattr(scene.wind, "seed_offset", scene.seed))
    if offset != scene.seed:
        seed = wp.seed + offset - scene.seed
        if seed < 0:
            raise ParameterError(f"the scene's wind is another scene's (seed {offset}), whose textures no wind seed "
                                 f"offset by this scene's seed {scene.seed} gives; bake it in this process, or set "
                                 "its wind from WindParams")
        wp = replace(wp, seed=seed)
    return wp


def groups_phrase(n_groups: int, largest: int) -> str:
    """``12 groups that cannot touch (largest 22)``; one group is ``1 group
    (its 3 trees may touch)`` ("1 group that cannot touch" read as if
    nothing could)."""
    if n_groups == 1:
        return f"1 group (its {largest} trees may touch)" if largest > 1 else "1 group of 1 tree"
    return f"{n_groups} groups that cannot touch (largest {largest})"


def open_client(workers: int | None = None, scheduler: str | None = None, threads_per_worker: int = 1,
                scheduler_name: str = "scheduler"):
    """A Dask client and the cluster it started (None with ``scheduler``):
    ``workers`` local worker processes (``distributed.LocalCluster``), or the
    existing cluster at ``scheduler``. ParameterError when it cannot be had."""
    import logging

    if scheduler is not None:
        check_scheduler(scheduler)
    elif workers is not None:
        check_workers(workers)
    need_distributed("scheduler" if scheduler is not None else "workers")
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            return Client(scheduler, timeout=CONNECT_TIMEOUT_S, set_as_default=False), None
        except (OSError, TimeoutError, ValueError) as e:
            msg = " ".join(str(e).split()) or type(e).__name__
            raise ParameterError(f"{scheduler_name}: cannot reach a Dask scheduler at {scheduler!r} ({msg})") from None
    import warnings

    n = int(workers or 1)
    env = {"NUMBA_NUM_THREADS": str(threads_per_worker), "OMP_NUM_THREADS": "1"}
    with warnings.catch_warnings():  # "port 8787 in use, using another": no dashboard is asked for
        warnings.filterwarnings("ignore", message=".*already in use", category=UserWarning)
        # only what is critical: a worker's heartbeat racing the shutdown is no error
        # (the workers ignore a terminal's Ctrl-C, which reaches them too: treesway.export.dask_worker)
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.CRITICAL, env=env, preload=["treesway.export.dask_worker"])
    return Client(cluster, set_as_default=False), cluster


def distributed_bake(scene, pl: BakePlan, client=None, groups: list[list[int]] | None = None,
                     n_tasks: int | None = None, progress: bool = False,
                     on_submitted=None, tiles: int | None = None, halo: int = TILE_HALO,
                     memory_limit_bytes: float | None = None) -> tuple[BakedMotion, dict]:
    """Bake ``scene`` (never stepped here) over the cluster of ``client``:
    the groups of trees that cannot touch (default :func:`scene_groups`)
    packed into tasks (:func:`pack`; ``n_tasks`` default four per worker),
    the heaviest first; the clip assembled as
    :func:`treesway.export.motion.bake` makes it. ``client`` None runs the
    tasks here, one after another (the same split). Returns the clip and what
    ran (groups, tasks, worker seconds). ``on_submitted``: called with the
    futures once they are submitted. ``tiles``: cut the forest into that
    many spatial tiles instead (:func:`tile_split`, each with ``halo`` rings
    of neighbours simulated beside its own trees), one task each: contact
    across a tile's edge is then approximate; with ``memory_limit_bytes``,
    refused when the tiles that may run at once (one a worker, the largest)
    would record more series than that (the halo trees are recorded by
    every tile they border)."""
    from treesway.progress import bar as progress_bar

    m = scene.model
    if tiles is not None and groups is not None:
        raise ParameterError("groups: not with tiles (the tiles are the split)")
    groups = scene_groups(scene) if groups is None else groups
    start_time = scene.time + pl.pre * pl.dt
    with_leaves = pl.leaves and m.n_leaf > 0
    q = np.empty((pl.n_recorded, m.n_branch, 4))
    times: NDArray | None = None
    gain = np.empty((pl.n_recorded, m.n_branch)) if with_leaves else None
    across = np.empty((pl.n_recorded, m.n_branch, 3)) if with_leaves and scene.leaves.tilt > 0.0 else None
    n_workers = worker_count(client)
    if n_tasks is None:
        n_tasks = 4 * n_workers
    if tiles is not None:
        cut = tile_split(m, tiles, halo, collisions=bool(getattr(scene.sim.params, "collisions", False)))
        tasks = tile_tasks(scene, pl, cut)
        if memory_limit_bytes is not None:
            check_tiles_memory(pl, tasks, n_workers, memory_limit_bytes)
    else:
        cut = None
        tasks = group_tasks(scene, pl, groups, n_tasks)
    busy = 0.0
    received = 0
    split = _split_lines(scene, groups, len(tasks), n_workers, cut) if progress else []
    bar = progress_bar(total=m.n_tree, desc="export: trees baked", unit="tree", enabled=progress,
                       start="\n".join(split) if split else None)
    try:
        for part, result in _run(client, tasks, on_submitted):
            received += result_bytes(result)
            gq, grec, gstart, wall = result
            if gstart != start_time:
                raise DistributedBakeError(f"a worker's clip starts at {gstart!r} s, expected {start_time!r} s")
            q[:, part.branches] = gq
            if gain is not None and grec is not None:
                if times is None:
                    times = grec.time
                elif not np.array_equal(times, grec.time):
                    raise DistributedBakeError("the workers' frames are at different times")
                gain[:, part.branches] = grec.gain
                if across is not None and grec.across is not None:
                    across[:, part.branches] = grec.across
            busy += wall
            bar.update(int(part.trees.size))
    finally:
        bar.close()
    rec = None
    if gain is not None and times is not None:  # the leaves' angles are made from the full scene's noise rows
        rec = LeafRecord(times, gain, scene.leaves.source(), across)
    motion = finish(m, pl, q, rec, start_time, settings_of(scene, pl))
    ran = {"groups": len(groups), "largest_group": max(len(g) for g in groups), "tasks": len(tasks),
           "worker_s": busy, "bytes_received": received}
    if cut is not None:
        ran["tiles"] = len(cut)
        ran["halo_trees"] = sum(len(t.halo) for t in cut)
    return motion, ran


def worker_count(client) -> int:
    """The workers of ``client``'s cluster, at least one (no client: this process, one)."""
    return max(1, len(client.scheduler_info().get("workers", {}))) if client is not None else 1


def default_tasks(client) -> int:
    """Four tasks per worker of ``client`` (four with no client)."""
    return 4 * worker_count(client)


def group_tasks(scene, pl: BakePlan, groups: list[list[int]], n_tasks: int) -> list[tuple[Part, GroupTask]]:
    """The groups packed into at most ``n_tasks`` tasks (:func:`pack`), the
    heaviest first, each a sub-model of its trees with the scene's settings
    and its rows of the scene's noise."""
    sizes = np.diff(np.asarray(scene.model.tree_branch_start, np.int64))
    return [_task(scene, pl, trees)
            for trees in sorted(pack(groups, sizes, n_tasks), key=lambda b: -int(sizes[b].sum()))]


def _task(scene, pl: BakePlan, trees: list[int], own: list[int] | None = None) -> tuple[Part, GroupTask]:
    """The task that simulates the trees ``trees`` (sorted) of ``scene``: a
    sub-model of them with the scene's settings and its rows of the scene's
    noise, returning the motion of them all, or of ``own`` only (a tile's,
    not its halo's); the part is where the returned trees sit in the scene."""
    m = scene.model
    keep = None if own is None else np.searchsorted(np.asarray(trees), np.asarray(own)).astype(np.int64)
    if hasattr(scene, "recipe_of"):  # a spec's (recipe.SpecScene): the worker grows the trees, draws their rows
        part = part_of(m, trees)
        task = GroupTask(model=None, wind=_scene_wind(scene), dynamics=scene.sim.params, leaves=scene.leaves.params,
                         seed=scene.seed, rows=None, plan=pl, keep=keep, recipe=scene.recipe_of(part.trees))
    else:
        sub, part = take_trees(m, trees)
        task = GroupTask(model=sub, wind=_scene_wind(scene), dynamics=scene.sim.params, leaves=scene.leaves.params,
                         seed=scene.seed, rows=noise_rows(scene, part), plan=pl, keep=keep)
    return (part if own is None else part_of(m, own)), task


def tile_tasks(scene, pl: BakePlan, cut: list[Tile]) -> list[tuple[Part, GroupTask]]:
    """One task per tile, the heaviest first: a sub-model of its own and halo
    trees (and the scene's noise rows of them), returning its own trees'
    motion; the part is where those sit in the full model."""
    sizes = np.diff(np.asarray(scene.model.tree_branch_start, np.int64))
    return [_task(scene, pl, sorted(tile.own + tile.halo), tile.own)
            for tile in sorted(cut, key=lambda c: -int(sizes[c.own + c.halo].sum()))]


def task_series_bytes(pl: BakePlan, gt: GroupTask) -> int:
    """The series a task records, bytes (:func:`treesway.export.motion.series_bytes`
    of its sub-model: rotations, twice, and the leaves' record)."""
    if gt.model is None:
        n_branch, n_leaf, tree = gt.recipe.series_shape()
    else:
        sub = gt.model
        n_branch, n_leaf = sub.n_branch, sub.n_leaf
        tree = int(np.diff(np.asarray(sub.tree_leaf_start, np.int64)).max(initial=0))
    n_leaf = n_leaf if pl.leaves else 0
    return series_bytes(pl.n_recorded, n_branch, n_leaf, tree if n_leaf else 0,
                        tilt=bool(gt.leaves is not None and gt.leaves.tilt_deg > 0))


def check_tiles_memory(pl: BakePlan, tasks: list[tuple[Part, GroupTask]], n_workers: int, limit: float) -> None:
    """ParameterError when the ``n_workers`` largest tiles' series (each
    task's rotations, twice, and the leaves' record, halo included:
    :func:`treesway.export.motion.series_bytes`) would pass ``limit`` bytes
    together."""
    per = sorted((task_series_bytes(pl, gt) for _, gt in tasks), reverse=True)
    most = float(sum(per[:max(1, n_workers)]))
    if most > limit:
        raise ParameterError(f"tiles: the {min(len(per), max(1, n_workers))} largest tiles, halos included, would "
                             f"record about {most / 2**30:.3g} GiB of series at once, over the memory limit "
                             f"{limit / 2**30:g} GiB; fewer tiles or workers, a smaller halo, or a shorter run")


def result_bytes(result: Any) -> int:
    """The size of a task's result as it travels from a worker to the client
    (pickled, protocol 5, its arrays' buffers included), bytes."""
    import pickle

    return len(pickle.dumps(result, protocol=5))


def _split_lines(scene, groups: list[list[int]], n_tasks: int, n_workers: int, cut=None) -> list[str]:
    """The lines that start a bake's progress: how the scene was split, and a
    note when that keeps workers idle (printed at once on a terminal, as the
    start of the progress lines off one); first, on stderr, the compile line
    when the workers will compile the kernels."""
    import sys

    from treesway.progress import is_terminal
    from treesway.scene.scene import note_compiling

    m = scene.model
    note_compiling(scene.sim.method, 2 if m.n_tree > 1 else 1, leaves=m.n_leaf > 0)  # a task of 2+ trees: a forest
    largest = max(len(g) for g in groups)
    s = lambda n: "s" if n != 1 else ""  # noqa: E731
    out = [f"export: baking {m.n_tree} tree{s(m.n_tree)} on {n_workers} worker{s(n_workers)}: "
           f"{groups_phrase(len(groups), largest)}, {n_tasks} task{s(n_tasks)} ..."]
    if cut is not None:
        halo = sum(len(t.halo) for t in cut)
        out[0] = (f"export: baking {m.n_tree} tree{s(m.n_tree)} on {n_workers} worker{s(n_workers)} in {len(cut)} "
                  f"tile{s(len(cut))} ({halo} halo simulation{s(halo)} beside the tiles' own trees; contact "
                  "across a tile's edge is approximate) ...")
    elif n_tasks < n_workers and largest > 1:
        out.append(f"export: note: {n_tasks} task{s(n_tasks)} for {n_workers} workers: branch contact joins trees "
                   f"whose crowns can touch into one group, baked by one worker (the largest holds {largest} of "
                   f"the {m.n_tree} trees); without contact every tree bakes on its own, and more space between "
                   "the trees splits the groups")
    elif n_tasks < n_workers:  # every group one tree: the tasks are few because each holds two trees or more
        out.append(f"export: note: {n_tasks} task{s(n_tasks)} for {n_workers} workers: a task holds at least two "
                   f"trees (a model of one tree steps on a path of its own and could round differently), so "
                   f"{m.n_tree} trees make at most {max(1, m.n_tree // 2)} task{s(max(1, m.n_tree // 2))}")
    if is_terminal():
        print("\n".join(out), file=sys.stderr, flush=True)
    return out


def _failed(part: Part, e: BaseException) -> DistributedBakeError:
    what = f"trees {part.trees[0]}..{part.trees[-1]}" if part.trees.size > 1 else f"tree {part.trees[0]}"
    msg = " ".join(str(e).split()) or type(e).__name__
    return DistributedBakeError(f"the bake of {what} failed: {type(e).__name__}: {msg}")


def _run(client, tasks: list[tuple[Part, Any]], on_submitted=None, fn=None):
    """(part, result) of every task as it completes, ``fn(task)`` (default
    :func:`bake_group`): on the cluster (each result released once read), or
    here one after another."""
    fn = bake_group if fn is None else fn
    if client is None:
        for part, task in tasks:
            try:
                yield part, fn(task)
            except Exception as e:
                raise _failed(part, e) from None
        return
    from distributed import as_completed

    token = f"{os.getpid()}-{time.time_ns()}"
    import warnings

    with warnings.catch_warnings():  # "sending a large graph": the tasks carry their trees (a few MB each)
        warnings.filterwarnings("ignore", message="Sending large graph", category=UserWarning)
        futures = {client.submit(fn, task, key=f"treesway-bake-{token}-{i}", pure=False): part
                   for i, (part, task) in enumerate(tasks)}
    if on_submitted is not None:
        on_submitted(list(futures))
    try:
        for fut in as_completed(list(futures), loop=client.loop):
            part = futures[fut]
            try:
                result = fut.result()
            except Exception as e:  # the task's own exception, or the cluster's (KilledWorker, ...)
                raise _failed(part, e) from None
            fut.release()
            yield part, result
    finally:
        for fut in futures:
            fut.release()
