"""A cluster bake of a scene spec whose client never holds the forest
(``treesway export --scene FILE.toml`` or ``--forest N`` with ``-o NAME/``,
or with ``--workers``/``--scheduler`` and ``-o NAME.usda``; see
``docs/distributed.md``).

A :class:`SpecScene` stands in for a :class:`~treesway.scene.Scene` where a
bake's tasks write their own output (:func:`treesway.export.shards.write_folder`,
:func:`~treesway.export.shards.write_usd_layers`): it grows the scene's trees
one distinct tree at a time, keeps a few numbers of each (a
:class:`ForestSummary`: counts, placement, crown disc, height, sub-step) and
lets the tree go. Its tasks carry a *recipe* (:class:`TreeRecipe`: the
trees' specs and where their rows sit in the whole forest) instead of
arrays; a worker grows the task's trees itself (:func:`sub_model`: array for
array the sub-model :func:`~treesway.export.distributed.take_trees` slices
from the whole forest) and draws its rows of the whole scene's noise
(:meth:`treesway.noise.NoiseBank.rows_of`), so its files are byte for byte
those of the model path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from treesway.model import Materials, TreeModel, forest
from treesway.validate import ParameterError

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]


class NotSummarized(Exception):
    """A scene whose trees a summary cannot stand for (a tree file of several
    trees, a reduced skeleton): it is built whole."""


@dataclass
class ForestSummary:
    """What the client of a spec bake keeps of each tree of the forest (a few
    hundred bytes a tree): the names a :class:`~treesway.model.TreeModel`
    has for them (``tree_*_start``, ``tree_position``, ``tree_yaw``,
    ``tree_name``, ``tree_key``, ``name``, ``n_*``, :meth:`tree_placement`),
    each tree's roots, the parts of its crown disc
    (:func:`treesway.export.distributed.crown_extent`), its height (m,
    :func:`treesway.scene.scene.tree_tops`), its longest sub-step (s) and its
    stiffest branch; the first tree's materials and whether any tree has
    stiffness factors (the forest then has them for every branch)."""

    name: str
    tree_branch_start: NDArray[np.int32]
    tree_leaf_start: NDArray[np.int32]
    tree_plane_start: NDArray[np.int32]
    tree_position: F64
    tree_yaw: F64
    tree_name: tuple[str, ...]
    tree_key: tuple[str, ...]
    tree_roots: I64
    crown_centre: F64
    crown_radius: F64
    crown_span: F64
    tree_top: F64
    tree_h_max: F64
    stiffest: tuple[float, int, float, float]
    """The stiffest branch: (frequency Hz, its index in the forest, length m, radius m)."""
    materials: Materials
    has_factor: bool
    one_tree: bool
    """The scene is one tree as grown (its model unplaced, its own name)."""

    @property
    def n_tree(self) -> int:
        return len(self.tree_name)

    @property
    def n_branch(self) -> int:
        return int(self.tree_branch_start[-1])

    @property
    def n_leaf(self) -> int:
        return int(self.tree_leaf_start[-1])

    @property
    def n_plane(self) -> int:
        return int(self.tree_plane_start[-1])

    tree_placement = TreeModel.tree_placement

    def tree_branches(self, t: int) -> slice:
        return slice(int(self.tree_branch_start[t]), int(self.tree_branch_start[t + 1]))

    def tree_leaves(self, t: int) -> slice:
        return slice(int(self.tree_leaf_start[t]), int(self.tree_leaf_start[t + 1]))


def sum_up(groups: list[tuple[list[int], list]], one: bool, dynamics) -> dict[str, Any]:
    """Each tree of ``groups`` summed up (runs here or on a worker): per
    group the global indices of the copies of one distinct tree and their
    specs; that tree grown once, each copy placed as
    :func:`~treesway.scene.file.build_forest` places it (``one``: the scene
    is that tree as grown) and let go. Returns the trees' rows of a
    :class:`ForestSummary` (``index`` their indices), whether any has
    stiffness factors, tree 0's materials and, with ``one``, its name.
    :class:`NotSummarized` for a tree file of several trees or a reduced one."""
    from treesway.dynamics.integrator import tree_max_substep
    from treesway.export.distributed import crown_extent
    from treesway.scene.file import placements, tree_model
    from treesway.scene.scene import tree_tops

    n = sum(len(idx) for idx, _ in groups)
    out: dict[str, Any] = {
        "index": np.zeros(n, np.int64), "counts": np.zeros((n, 3), np.int64), "pos": np.zeros((n, 3)),
        "yaw": np.zeros(n), "roots": np.zeros(n, np.int64), "centre": np.zeros((n, 2)), "radius": np.zeros(n),
        "span": np.zeros(n), "top": np.zeros(n), "h_max": np.zeros(n), "stiff": np.full(n, -np.inf),
        "stiff_at": [(0, 0.0, 0.0)] * n, "names": [""] * n, "keys": [""] * n, "has_factor": False,
        "materials": None, "name": None}
    fix_roots = bool(dynamics.fix_roots)
    row = 0
    for idx, specs in groups:
        m = tree_model(specs[0])
        if m.n_tree != 1 or m.lump is not None:
            raise NotSummarized(f"tree {idx[0]} is {m.n_tree} trees" if m.n_tree != 1 else "a reduced tree")
        out["has_factor"] = out["has_factor"] or m.branch_stiffness_factor is not None
        if idx[0] == 0:
            out["materials"] = m.materials
        offsets, yaw = placements(specs)
        for c, k in enumerate(idx):
            p = m if one else forest([m], offsets[c:c + 1], yaw=yaw[c:c + 1])
            if one:
                out["name"] = m.name
            out["index"][row] = k
            out["counts"][row] = (p.n_branch, p.n_leaf, p.n_plane)
            out["pos"][row], out["yaw"][row] = p.tree_position[0], p.tree_yaw[0]
            out["names"][row], out["keys"][row] = p.tree_name[0], p.tree_key[0]
            out["roots"][row] = int((p.branch_parent < 0).sum())
            ce, r, sp = crown_extent(p)
            out["centre"][row], out["radius"][row], out["span"][row] = ce[0], r[0], sp[0]
            out["top"][row] = tree_tops(p)[0]
            out["h_max"][row] = tree_max_substep(p, dynamics)[0]
            f = np.asarray(p.branch_frequency_hz, np.float64)
            if fix_roots:
                f = np.where(p.branch_parent >= 0, f, 0.0)
            if f.size:
                i = int(np.argmax(f))
                out["stiff"][row] = f[i]
                out["stiff_at"][row] = (i, float(p.branch_length[i]), float(p.branch_radius[i]))
            del p
            row += 1
        del m
    return out


def summarize(spec, dynamics, progress: bool = False, client=None) -> tuple[ForestSummary, list]:
    """The :class:`ForestSummary` of every tree of ``spec`` (a
    :class:`~treesway.scene.file.SceneSpec`) under ``dynamics`` (validated
    :class:`~treesway.dynamics.DynamicsParams`: the sub-step rule), and the
    trees' specs: each distinct tree grown once, placed tree by tree as
    :func:`~treesway.scene.file.build_forest` places it, and let go
    (:func:`sum_up`) -- here, or with ``client`` (a Dask client) on its
    workers, four tasks a worker, so that no tree is grown here.
    :class:`NotSummarized` for a tree file of several trees or a reduced one."""
    from treesway.export.distributed import default_tasks
    from treesway.progress import bar
    from treesway.scene.file import all_trees, individual_key, is_one_tree

    trees = all_trees(spec)
    n = len(trees)
    one = is_one_tree(trees)
    by_key: dict[tuple, list[int]] = {}
    for k, t in enumerate(trees):
        by_key.setdefault(individual_key(t), []).append(k)
    groups = [(idx, [trees[k] for k in idx]) for idx in by_key.values()]
    if client is None:
        chunks = [[g] for g in groups]
    else:
        n_chunks = max(1, min(len(groups), default_tasks(client)))
        chunks = [groups[c::n_chunks] for c in range(n_chunks)]
    b = bar(total=n, desc="summing up trees", unit="tree", enabled=progress and n >= 2)
    parts = []
    try:
        if client is None:
            for chunk in chunks:
                parts.append(sum_up(chunk, one, dynamics))
                b.update(len(parts[-1]["index"]))
        else:
            from distributed import as_completed

            futures = [client.submit(sum_up, chunk, one, dynamics, pure=False) for chunk in chunks]
            try:
                for fut in as_completed(futures, loop=client.loop):
                    parts.append(fut.result())
                    fut.release()
                    b.update(len(parts[-1]["index"]))
            finally:
                for fut in futures:
                    fut.release()
    finally:
        b.close()

    counts = np.zeros((n, 3), np.int64)
    arrays = {k: np.zeros((n,) + parts[0][k].shape[1:], parts[0][k].dtype)
              for k in ("pos", "yaw", "roots", "centre", "radius", "span", "top", "h_max", "stiff")}
    names: list[str] = [""] * n
    keys: list[str] = [""] * n
    stiff_at: list[tuple[int, float, float]] = [(0, 0.0, 0.0)] * n
    materials, has_factor, name = None, False, spec.name
    for part in parts:
        idx = part["index"]
        counts[idx] = part["counts"]
        for field, a in arrays.items():
            a[idx] = part[field]
        for c, k in enumerate(idx.tolist()):
            names[k], keys[k], stiff_at[k] = part["names"][c], part["keys"][c], part["stiff_at"][c]
        has_factor = has_factor or part["has_factor"]
        materials = part["materials"] if part["materials"] is not None else materials
        if part["name"] is not None and not spec.named:  # one tree: its own name, unless the file gave one
            name = part["name"]
    assert materials is not None

    def starts(c: I64) -> NDArray[np.int32]:
        return np.concatenate([[0], np.cumsum(c)]).astype(np.int32)

    bs = starts(counts[:, 0])
    stiff = arrays["stiff"]
    j = int(np.argmax(stiff)) if n else 0
    i, length, rad = stiff_at[j]
    summary = ForestSummary(
        name=name, tree_branch_start=bs, tree_leaf_start=starts(counts[:, 1]),
        tree_plane_start=starts(counts[:, 2]), tree_position=arrays["pos"], tree_yaw=arrays["yaw"],
        tree_name=tuple(names), tree_key=tuple(keys), tree_roots=arrays["roots"], crown_centre=arrays["centre"],
        crown_radius=arrays["radius"], crown_span=arrays["span"], tree_top=arrays["top"],
        tree_h_max=arrays["h_max"], stiffest=(float(stiff[j]), int(bs[j]) + i, length, rad),
        materials=materials, has_factor=has_factor, one_tree=one)
    return summary, trees


class _Wind:
    """What a bake reads of a scene's wind: its parameters (``params``, the
    canopy height filled in, as :class:`~treesway.wind.WindField` holds them)
    and the scene's seed (``seed_offset``), without the field."""

    def __init__(self, params, seed_offset: int):
        self.params = params
        self.seed_offset = seed_offset


