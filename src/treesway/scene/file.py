"""Scene files: many trees of several species, their wind and dynamics, in TOML.

The format (``docs/scene-format.md`` has every key, unit and default)::

    seed = 0                    # wind and noise seed (the --seed flag)
    [wind]                      # the names of WindParams; `name` picks a named wind first
    name = "fresh breeze"       # optional: a Beaufort wind (see treesway.wind.NAMED_WINDS)
    speed = 6.0                 # m/s
    direction_deg = 0           # degrees, 0 = +X, 90 = +Z (toward)
    turbulence = 2.0            # m/s, largest value per component
    beta = 1.667
    model = "atmospheric"       # default; "paper": Eqs. 20-21 (the keys above it are the paper's)
    canopy_height_m = 12        # optional: default the trees' mean height
    [dynamics]
    method = "aero"             # or "spring"
    model = "full"              # default for aero (whole-tree dynamics); "paper": the paper's model
    sway_trunk = true           # default: the model's own (full sways, paper holds the trunk)
    collisions = true           # branch-branch contact
    [[tree]]                    # any number of single trees
    preset = "conifer"          # or file = "my-tree.json" (relative to the scene file)
    tree_seed = 3
    position = [0.0, 0.0, 0.0]  # m, Y up
    yaw_deg = 30
    scale = 1.0
    params = { height_m = 12 }  # optional generator overrides (presets only)
    [forest]                    # optional: trees scattered by the generator
    count = 50
    species = { conifer = 0.6, broadleaf = 0.4 }
    area = [80.0, 80.0]         # m, centred on `centre`
    min_spacing = 6.0           # m, Poisson-disc
    seed = 1
    [camera]
    preset = "overview"

:func:`load_scene` reads and checks a file into a :class:`SceneSpec` (every
error is one :class:`ParameterError` line naming the file and the key);
:func:`build_forest` turns it into one :class:`TreeModel` in the forest layout.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from collections import Counter
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from treesway import seeds, validate
from treesway.model import TreeModel, forest
from treesway.validate import ParameterError
from treesway.wind import WindParams, named_wind, with_given

MAX_TREES = 10_000
"""Most trees a scene may hold (single trees and forest together)."""

MAX_SCALE = 10.0
"""Largest ``scale`` of a tree (and smallest: 1 / MAX_SCALE)."""

MAX_EXTENT_M = 100_000.0
"""Largest coordinate of a tree position or forest area, m."""

DEFAULT_MIN_SPACING_M = 6.0
"""Poisson-disc spacing of a forest when none is given, m."""

DEFAULT_SCALE_RANGE = (0.85, 1.15)
"""Range of the random size factor of forest trees (uniform)."""

WIND_KEYS = ("name", "speed", "direction_deg", "turbulence", "beta", "gust", "gust_direction_deg",
             "texture_size", "spatial_scale_m", "model", "canopy_height_m", "reference_height_m", "intensity")
DYNAMICS_KEYS = ("method", "model", "sway_trunk", "collisions")
TREE_KEYS = ("preset", "file", "tree_seed", "position", "yaw_deg", "scale", "params", "lod")
FOREST_KEYS = ("count", "species", "area", "centre", "min_spacing", "seed", "scale_range", "lod")
CAMERA_KEYS = ("preset",)
TOP_KEYS = ("seed", "name", "wind", "dynamics", "tree", "forest", "camera")


@dataclass(frozen=True)
class TreeSpec:
    """One tree of a scene.

    Attributes:
        preset: a preset or species name (``treesway.PRESETS``), or None with ``file``.
        file: a tree file (``docs/tree-format.md``), or None with ``preset``.
        tree_seed: which individual of the preset. Default 0.
        position: where it stands, (x, y, z) m. Default the origin.
        yaw_deg: turn about +Y, degrees. Default 0.
        scale: size factor (generated trees are grown at this size, so their
            physics follows the size; tree files are scaled geometrically).
            Default 1.
        params: generator overrides (``TreeParams`` names), presets only.
        lod: True: step its reduced skeleton (motion level of detail,
            :mod:`treesway.trees.lod`) in ``simulate``, ``render`` and
            ``view``; False: step it in full, also where ``render`` and
            ``view`` reduce the trees far from the camera; None (the key
            not given, the default): in full, reduced when far.
        where: how an error in its ``file`` names it (``scene file s.toml:
            tree[2].file: ``); not part of what the tree is (not compared).
    """

    preset: str | None = "paper"
    file: Path | None = None
    tree_seed: int = 0
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_deg: float = 0.0
    scale: float = 1.0
    params: tuple[tuple[str, Any], ...] = ()
    lod: bool | None = None
    where: str = field(default="", compare=False)


@dataclass(frozen=True)
class ForestSpec:
    """Trees scattered by Poisson-disc sampling.

    Attributes:
        count: number of trees, 1..MAX_TREES.
        species: preset name -> weight (>= 0, not all 0); counts follow the
            weights exactly (largest remainder), in a shuffled order.
        area: (width_x, depth_z) of the rectangle, m.
        centre: (x, z) of its centre, m. Default the origin.
        min_spacing: least distance between two trunks, m. Default 6.
        seed: seed of positions, species order, tree seeds, yaw and sizes.
        scale_range: (lo, hi) of the uniform random size factor. Default 0.85-1.15.
        lod: its trees' mark (as ``TreeSpec.lod``: True, False or None). Default None.
    """

    count: int
    species: tuple[tuple[str, float], ...]
    area: tuple[float, float]
    centre: tuple[float, float] = (0.0, 0.0)
    min_spacing: float = DEFAULT_MIN_SPACING_M
    seed: int = 0
    scale_range: tuple[float, float] = DEFAULT_SCALE_RANGE
    lod: bool | None = None


@dataclass(frozen=True)
class SceneSpec:
    """A checked scene file (see the module docstring)."""

    path: Path | None = None
    name: str = "scene"
    seed: int = 0
    wind: dict[str, Any] = field(default_factory=dict)
    dynamics: dict[str, Any] = field(default_factory=dict)
    trees: tuple[TreeSpec, ...] = ()
    forest: ForestSpec | None = None
    camera: str | None = None
    named: bool = False  # the file gave ``name`` (else the file's stem)

    def lod_marks(self) -> tuple[bool, ...]:
        """Each tree's ``lod`` mark, in the model's order (single trees, then the forest's)."""
        return tuple(bool(t.lod) for t in all_trees(self))

    def full_marks(self) -> tuple[bool, ...]:
        """Each tree marked ``lod = false``, in the model's order: stepped in
        full even where ``render`` and ``view`` reduce the far trees."""
        return tuple(t.lod is False for t in all_trees(self))

    @property
    def n_trees(self) -> int:
        return len(self.trees) + (self.forest.count if self.forest else 0)

    def dynamics_fields(self) -> dict[str, Any]:
        """The ``[dynamics]`` table as :class:`~treesway.dynamics.DynamicsParams`
        fields other than ``method``: ``model`` and ``fix_roots`` None where the
        file leaves them to the method's and the model's own choice."""
        d = self.dynamics
        return {"model": d.get("model"),
                "fix_roots": None if "sway_trunk" not in d else not d["sway_trunk"],
                "collisions": d.get("collisions", True)}

    def wind_params(self, base: WindParams | None = None, model: str | None = None) -> WindParams:
        """The scene's wind: a named wind (if ``name``) or ``base``, with the
        file's explicit keys on top. ``model``: the wind model to use instead
        of the file's (a command line's ``--wind-model``): the file's keys
        are checked against it."""
        w = dict(self.wind)
        w.setdefault("model", "atmospheric")  # a scene file's wind is the atmospheric one unless it says
        if model is not None:
            w["model"] = model
        name = w.pop("name", None)
        start = named_wind(name) if name is not None else (base or WindParams())
        try:
            return with_given(replace(start, **w).validated(), {k: k for k in w}).validated()
        except ParameterError as e:
            raise ParameterError(f"{_where(self.path)}[wind] {e}") from None


# ---------------------------------------------------------------------------
# reading and checking
# ---------------------------------------------------------------------------


def _where(path: Path | None) -> str:
    return f"scene file {path}: " if path is not None else "scene: "


class _Checker:
    """Type and range checks that name the file and the key."""

    def __init__(self, path: Path | None):
        self.path = path

    def fail(self, key: str, msg: str) -> ParameterError:
        return ParameterError(f"{_where(self.path)}{key}: {msg}")

    def table(self, key: str, value: Any, allowed: tuple[str, ...]) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(key, f"expected a table, got {_kind(value)}")
        unknown = [k for k in value if k not in allowed]
        if unknown:
            raise self.fail(f"{key}.{unknown[0]}" if key else unknown[0],
                            f"unknown key{validate.close_hint(unknown[0], allowed)}, expected one of "
                            f"{', '.join(allowed)}")
        return value

    def number(self, key: str, value: Any, **bounds: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(key, f"expected a number, got {_kind(value)}")
        try:
            return validate.number(key, value, **bounds)
        except ParameterError as e:
            raise self.fail(key, str(e).split(": ", 1)[1]) from None

    def integer(self, key: str, value: Any, **bounds: Any) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"expected an integer, got {_kind(value)}")
        try:
            return validate.integer(key, value, **bounds)
        except ParameterError as e:
            raise self.fail(key, str(e).split(": ", 1)[1]) from None

    def string(self, key: str, value: Any) -> str:
        if not isinstance(value, str):
            raise self.fail(key, f"expected a string, got {_kind(value)}")
        return value

    def boolean(self, key: str, value: Any) -> bool:
        if not isinstance(value, bool):
            raise self.fail(key, f"expected true or false, got {_kind(value)}")
        return value

    def vector(self, key: str, value: Any, n: int, **bounds: Any) -> tuple[float, ...]:
        if not isinstance(value, list) or len(value) != n:
            raise self.fail(key, f"expected a list of {n} numbers, got {_kind(value)}")
        return tuple(self.number(f"{key}[{i}]", v, **bounds) for i, v in enumerate(value))


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return f"{str(value).lower()} (a boolean)"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if isinstance(value, str):
        return f"{value!r} (a string)"
    return repr(value)


def load_scene(path: str | os.PathLike, name: str = "path") -> SceneSpec:
    """Read and check a scene file; any problem is one ParameterError line
    (a missing or unreadable file names the argument as ``name``; the
    command line passes ``--scene``)."""
    p = Path(path).expanduser()
    if not p.exists():
        raise ParameterError(f"{name}: {str(path)!r} does not exist")
    if not p.is_file():
        raise ParameterError(f"{name}: {str(path)!r} is not a regular file (expected a .toml scene file)")
    if p.stat().st_size > 16 * 1024 * 1024:
        raise ParameterError(f"{name}: {str(path)!r} is larger than 16 MB; a scene file is a short TOML text")
    try:
        with open(p, "rb") as f:
            data = f.read()
        # a byte-order mark (Windows Notepad writes one) is no TOML: read past it, as the text it marks
        raw = tomllib.loads(data.decode("utf-8-sig"))
    except tomllib.TOMLDecodeError as e:
        raise ParameterError(f"scene file {p}: not valid TOML ({e})") from None
    except RecursionError:  # tomllib parses nested arrays and tables recursively
        raise ParameterError(f"scene file {p}: nested too deeply (arrays or tables thousands of levels deep; "
                             "a scene file is a few tables)") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ParameterError(f"scene file {p}: cannot be read ({getattr(e, 'strerror', None) or e})") from None
    return parse_scene(raw, p)


def parse_scene(raw: dict[str, Any], path: Path | None = None) -> SceneSpec:
    """Check a scene given as a dict (the parsed TOML); see :func:`load_scene`."""
    from treesway.dynamics import METHODS, MODELS
    from treesway.trees.presets import PRESETS

    c = _Checker(path)
    c.table("", raw, TOP_KEYS)
    seed = c.integer("seed", raw.get("seed", 0), min=0, max=validate.MAX_SEED)
    name = c.string("name", raw.get("name", path.stem if path is not None else "scene"))

    wind: dict[str, Any] = {}
    w = c.table("wind", raw.get("wind", {}), WIND_KEYS)
    for k, v in w.items():
        key = f"wind.{k}"
        if k == "model":
            wind[k] = c.string(key, v)
        elif k == "name":
            wind[k] = c.string(key, v)
            try:
                named_wind(wind[k])
            except ParameterError as e:
                raise c.fail(key, str(e).split(": ", 1)[1]) from None
        elif k == "texture_size":
            wind[k] = c.integer(key, v, min=8, max=4096)
        else:
            wind[k] = c.number(key, v)
    for k, v in wind.items():  # ranges, in WindParams' own words
        if k != "name":
            try:
                replace(WindParams(), **{k: v}).validated()
            except ParameterError as e:
                raise c.fail(f"wind.{k}", str(e).split(": ", 1)[1]) from None

    dyn: dict[str, Any] = {}
    d = c.table("dynamics", raw.get("dynamics", {}), DYNAMICS_KEYS)
    if "method" in d:
        m = c.string("dynamics.method", d["method"])
        if m not in METHODS:
            raise c.fail("dynamics.method", f"got {m!r}{validate.close_hint(m, METHODS)}, expected one of "
                                               f"{', '.join(METHODS)}")
        dyn["method"] = m
    if "model" in d:
        m = c.string("dynamics.model", d["model"])
        if m not in MODELS:
            raise c.fail("dynamics.model", f"got {m!r}{validate.close_hint(m, MODELS)}, expected one of "
                                              f"{', '.join(MODELS)}")
        dyn["model"] = m
    if "sway_trunk" in d:
        dyn["sway_trunk"] = c.boolean("dynamics.sway_trunk", d["sway_trunk"])
    if "collisions" in d:
        dyn["collisions"] = c.boolean("dynamics.collisions", d["collisions"])

    trees_raw = raw.get("tree", [])
    if isinstance(trees_raw, dict):
        trees_raw = [trees_raw]
    if not isinstance(trees_raw, list):
        raise c.fail("tree", f"expected [[tree]] tables, got {_kind(trees_raw)}")
    trees = []
    for i, t in enumerate(trees_raw):
        key = f"tree[{i}]"
        t = c.table(key, t, TREE_KEYS)
        if ("preset" in t) == ("file" in t):
            raise c.fail(key, "expected exactly one of preset = \"NAME\" or file = \"PATH\"")
        preset = None
        file = None
        if "preset" in t:
            preset = c.string(f"{key}.preset", t["preset"])
            if preset not in PRESETS:
                raise c.fail(f"{key}.preset", f"got {preset!r}{validate.close_hint(preset, PRESETS)}, expected one "
                                             f"of {', '.join(PRESETS)}")
        else:
            file = Path(c.string(f"{key}.file", t["file"])).expanduser()
            if not file.is_absolute() and path is not None:
                file = path.parent / file
            if file.is_dir():
                raise c.fail(f"{key}.file", f"{str(file)!r} is a folder, expected a tree file (.json or .npz)")
            if not file.is_file():
                raise c.fail(f"{key}.file", f"tree file {str(file)!r} does not exist")
            if file.suffix.lower() not in (".json", ".npz"):
                raise c.fail(f"{key}.file", f"got {str(file)!r}, expected a tree file ending in .json or .npz "
                                            "(docs/tree-format.md; a scene file is not a tree)")
        params: tuple[tuple[str, Any], ...] = ()
        if "params" in t:
            if file is not None:
                raise c.fail(f"{key}.params", "generator overrides apply to presets, not to tree files")
            params = tuple(sorted(_tree_params(c, f"{key}.params", t["params"]).items()))
        if "tree_seed" in t and file is not None:
            raise c.fail(f"{key}.tree_seed", "picks an individual of a preset; a tree file is one tree (leave it "
                                             "out, or grow the preset)")
        trees.append(TreeSpec(
            preset=preset, file=file,
            tree_seed=c.integer(f"{key}.tree_seed", t.get("tree_seed", 0), min=0, max=validate.MAX_SEED),
            position=c.vector(f"{key}.position", t.get("position", [0.0, 0.0, 0.0]), 3,  # type: ignore[arg-type]
                              min=-MAX_EXTENT_M, max=MAX_EXTENT_M),
            yaw_deg=c.number(f"{key}.yaw_deg", t.get("yaw_deg", 0.0), min=-3600.0, max=3600.0),
            scale=c.number(f"{key}.scale", t.get("scale", 1.0), min=1.0 / MAX_SCALE, max=MAX_SCALE),
            params=params, lod=None if "lod" not in t else c.boolean(f"{key}.lod", t["lod"]),
            where=f"{_where(path)}{key}.file: " if file is not None else ""))

    forest_spec = None
    if "forest" in raw:
        forest_spec = _forest(c, raw["forest"], PRESETS)
    spec = SceneSpec(path=path, name=name, named="name" in raw, seed=seed, wind=wind, dynamics=dyn, trees=tuple(trees),
                     forest=forest_spec)
    if "camera" in raw:
        cam = c.table("camera", raw["camera"], CAMERA_KEYS)
        if "preset" in cam:
            from treesway.scene.cameras import check_camera

            preset = c.string("camera.preset", cam["preset"])
            try:
                check_camera(preset)
            except ParameterError as e:
                raise c.fail("camera.preset", str(e).split(": ", 1)[1]) from None
            spec = replace(spec, camera=preset)
    if spec.n_trees == 0:
        raise c.fail("tree", "the scene has no trees (expected [[tree]] tables or a [forest] table)")
    if spec.n_trees > MAX_TREES:
        raise c.fail("forest.count" if forest_spec else "tree",
                     f"{spec.n_trees} trees in all, expected at most {MAX_TREES}")
    _check_single_trees(c, spec.trees)
    return spec


def _tree_params(c: _Checker, key: str, value: Any) -> dict[str, Any]:
    """A ``[[tree]]``'s ``params``: TreeParams fields and a ``materials``
    table of Materials fields, as ``--tree-params`` takes them (the
    materials as sorted (key, value) pairs, so that a tree's spec stays
    hashable; :func:`overrides_of` gives the mapping back)."""
    from treesway.trees.generate import Materials, TreeParams

    names = tuple(f.name for f in fields(TreeParams))
    tab = c.table(key, value, names)
    out: dict[str, Any] = {}
    defaults = TreeParams()
    for k, v in tab.items():
        d = getattr(defaults, k)
        if k == "materials":
            mats = c.table(f"{key}.materials", v, tuple(f.name for f in fields(Materials)))
            out[k] = tuple(sorted((mk, c.number(f"{key}.materials.{mk}", mv)) for mk, mv in mats.items()))
        elif isinstance(d, bool):
            out[k] = c.boolean(f"{key}.{k}", v)
        elif isinstance(d, int):
            out[k] = c.integer(f"{key}.{k}", v)
        elif isinstance(d, float):
            out[k] = c.number(f"{key}.{k}", v)
        else:
            out[k] = v
    from treesway.trees.presets import apply_overrides

    try:
        apply_overrides(defaults, overrides_of(tuple(out.items())))  # as make_tree will apply them
    except ParameterError as e:
        raise c.fail(key, str(e)) from None
    except TypeError as e:
        raise c.fail(key, f"bad value ({e})") from None
    return out


def overrides_of(params: tuple[tuple[str, Any], ...]) -> dict[str, Any]:
    """A tree spec's ``params`` as the generator's overrides
    (:func:`treesway.trees.presets.apply_overrides`: a mapping, ``materials``
    a mapping too)."""
    out = dict(params)
    if "materials" in out:
        out["materials"] = dict(out["materials"])
    return out


def _forest(c: _Checker, value: Any, presets: tuple[str, ...]) -> ForestSpec:
    f = c.table("forest", value, FOREST_KEYS)
    if "count" not in f:
        raise c.fail("forest.count", "missing (expected the number of trees)")
    count = c.integer("forest.count", f["count"], min=1)
    if count > MAX_TREES:
        raise c.fail("forest.count", f"got {count}, expected at most {MAX_TREES}")
    sp = f.get("species", {"paper": 1.0})
    if isinstance(sp, str):  # one species: species = "conifer"
        if sp not in presets:
            raise c.fail("forest.species", f"got {sp!r}, expected a species (one of {', '.join(presets)}) or a "
                                           "table of NAME = WEIGHT")
        sp = {sp: 1.0}
    sp = c.table("forest.species", sp, presets)
    if not sp:
        raise c.fail("forest.species", "empty, expected at least one NAME = WEIGHT")
    species = tuple((k, c.number(f"forest.species.{k}", v, min=0.0, max=1e9)) for k, v in sp.items())
    if sum(w for _, w in species) <= 0:
        raise c.fail("forest.species", "all weights are 0, expected at least one positive weight")
    spacing = c.number("forest.min_spacing", f.get("min_spacing", DEFAULT_MIN_SPACING_M), min=0.05, max=1000.0)
    if "area" in f:
        area = c.vector("forest.area", f["area"], 2, min=0.0, min_inclusive=False, max=MAX_EXTENT_M)
    else:
        side = default_forest_side(count, spacing)
        area = (side, side)
    lo_hi = c.vector("forest.scale_range", f.get("scale_range", list(DEFAULT_SCALE_RANGE)), 2,
                     min=1.0 / MAX_SCALE, max=MAX_SCALE)
    if lo_hi[0] > lo_hi[1]:
        raise c.fail("forest.scale_range", f"got {list(lo_hi)}, expected [low, high] with low <= high")
    return ForestSpec(
        count=count, species=species, area=(area[0], area[1]),
        centre=tuple(c.vector("forest.centre", f.get("centre", [0.0, 0.0]), 2,  # type: ignore[arg-type]
                              min=-MAX_EXTENT_M, max=MAX_EXTENT_M)),
        min_spacing=spacing, seed=c.integer("forest.seed", f.get("seed", 0), min=0, max=validate.MAX_SEED),
        scale_range=(lo_hi[0], lo_hi[1]), lod=None if "lod" not in f else c.boolean("forest.lod", f["lod"]))


def default_forest_side(count: int, spacing: float) -> float:
    """Side of a square that holds ``count`` trees at ``spacing`` with room to
    spare (random Poisson-disc packing fills about 55 % of the densest packing)."""
    return float(spacing * math.sqrt(count / 0.45))


def _check_single_trees(c: _Checker, trees: tuple[TreeSpec, ...]) -> None:
    """Two single trees may stand close (crowns interleave), but never on the same spot."""
    if len(trees) < 2:
        return
    pos = np.array([t.position for t in trees])[:, [0, 2]]
    order = np.lexsort((pos[:, 1], pos[:, 0]))
    for a, b in zip(order[:-1], order[1:]):
        if np.linalg.norm(pos[a] - pos[b]) < SAME_SPOT_M:
            raise c.fail(f"tree[{max(a, b)}].position",
                         f"stands on the same spot as tree[{min(a, b)}] (closer than {SAME_SPOT_M} m); "
                         "expected distinct positions")
    # a closer check than the sort's neighbours, for small scenes
    if len(trees) <= 2000:
        d = np.linalg.norm(pos[:, None] - pos[None], axis=2) + np.eye(len(trees)) * 1e9
        i, j = np.unravel_index(np.argmin(d), d.shape)
        if d[i, j] < SAME_SPOT_M:
            raise c.fail(f"tree[{max(i, j)}].position",
                         f"stands on the same spot as tree[{min(i, j)}] (closer than {SAME_SPOT_M} m); "
                         "expected distinct positions")


SAME_SPOT_M = 0.05
"""Two trunks closer than this are on the same spot (an error)."""


# ---------------------------------------------------------------------------
# scattering and building
# ---------------------------------------------------------------------------


def poisson_disc(count: int, area: tuple[float, float], spacing: float, rng: np.random.Generator,
                 centre: tuple[float, float] = (0.0, 0.0), max_tries: int = 60,
                 keep_clear: np.ndarray | None = None) -> np.ndarray:
    """``count`` points (x, z) in the rectangle, no two closer than ``spacing``
    and none closer than that to a point of ``keep_clear`` ((k, 2) x, z:
    trees placed by hand), by dart throwing on a background grid;
    ParameterError if they don't fit."""
    w, d = area
    clear = np.zeros((0, 2)) if keep_clear is None else np.asarray(keep_clear, np.float64).reshape(-1, 2)
    clear = clear - np.asarray(centre) + np.array([w / 2.0, d / 2.0])  # in the rectangle's own frame
    cell = spacing / math.sqrt(2.0)
    nx, nz = max(1, math.ceil(w / cell)), max(1, math.ceil(d / cell))
    if nx * nz > 50_000_000:
        raise ParameterError(f"forest: area {w:g} x {d:g} m at min_spacing {spacing:g} m is too fine a grid; "
                             "use a larger spacing or a smaller area")
    grid = -np.ones((nx, nz), np.int64)
    pts = np.empty((count, 2))
    n = 0
    tries = 0
    batch = 256
    while n < count and tries < max_tries * count:
        cand = rng.uniform((0.0, 0.0), (w, d), size=(batch, 2))
        tries += batch
        free = np.ones(batch, bool)
        if clear.shape[0]:  # (a dart too close to a tree placed by hand misses, as one too close to a scattered one)
            free = (((cand[:, None, :] - clear[None, :, :]) ** 2).sum(-1) >= spacing * spacing).all(axis=1)
        for (x, z), open_ in zip(cand, free):
            if not open_:
                continue
            gi, gj = min(int(x / cell), nx - 1), min(int(z / cell), nz - 1)
            ok = True
            for a in range(max(gi - 2, 0), min(gi + 3, nx)):
                for b in range(max(gj - 2, 0), min(gj + 3, nz)):
                    k = grid[a, b]
                    if k >= 0 and (pts[k, 0] - x) ** 2 + (pts[k, 1] - z) ** 2 < spacing * spacing:
                        ok = False
                        break
                if not ok:
                    break
            if ok:
                grid[gi, gj] = n
                pts[n] = (x, z)
                n += 1
                if n == count:
                    break
    if n < count:
        raise ParameterError(f"forest: only {n} of {count} trees fit in {w:g} x {d:g} m at min_spacing {spacing:g} m; "
                             "expected a larger area, a smaller min_spacing or fewer trees")
    return pts - np.array([w / 2.0, d / 2.0]) + np.asarray(centre)


def scatter(f: ForestSpec, keep_clear: Sequence[TreeSpec] = ()) -> list[TreeSpec]:
    """The forest's trees as single-tree specs (deterministic in ``f.seed``),
    ``f.min_spacing`` from each other and from the trees ``keep_clear``
    (the scene's own ``[[tree]]``s)."""
    rng = seeds.rng(f.seed, "forest")
    clear = np.array([(t.position[0], t.position[2]) for t in keep_clear], np.float64).reshape(-1, 2)
    xz = poisson_disc(f.count, f.area, f.min_spacing, rng, f.centre, keep_clear=clear)
    names = [s for s, _ in f.species]
    w = np.array([x for _, x in f.species], np.float64)
    share = w / w.sum() * f.count
    counts = np.floor(share).astype(int)
    rest = f.count - counts.sum()
    counts[np.argsort(-(share - counts), kind="stable")[:rest]] += 1  # largest remainder
    kinds = np.repeat(np.arange(len(names)), counts)
    rng.shuffle(kinds)
    tree_seeds = rng.integers(0, 2**31 - 1, size=f.count)
    yaw = rng.uniform(0.0, 360.0, size=f.count)
    scale = rng.uniform(f.scale_range[0], f.scale_range[1], size=f.count)
    return [TreeSpec(preset=names[k], tree_seed=int(s), position=(float(x), 0.0, float(z)), yaw_deg=float(a),
                     scale=float(sc), lod=f.lod) for k, s, (x, z), a, sc in zip(kinds, tree_seeds, xz, yaw, scale)]


def all_trees(spec: SceneSpec) -> list[TreeSpec]:
    """Single trees first, then the forest's."""
    return list(spec.trees) + (scatter(spec.forest, spec.trees) if spec.forest else [])


def tree_model(t: TreeSpec) -> TreeModel:
    """One tree in its own frame (standing at the origin, no yaw)."""
    if t.file is not None:
        from treesway.trees.treefile import load_tree

        try:
            m = load_tree(t.file)
        except ParameterError as e:  # which scene file and [[tree]] named it
            raise ParameterError(f"{t.where}{e}") from None
        if t.scale != 1.0:
            m = _scaled(m, t.scale)
        return m
    assert t.preset is not None
    from treesway.trees.presets import make_tree

    return make_tree(t.preset, seed=t.tree_seed, scale=t.scale, overrides=overrides_of(t.params))


def _scaled(m: TreeModel, s: float) -> TreeModel:
    """A tree file scaled geometrically by ``s`` (physics rederived from the new size)."""
    from treesway.model import build_model

    return build_model(m.branch_parent, m.branch_base * s, m.branch_frame[:, :, 1], m.branch_length * s,
                       m.branch_radius * s, frames=m.branch_frame, leaf_branch=m.leaf_branch,
                       leaf_offset=m.leaf_offset * s, leaf_rot=m.leaf_rot, leaf_length=m.leaf_length * s,
                       leaf_width=m.leaf_width * s, plane_branch=m.plane_branch, plane_area=m.plane_area * s * s,
                       plane_normal=m.plane_normal, materials=m.materials, name=m.name,
                       stiffness_factor=m.branch_stiffness_factor,
                       tree_key=tuple(f"{k}*{s:.6g}" for k in m.tree_key))


def generated_params(spec: SceneSpec) -> list:
    """The generator parameters (:class:`~treesway.trees.generate.TreeParams`)
    of each distinct tree of the scene that is generated (not read from a
    file), as :func:`build_forest` generates them: once per preset, tree
    seed, size and overrides."""
    from treesway.trees.presets import tree_params

    seen = {(t.preset, t.tree_seed, round(t.scale, 9), t.params): t for t in all_trees(spec)
            if t.file is None and t.preset is not None}
    return [tree_params(t.preset, overrides_of(t.params), t.scale) for t in seen.values() if t.preset is not None]


def build_forest(spec: SceneSpec, progress: bool = False) -> TreeModel:
    """Every tree of the scene as one model in the forest layout. Trees of the
    same preset, tree seed, size and overrides are generated once."""
    from treesway.progress import bar

    trees = all_trees(spec)
    if is_one_tree(trees):
        model = tree_model(trees[0])
        if spec.named:  # the file's own name for its one tree (it was the preset's)
            model = dataclasses.replace(model, name=spec.name)
        return model
    offsets, yaw = placements(trees)
    return forest(grown(trees, bar(trees, desc="growing trees", unit="tree", enabled=progress and len(trees) >= 2)),
                  offsets, yaw=yaw, name=spec.name)


def grown(trees: Sequence[TreeSpec], order: Iterable[TreeSpec] | None = None) -> Iterator[TreeModel]:
    """The model of each of ``trees`` in turn (in ``order``: the same trees,
    e.g. behind a progress bar), each individual (:func:`individual_key`)
    grown once and let go after its last tree: with :func:`forest` taking
    the models one at a time, growing a forest peaks at the forest and its
    largest array."""
    left = Counter(individual_key(t) for t in trees)  # the trees still to place of each individual
    cache: dict[tuple, TreeModel] = {}
    for t in trees if order is None else order:
        k = individual_key(t)
        if k not in cache:
            cache[k] = tree_model(t)
        left[k] -= 1
        yield cache[k] if left[k] else cache.pop(k)


def individual_key(t: TreeSpec) -> tuple:
    """Trees of one key are one individual, which :func:`build_forest` grows
    once: the same preset or file, tree seed, size and overrides."""
    return (t.preset, str(t.file), t.tree_seed, round(t.scale, 9), t.params)


def placements(trees: Sequence[TreeSpec]) -> tuple[np.ndarray, np.ndarray]:
    """The trees' offsets (n, 3) m and yaw (n,) rad, as :func:`build_forest` places them."""
    return np.array([t.position for t in trees], np.float64), np.radians([t.yaw_deg for t in trees])


def is_one_tree(trees: Sequence[TreeSpec]) -> bool:
    """The scene is one tree at the origin, unturned: :func:`build_forest`
    returns its model as grown (no forest layout; the scene file's ``name``
    if it has one, else the tree's own)."""
    return len(trees) == 1 and trees[0].position == (0.0, 0.0, 0.0) and trees[0].yaw_deg == 0.0


def forest_spec(count: int, preset: str, spacing: float | None = None, seed: int = 0) -> SceneSpec:
    """``--forest N``: N trees of one preset, each its own tree seed, scattered
    at the default spacing (or ``spacing`` m) on a square that holds them."""
    from treesway.trees.presets import PRESETS

    n = validate.integer("--forest", count, min=1, max=MAX_TREES, text=True)
    validate.choice("--preset", preset, PRESETS)
    sp = DEFAULT_MIN_SPACING_M if spacing is None else validate.number("min spacing", spacing, min=0.05, max=1000)
    side = default_forest_side(n, sp)
    return SceneSpec(name=f"{preset}-forest-{n}", forest=ForestSpec(
        count=n, species=((preset, 1.0),), area=(side, side), min_spacing=sp, seed=seed))


def species_counts(model: TreeModel) -> dict[str, int]:
    """How many trees of each kind a model holds."""
    out: dict[str, int] = {}
    for n in model.tree_name:
        out[n] = out.get(n, 0) + 1
    return out
