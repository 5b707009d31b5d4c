"""Save and load trees: a documented, versioned format (JSON or .npz).

See ``docs/tree-format.md`` for the full description and
``examples/y-tree.json`` for a small example. Format ``treesway-tree``,
version 1::

    {
      "format": "treesway-tree", "version": 1, "name": "my tree",
      "branches": {                      # required, one entry per branch
        "parent":    [-1, 0, 0],         # index of the parent, -1 for a root
        "base":      [[x, y, z], ...],   # rest base position, m (world, Y up)
        "direction": [[x, y, z], ...],   # rest axis base -> tip (normalised on load)
        "length":    [...],              # m, > 0
        "radius":    [...],              # radius at the base, m, > 0
        "frame":     [[[...]]]           # optional (n, 3, 3) rest frames, column 1 = axis
      },
      "planes": {"branch": [...], "area": [...], "normal": [[...]]},        # optional
      "leaves": {"branch": [...], "offset": [[...]], "rotation": [[[...]]],
                 "length": [...], "width": [...]},                          # optional
      "foliage": {"leaves_per_terminal": 30, "seed": 0},                    # optional
      "materials": {"elastic_modulus_pa": 1.5e9, ...}                       # optional
    }

Plane normals, leaf offsets and rotations are in the branch's local frame.
Without ``leaves``/``planes``, a ``foliage`` entry grows the default leaves
on every terminal branch; with neither, the tree is leafless.
In ``.npz`` files the same fields are stored as ``branches.parent`` etc.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from .fileio import atomic_path, prepare_output
from .model import Materials, TreeModel, build_model
from .validate import ParameterError

FORMAT = "treesway-tree"
VERSION = 1

_SECTIONS: dict[str, dict[str, tuple[int, ...] | None]] = {
    # field -> trailing shape (None: 1-D)
    "branches": {"parent": None, "base": (3,), "direction": (3,), "length": None, "radius": None,
                 "frame": (3, 3)},
    "planes": {"branch": None, "area": None, "normal": (3,)},
    "leaves": {"branch": None, "offset": (3,), "rotation": (3, 3), "length": None, "width": None},
}
_OPTIONAL = {("branches", "frame")}


def to_dict(model: TreeModel) -> dict[str, Any]:
    """The model as plain arrays in the file layout."""
    return {
        "format": FORMAT, "version": VERSION, "name": model.name,
        "units": "SI: metres, kilograms; Y up",
        "branches": {"parent": model.branch_parent, "base": model.branch_base,
                     "direction": model.branch_frame[:, :, 1], "length": model.branch_length,
                     "radius": model.branch_radius, "frame": model.branch_frame},
        "planes": {"branch": model.plane_branch, "area": model.plane_area, "normal": model.plane_normal},
        "leaves": {"branch": model.leaf_branch, "offset": model.leaf_offset, "rotation": model.leaf_rot,
                   "length": model.leaf_length, "width": model.leaf_width},
        "materials": asdict(model.materials),
    }


def save_tree(model: TreeModel, path: str | os.PathLike) -> Path:
    """Write ``model`` to ``path`` (.json or .npz), atomically."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".json", ".npz"):
        raise ParameterError(f"tree file: unknown extension {path.suffix!r} in {path}, expected .json or .npz")
    d = to_dict(model)
    prepare_output(path, name="tree file")
    if suffix == ".json":
        def plain(v: Any) -> Any:
            if isinstance(v, dict):
                return {k: plain(x) for k, x in v.items()}
            return v.tolist() if isinstance(v, np.ndarray) else v

        payload = json.dumps(plain(d), indent=1).encode()
        with atomic_path(path, name="tree file") as tmp:
            tmp.write_bytes(payload)
    else:
        flat: dict[str, Any] = {"format": np.array(FORMAT), "version": np.array(VERSION),
                                "name": np.array(model.name), "materials": np.array(json.dumps(d["materials"]))}
        for sec in _SECTIONS:
            for k, v in d[sec].items():
                flat[f"{sec}.{k}"] = v
        with atomic_path(path, name="tree file") as tmp, open(tmp, "wb") as f:
            np.savez_compressed(f, **flat)
    return path