class _Sim:
    """What an export's plan and cost estimate read of a scene's simulator:
    the dynamics (``params``, ``method``), the forest (``model``, a
    :class:`ForestSummary`), the longest sub-step ``dt_max`` (s) and
    :meth:`branch_substeps`."""

    def __init__(self, model: ForestSummary, params):
        self.model = model
        self.params = params
        h = model.tree_h_max
        self.dt_max = float(h.min()) if h.size else math.inf

    @property
    def method(self) -> str:
        return self.params.method

    def branch_substeps(self, dt: float) -> int:
        """Each tree's sub-steps of a frame ``dt`` s times its branches, summed (as the simulator's)."""
        if self.params.method != "aero":
            return self.model.n_branch
        from treesway.dynamics.integrator import tree_substeps

        n_sub, _ = tree_substeps(self.model.tree_h_max, dt)
        return int(np.dot(n_sub.astype(np.int64), np.diff(self.model.tree_branch_start.astype(np.int64))))

    def stiffest_line(self) -> str:
        """Which branch sets the shortest sub-step (the cost estimate's refusal says it)."""
        if self.params.method != "aero":
            return "spring method: one step per frame"
        f, i, length, radius = self.model.stiffest
        return (f"the shortest sub-step is {self.dt_max:.3g} s, set by branch {i} ({length:.3g} m long, "
                f"{radius:.3g} m radius, {f:.3g} Hz)")


class _Leaves:
    """What a bake reads of a scene's leaves: ``params`` and ``tilt`` (rad)."""

    def __init__(self, params):
        self.params = params
        self.tilt = math.radians(params.tilt_deg)


class SpecScene:
    """A scene made from a scene spec that is never built whole: what the
    sharded exports (:func:`treesway.export.shards.write_folder`,
    :func:`~treesway.export.shards.write_usd_layers`, ``save`` to ``NAME/``
    or, on a cluster, to ``.usda``/``.usdc``) read of a
    :class:`~treesway.scene.Scene` -- ``model`` (a :class:`ForestSummary`),
    ``wind.params``, ``sim.params``, ``leaves.params``, ``seed``, ``time`` --
    with tasks that carry the trees' recipe (:func:`recipe_task`). Its
    client's memory is a few hundred bytes a tree and one tree while it is
    summed up. :meth:`scene` builds the Scene itself (every other export).

    Args:
        spec: the :class:`~treesway.scene.file.SceneSpec` (a scene file's, or
            :func:`~treesway.scene.file.forest_spec`'s).
        wind: the wind (a :class:`~treesway.wind.WindParams`). Default the
            spec's (:meth:`~treesway.scene.file.SceneSpec.wind_params`).
        dynamics: a :class:`~treesway.dynamics.DynamicsParams`. Default the
            spec's ``[dynamics]``.
        leaves: a :class:`~treesway.leaves.LeafParams`. Default ``LeafParams()``.
        seed: the scene's seed (>= 0). Default the spec's.
        progress: a progress bar while the trees are summed up. Default False.
        client: a Dask client whose workers sum the trees up (:func:`summarize`),
            so that the client grows none: its memory is then the summary
            alone. Default None: summed up here, one distinct tree at a time.

    Raises:
        NotSummarized: a tree file of several trees (build the Scene).
    """

    def __init__(self, spec, wind=None, dynamics=None, leaves=None, seed: int | None = None,
                 progress: bool = False, client=None):
        from treesway import validate
        from treesway.leaves import LeafParams
        from treesway.scene.scene import _dynamics, _leaves_arg, _wind_arg, canopy_of

        self.spec = spec
        self.seed = validate.integer("seed", spec.seed if seed is None else seed, min=0, max=validate.MAX_SEED)
        wp = _wind_arg(wind) or spec.wind_params()
        _leaves_arg(leaves)
        if dynamics is None:
            dynamics = _dynamics(spec.dynamics.get("method", "aero"), spec.dynamics_fields())
        params = dynamics.validated()
        self.model, self.trees = summarize(spec, params, progress=progress, client=client)
        if wp.canopy_height_m is None:
            wp = replace(wp, canopy_height_m=canopy_of(self.model.tree_top))
        self._wind_params = wp
        self.wind = _Wind(wp.validated(), self.seed)
        self.sim = _Sim(self.model, params)
        self.leaves = _Leaves((leaves or LeafParams()).validated())
        self.time = 0.0
        self.camera = spec.camera

    def recipe_of(self, trees) -> TreeRecipe:
        """The :class:`TreeRecipe` of the trees ``trees`` (sorted), which a task carries."""
        return recipe_of(self, trees)

    @classmethod
    def from_file(cls, path, *, method: str | None = None, wind=None, seed: int | None = None, leaves=None,
                  progress: bool = False, client=None) -> SpecScene:
        """The scene file ``path`` (``.toml``) as :meth:`treesway.scene.Scene.from_file`
        reads it (its arguments as there), never built whole."""
        from pathlib import Path

        from treesway.scene.file import load_scene
        from treesway.scene.scene import _dynamics

        p = Path(path).expanduser()
        if p.suffix.lower() != ".toml":
            raise ParameterError(f"path: got {str(path)!r}, expected a scene file (.toml)")
        spec = load_scene(p, name="path")
        dyn = _dynamics(method or spec.dynamics.get("method", "aero"), spec.dynamics_fields())
        return cls(spec, wind, dyn, leaves, seed, progress=progress, client=client)

    def scene(self, progress: bool = False):
        """The :class:`~treesway.scene.Scene` itself (the whole forest built):
        the same model, wind, dynamics, leaves and seed."""
        from treesway.scene import Scene
        from treesway.scene.file import build_forest

        wp = self._wind_params
        scene = Scene(build_forest(self.spec, progress=progress), wp, self.sim.params, self.leaves.params,
                      seed=self.seed)
        scene.camera = self.camera
        return scene