def _read(path: Path) -> dict[str, Any]:
    suffix = path.suffix.lower()
    if not path.exists():
        raise ParameterError(f"tree file: {path} does not exist")
    if path.is_dir():
        raise ParameterError(f"tree file: {path} is a folder, expected a .json or .npz file")
    if suffix == ".json":
        try:
            return json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise ParameterError(f"tree file {path}: not valid JSON ({e})") from None
        except OSError as e:
            raise ParameterError(f"tree file {path}: cannot read it ({e.strerror or e})") from None
    if suffix == ".npz":
        try:
            z = np.load(path, allow_pickle=False)
        except Exception as e:  # noqa: BLE001 - any reader failure is a bad file
            raise ParameterError(f"tree file {path}: not a readable .npz ({e})") from None
        d: dict[str, Any] = {}
        for key in z.files:
            if "." in key:
                sec, k = key.split(".", 1)
                d.setdefault(sec, {})[k] = z[key]
            elif key == "materials":
                d[key] = json.loads(str(z[key]))
            else:
                d[key] = z[key].item()
        return d
    raise ParameterError(f"tree file: unknown extension {path.suffix!r} in {path}, expected .json or .npz")


def _array(path: Path, sec: str, key: str, raw: Any, n: int | None, trailing: tuple[int, ...] | None,
           integer: bool = False) -> np.ndarray:
    where = f"tree file {path}: {sec}.{key}"
    try:
        arr = np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError):
        raise ParameterError(f"{where}: expected numbers, could not read it as an array") from None
    want = ((n,) if n is not None else (arr.shape[0] if arr.ndim else -1,)) + (trailing or ())
    if arr.ndim != len(want) or (n is not None and arr.shape[0] != n) or arr.shape[1:] != (trailing or ()):
        raise ParameterError(f"{where}: expected shape {tuple('n' if s == -1 else s for s in want)}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr.reshape(arr.shape[0], -1)).all(axis=1))[0])
        raise ParameterError(f"{where}: entry {bad} is not finite (NaN or infinity)")
    if integer:
        if not np.all(arr == np.round(arr)):
            raise ParameterError(f"{where}: expected integers")
        return arr.astype(np.int64)
    return arr


def from_dict(d: dict[str, Any], path: Path | str = "<dict>") -> TreeModel:
    """Build a model from the file layout; errors name the field and entry."""
    path = Path(path)
    if not isinstance(d, dict):
        raise ParameterError(f"tree file {path}: expected a JSON object at the top level")
    if d.get("format") != FORMAT:
        raise ParameterError(f"tree file {path}: field 'format' is {d.get('format')!r}, expected {FORMAT!r}")
    if d.get("version") != VERSION:
        raise ParameterError(f"tree file {path}: version {d.get('version')!r} is not supported (expected {VERSION})")
    br = d.get("branches")
    if not isinstance(br, dict):
        raise ParameterError(f"tree file {path}: missing field 'branches'")
    for k in _SECTIONS["branches"]:
        if k not in br and ("branches", k) not in _OPTIONAL:
            raise ParameterError(f"tree file {path}: missing field 'branches.{k}'")
    parent = _array(path, "branches", "parent", br["parent"], None, None, integer=True)
    n = parent.shape[0]
    arrays: dict[str, dict[str, np.ndarray]] = {"branches": {"parent": parent}}
    for k, tr in _SECTIONS["branches"].items():
        if k != "parent" and k in br:
            arrays["branches"][k] = _array(path, "branches", k, br[k], n, tr)
    for sec in ("planes", "leaves"):
        if sec in d and d[sec] is not None:
            s = d[sec]
            for k in _SECTIONS[sec]:
                if k not in s:
                    raise ParameterError(f"tree file {path}: missing field '{sec}.{k}'")
            m = len(s["branch"])
            arrays[sec] = {k: _array(path, sec, k, s[k], m, tr, integer=(k == "branch"))
                           for k, tr in _SECTIONS[sec].items()}
    for k in ("length", "radius"):
        v = arrays["branches"][k]
        bad = np.flatnonzero(v <= 0)
        if bad.size:
            i = int(bad[0])
            raise ParameterError(f"tree file {path}: branches.{k}[{i}] is {v[i]:g}, expected a positive number (m)")
    mat = Materials()
    if "materials" in d and d["materials"]:
        known = {f.name for f in fields(Materials)}
        unknown = set(d["materials"]) - known
        if unknown:
            raise ParameterError(f"tree file {path}: unknown materials field(s) {sorted(unknown)}, "
                                 f"expected some of {sorted(known)}")
        try:
            mat = replace(mat, **{k: float(v) for k, v in d["materials"].items()}).validated()
        except (TypeError, ValueError) as e:
            if isinstance(e, ParameterError):
                raise ParameterError(f"tree file {path}: materials.{e}") from None
            raise ParameterError(f"tree file {path}: materials: expected numbers ({e})") from None
    b = arrays["branches"]
    kw: dict[str, Any] = {}
    if "planes" in arrays:
        p = arrays["planes"]
        kw.update(plane_branch=p["branch"], plane_area=p["area"], plane_normal=p["normal"])
    if "leaves" in arrays:
        lv = arrays["leaves"]
        kw.update(leaf_branch=lv["branch"], leaf_offset=lv["offset"], leaf_rot=lv["rotation"],
                  leaf_length=lv["length"], leaf_width=lv["width"])
    try:
        if "leaves" not in arrays and "planes" not in arrays and d.get("foliage"):
            return _with_foliage(b, d["foliage"], mat, str(d.get("name", path.stem)), path)
        return build_model(b["parent"], b["base"], b["direction"], b["length"], b["radius"],
                           frames=b.get("frame"), materials=mat, name=str(d.get("name", path.stem)), **kw)
    except ParameterError as e:
        raise ParameterError(f"tree file {path}: {e}") from None


def _with_foliage(b: dict[str, np.ndarray], foliage: dict[str, Any], mat: Materials, name: str,
                  path: Path) -> TreeModel:
    from .generate import TreeParams, _foliage

    allowed = {"leaves_per_terminal", "leaf_length_m", "leaf_width_m", "cluster_shelter", "planes_per_cluster",
               "seed"}
    unknown = set(foliage) - allowed
    if unknown:
        raise ParameterError(f"tree file {path}: unknown foliage field(s) {sorted(unknown)}, "
                             f"expected some of {sorted(allowed)}")
    from . import validate

    try:
        seed = validate.integer("seed", foliage.get("seed", 0), min=0)
        params = TreeParams(**{k: v for k, v in foliage.items() if k != "seed"}).validated()
    except ParameterError as e:
        raise ParameterError(f"foliage.{e}") from None
    # foliage is placed in the frames build_model derives: build once leafless to get the order
    bare = build_model(b["parent"], b["base"], b["direction"], b["length"], b["radius"], frames=b.get("frame"),
                       materials=mat, name=name)
    kw = _foliage(params, bare.branch_parent, bare.branch_base, bare.branch_frame[:, :, 1], bare.branch_length,
                  bare.branch_radius, bare.terminal, np.random.default_rng(seed), frames=bare.branch_frame)
    return build_model(bare.branch_parent, bare.branch_base, bare.branch_frame[:, :, 1], bare.branch_length,
                       bare.branch_radius, frames=bare.branch_frame, materials=mat, name=name, **kw)


def load_tree(path: str | os.PathLike) -> TreeModel:
    """Read a tree file (.json or .npz); a malformed file raises
    :class:`ParameterError` naming what is wrong."""
    path = Path(path)
    return from_dict(_read(path), path)