@dataclass(frozen=True)
class TreeRecipe:
    """How a worker grows a task's trees and finds their rows in the whole
    forest: the trees' specs and indices (sorted), the forest's name,
    materials and stiffness-factor rule (:class:`ForestSummary`), and each
    tree's first branch and leaf in the forest and its counts, with the
    forest's totals."""

    trees: tuple
    index: tuple[int, ...]
    name: str
    materials: Materials
    has_factor: bool
    one_tree: bool
    branch_start: tuple[int, ...]
    branch_count: tuple[int, ...]
    leaf_start: tuple[int, ...]
    leaf_count: tuple[int, ...]
    n_branch: int
    n_leaf: int

    def branches(self) -> I64:
        """The task's branch rows in the whole forest."""
        return _rows(self.branch_start, self.branch_count)

    def leaves(self) -> I64:
        """The task's leaf rows in the whole forest."""
        return _rows(self.leaf_start, self.leaf_count)

    def sub_model(self) -> TreeModel:
        """:func:`sub_model` of this recipe."""
        return sub_model(self)

    def rows(self, scene) -> dict[str, tuple[NDArray, NDArray]]:
        """:func:`recipe_rows` of this recipe in ``scene``, the sub-scene of its trees."""
        return recipe_rows(scene, self)

    def series_shape(self) -> tuple[int, int, int]:
        """The task's branches, leaves and the leaves of its largest tree."""
        return sum(self.branch_count), sum(self.leaf_count), max(self.leaf_count, default=0)


def _rows(start, count) -> I64:
    parts = [np.arange(s, s + c, dtype=np.int64) for s, c in zip(start, count)]
    return np.concatenate(parts) if parts else np.zeros(0, np.int64)


def recipe_of(scene: SpecScene, trees) -> TreeRecipe:
    """The recipe of the trees ``trees`` (sorted) of ``scene``."""
    m = scene.model
    t = sorted(int(k) for k in trees)
    bs = np.asarray(m.tree_branch_start, np.int64)
    ls = np.asarray(m.tree_leaf_start, np.int64)
    return TreeRecipe(trees=tuple(scene.trees[k] for k in t), index=tuple(t), name=m.name, materials=m.materials,
                      has_factor=m.has_factor, one_tree=m.one_tree,
                      branch_start=tuple(int(bs[k]) for k in t), branch_count=tuple(int(bs[k + 1] - bs[k]) for k in t),
                      leaf_start=tuple(int(ls[k]) for k in t), leaf_count=tuple(int(ls[k + 1] - ls[k]) for k in t),
                      n_branch=m.n_branch, n_leaf=m.n_leaf)


def sub_model(r: TreeRecipe) -> TreeModel:
    """Runs on a worker: the recipe's trees grown and placed as one model,
    array for array :func:`~treesway.export.distributed.take_trees` of the
    whole forest (its name and materials, stiffness factors where it has
    them); ParameterError when a tree grows other than the client's."""
    from treesway.export.distributed import take_trees
    from treesway.scene.file import grown, placements, tree_model

    if r.one_tree:
        sub = take_trees(tree_model(r.trees[0]), [0])[0]
    else:
        offsets, yaw = placements(r.trees)
        sub = forest(grown(r.trees), offsets, yaw=yaw, name=r.name)
        factor = sub.branch_stiffness_factor
        if r.has_factor and factor is None:
            factor = np.ones(sub.n_branch)
        sub = replace(sub, materials=r.materials, branch_stiffness_factor=factor)
    got = np.diff(np.asarray(sub.tree_branch_start, np.int64)).tolist()
    if got != list(r.branch_count) or np.diff(np.asarray(sub.tree_leaf_start, np.int64)).tolist() != list(r.leaf_count):
        raise ParameterError(f"trees {r.index[0]}..{r.index[-1]}: grew {got} branches on the worker, expected "
                             f"{list(r.branch_count)} (a different treesway version, or tree files that differ?)")
    return sub


def recipe_rows(scene, r: TreeRecipe) -> dict[str, tuple[NDArray, NDArray]]:
    """Runs on a worker: the rows of the whole scene's noise banks that
    belong to the recipe's trees, drawn from the worker's sub-scene's banks
    (:meth:`~treesway.noise.NoiseBank.rows_of`; as
    :func:`~treesway.export.distributed.noise_rows` slices them)."""
    from treesway.export.distributed import DistributedBakeError, noise_banks

    m = scene.model
    out = {}
    for path, bank in noise_banks(scene).items():
        n = bank.index.shape[0]
        if path.startswith("leaves.") and n == m.n_leaf:
            out[path] = bank.rows_of(r.n_leaf, r.leaves())
        elif n == m.n_branch:
            out[path] = bank.rows_of(r.n_branch, r.branches())
        else:
            raise DistributedBakeError(f"noise bank {path!r} has {n} rows, neither the model's leaves nor its "
                                       "branches: cannot split the scene")
    return out


def is_spec_scene(scene: Any) -> bool:
    return isinstance(scene, SpecScene)


def leaf_scales_of(model: TreeModel, r: TreeRecipe) -> dict[str, list[float]]:
    """Runs on a worker: the brightest leaf albedo of each look among the
    recipe's trees (``model``: grown from it), their leaves coloured as in
    the whole forest (its draws of :data:`treesway.geometry.TINT_DRAWS`
    replayed); the client's largest over the tasks is the forest's
    (:func:`treesway.export.mesh.leaf_scales`), which its textures take."""
    from treesway.geometry import TINT_DRAWS, tint_rng
    from treesway.noise import replay_rows

    from .mesh import leaf_albedo, leaf_scales

    if model.n_leaf == 0:
        return {}
    rng = tint_rng(0)
    rows = {"leaf": r.leaves(), "branch": r.branches()}
    total = {"leaf": r.n_leaf, "branch": r.n_branch}
    draws = tuple(replay_rows(lambda k, mu=mu, sd=sd: rng.normal(mu, sd, k), total[per], rows[per],
                              np.empty(rows[per].size)) for mu, sd, per in TINT_DRAWS)
    albedo = leaf_albedo(model, draws=(draws[0], draws[1], draws[2]))
    return {k: [float(x) for x in v] for k, v in leaf_scales(model, albedo).items()}


def merge_scales(parts) -> dict[str, F64]:
    """The largest of the tasks' :func:`leaf_scales_of`, by look (3,)."""
    out: dict[str, F64] = {}
    for part in parts:
        for k, v in part.items():
            out[k] = np.maximum(out[k], np.asarray(v, np.float64)) if k in out else np.asarray(v, np.float64)
    return out
