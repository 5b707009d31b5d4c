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
        "frame":     [[[...]]],          # optional (n, 3, 3) rest frames, column 1 = axis
        "stiffness_factor": [...]        # optional, > 0: stiffness over Eq. 4's (split stems)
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
import stat
import zipfile
from dataclasses import asdict, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from treesway import validate
from treesway.fileio import atomic_path, prepare_output
from treesway.model import Materials, TreeModel, build_model
from treesway.validate import ParameterError

MAX_FILE_BYTES = 1 << 30
"""Largest tree file read, bytes (1 GiB); for .npz also the largest total of its unpacked arrays."""

JSON_NUMBER_BYTES = 32
"""Memory of one number parsed from JSON, bytes: a Python float (or int) and its list slot."""
JSON_LIST_BYTES = 100
"""Memory of one JSON array parsed, bytes: the list object, its header and spare slots (measured)."""


def json_memory_bytes(path: str | os.PathLike) -> int:
    """The memory that parsing a JSON tree file needs at its peak, bytes,
    estimated before parsing from the file itself: its text (held whole while
    it is parsed) plus :data:`JSON_NUMBER_BYTES` for every value (each comma)
    and :data:`JSON_LIST_BYTES` for every array (each ``[``). Measured on
    files :func:`save_tree` writes: the peak is 3.3 times the size above the
    interpreter's own, the estimate 3.7 times (4.0 GB for a 1 GiB file);
    short numbers need more memory a byte, and are counted so (numbers of
    two decimals without indent: 10.5 times measured, 12.1 estimated)."""
    commas = brackets = 0
    size = 0
    with open(path, "rb") as fh:
        while chunk := fh.read(1 << 24):
            size += len(chunk)
            commas += chunk.count(b",")
            brackets += chunk.count(b"[")
    return size + JSON_NUMBER_BYTES * (commas + brackets) + JSON_LIST_BYTES * brackets


def _check_json_memory(path: Path) -> None:
    """Refuse a JSON file whose parse needs more memory than is available now."""
    avail = validate.available_memory_bytes()
    if avail is None:
        return
    try:
        need = json_memory_bytes(path)
    except OSError as e:
        raise ParameterError(f"tree file {path}: cannot read it ({e.strerror or e})") from None
    if need > avail:
        raise ParameterError(f"tree file {path}: reading it needs about {_gib(need)} of memory, and "
                             f"{_gib(avail)} is available now; free memory, or save the tree as .npz "
                             "(8 bytes a number instead of about 32)")


def _gib(n: float) -> str:
    return f"{n / 2**30:.3g} GiB" if n >= 2**30 else f"{n / 2**20:.3g} MiB"


FORMAT = "treesway-tree"
VERSION = 1

_SECTIONS: dict[str, dict[str, tuple[int, ...] | None]] = {
    # field -> trailing shape (None: 1-D)
    "branches": {"parent": None, "base": (3,), "direction": (3,), "length": None, "radius": None,
                 "frame": (3, 3), "stiffness_factor": None},
    "planes": {"branch": None, "area": None, "normal": (3,)},
    "leaves": {"branch": None, "offset": (3,), "rotation": (3, 3), "length": None, "width": None},
}
_OPTIONAL = {("branches", "frame"), ("branches", "stiffness_factor")}
# the fields a file may hold at its top level: ``extras`` is free for a tool's own data (as glTF's)
_TOP = ("format", "version", "name", "units", "branches", "planes", "leaves", "foliage", "materials", "extras")


def _check_fields(path: Path, d: dict[str, Any]) -> None:
    """A field the format does not have (a misspelt ``foilage`` would grow a
    leafless tree): ParameterError naming it, the closest known name and
    the names allowed there."""
    from treesway.validate import close_hint

    def refuse(name: str, known: tuple[str, ...] | list[str]) -> None:
        hint = close_hint(name.rsplit(".", 1)[-1], known)
        raise ParameterError(f"tree file {path}: unknown field {name!r}{hint}, expected one of "
                             f"{', '.join(known)}")

    for k in d:
        if k not in _TOP:
            refuse(str(k), _TOP)
    for sec, known in _SECTIONS.items():
        v = d.get(sec)
        if isinstance(v, dict):
            for k in v:
                if k not in known:
                    refuse(f"{sec}.{k}", list(known))


def to_dict(model: TreeModel) -> dict[str, Any]:
    """The model as plain arrays in the file layout."""
    out: dict[str, Any] = {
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
    if model.branch_stiffness_factor is not None:  # the links of a split stem (model.hinge_factor)
        out["branches"]["stiffness_factor"] = model.branch_stiffness_factor
    return out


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
    try:
        st = path.stat()
    except FileNotFoundError:
        raise ParameterError(f"tree file: {path} does not exist") from None
    except OSError as e:
        raise ParameterError(f"tree file {path}: cannot read it ({e.strerror or e})") from None
    if stat.S_ISDIR(st.st_mode):
        raise ParameterError(f"tree file: {path} is a folder, expected a .json or .npz file")
    if not stat.S_ISREG(st.st_mode):  # a FIFO or a device would block or never end
        raise ParameterError(f"tree file {path}: not a regular file (a pipe, device or socket), "
                             "expected a .json or .npz file")
    if st.st_size > MAX_FILE_BYTES:
        raise ParameterError(f"tree file {path}: {st.st_size} bytes, expected at most {MAX_FILE_BYTES} bytes")
    if suffix == ".json":
        _check_json_memory(path)
        try:
            d = json.loads(path.read_bytes().decode("utf-8"))
        except UnicodeDecodeError as e:
            raise ParameterError(f"tree file {path}: not valid JSON (not UTF-8 text: {e.reason} at byte "
                                 f"{e.start})") from None
        except json.JSONDecodeError as e:
            raise ParameterError(f"tree file {path}: not valid JSON ({e})") from None
        except RecursionError:
            raise ParameterError(f"tree file {path}: not a tree file (JSON nested too deeply)") from None
        except ValueError as e:  # e.g. an integer with thousands of digits
            raise ParameterError(f"tree file {path}: not valid JSON ({' '.join(str(e).split())[:200]})") from None
        except OSError as e:
            raise ParameterError(f"tree file {path}: cannot read it ({e.strerror or e})") from None
        except MemoryError:  # more than the estimate, or the memory went meanwhile
            raise ParameterError(f"tree file {path}: out of memory while reading it (it needs about "
                                 f"{_gib(json_memory_bytes(path))}); free memory, or save the tree as .npz") from None
        return d
    if suffix == ".npz":
        return _read_npz(path)
    hint = " (a scene file, TOML, goes with --scene: docs/scene-format.md)" if suffix == ".toml" else ""
    raise ParameterError(f"tree file: unknown extension {path.suffix!r} in {path}, expected .json or .npz{hint}")


def _read_npz(path: Path) -> dict[str, Any]:
    try:
        with zipfile.ZipFile(path) as zf:
            unpacked = sum(i.file_size for i in zf.infolist())
    except Exception as e:  # noqa: BLE001 - zipfile raises many kinds on a damaged archive
        msg = " ".join(str(e).split())[:200] or type(e).__name__
        raise ParameterError(f"tree file {path}: not a readable .npz (not a zip archive of arrays: {msg})") from None
    if unpacked > MAX_FILE_BYTES:
        raise ParameterError(f"tree file {path}: its arrays unpack to {unpacked} bytes, expected at most "
                             f"{MAX_FILE_BYTES}")
    d: dict[str, Any] = {}
    key = ""
    try:
        with np.load(path, allow_pickle=False) as z:
            for key in z.files:
                arr = z[key]
                if arr.dtype.kind not in "biufUS":
                    raise ParameterError(f"tree file {path}: {key} is an array of {arr.dtype} "
                                         "(objects cannot be read), expected numbers")
                if "." in key:
                    sec, k = key.split(".", 1)
                    d.setdefault(sec, {})[k] = arr
                    continue
                if arr.ndim != 0:
                    raise ParameterError(f"tree file {path}: {key} has shape {arr.shape}, expected a single value")
                d[key] = json.loads(str(arr)) if key in ("materials", "foliage") else arr.item()
    except ParameterError:
        raise
    except Exception as e:  # noqa: BLE001 - any reader failure is a bad file
        what = f"{key}: " if key else ""
        msg = " ".join(str(e).split())[:200] or type(e).__name__
        raise ParameterError(f"tree file {path}: not a readable .npz ({what}{msg})") from None
    return d


def _section(path: Path, d: dict[str, Any], name: str) -> dict[str, Any] | None:
    """``d[name]`` if it is an object, None if absent or null; else ParameterError."""
    v = d.get(name)
    if v is None:
        return None
    if not isinstance(v, dict):
        raise ParameterError(f"tree file {path}: field '{name}' is {_kind(v)}, expected an object")
    return v


def _kind(v: Any) -> str:
    if isinstance(v, bool):
        return f"the boolean {v}"
    if isinstance(v, (int, float)):
        return f"the number {v!r}"
    if isinstance(v, str):
        return "a string"
    if isinstance(v, list):
        return "a list"
    return f"a {type(v).__name__}"


def _array(path: Path, sec: str, key: str, raw: Any, n: int | None, trailing: tuple[int, ...] | None,
           integer: bool = False) -> np.ndarray:
    where = f"tree file {path}: {sec}.{key}"
    if isinstance(raw, list):
        flag = next((k for k, x in enumerate(raw) if isinstance(x, bool)), None)
        if flag is not None:  # (numpy reads true as 1: parent [-1, true] was "its own parent")
            raise ParameterError(f"{where}: entry {flag} is {str(raw[flag]).lower()}, expected "
                                 f"{'an integer (an index)' if integer else 'a number'}")
    try:
        arr = np.asarray(raw)
        if arr.size and arr.dtype.kind not in "iuf":  # text, booleans, mixed or too-large integers
            raise TypeError
        arr = arr.astype(np.float64)
    except (TypeError, ValueError, OverflowError):
        raise ParameterError(f"{where}: expected numbers, could not read it as an array") from None
    if arr.size == 0 and arr.ndim == 1 and trailing and (n is None or n == 0):
        arr = arr.reshape((0, *trailing))  # JSON writes an empty (0, 3) array as []
    want = ((n,) if n is not None else (arr.shape[0] if arr.ndim else -1,)) + (trailing or ())
    if arr.ndim != len(want) or (n is not None and arr.shape[0] != n) or arr.shape[1:] != (trailing or ()):
        rows = f" (a row for each of the {n} entries of {sec}.{'parent' if sec == 'branches' else 'branch'})" \
            if n is not None and arr.ndim >= 1 and arr.shape[0] != n else ""
        raise ParameterError(f"{where}: expected shape {tuple('n' if s == -1 else s for s in want)}{rows}, "
                             f"got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr.reshape(arr.shape[0], -1)).all(axis=1))[0])
        raise ParameterError(f"{where}: entry {bad} is not finite (NaN or infinity)")
    if integer:
        if not np.all(arr == np.round(arr)) or (arr.size and np.abs(arr).max() > 2**31):
            raise ParameterError(f"{where}: expected integers (indices)")
        return arr.astype(np.int64)
    return arr


def from_dict(d: dict[str, Any], path: Path | str = "<dict>") -> TreeModel:
    """Build a model from the file layout; errors name the field and entry."""
    path = Path(path)
    if not isinstance(d, dict):
        raise ParameterError(f"tree file {path}: expected a JSON object at the top level")
    if "format" not in d:
        raise ParameterError(f"tree file {path}: missing field 'format', expected {FORMAT!r} (a treesway tree file)")
    if d.get("format") != FORMAT:
        raise ParameterError(f"tree file {path}: field 'format' is {d.get('format')!r}, expected {FORMAT!r}")
    version = d.get("version")
    if isinstance(version, (bool, np.bool_)) or version != VERSION:  # true == 1 in Python: not a version
        shown = str(version).lower() if isinstance(version, (bool, np.bool_)) else repr(version)
        raise ParameterError(f"tree file {path}: version: got {shown}, expected {VERSION} (the supported version)")
    _check_fields(path, d)
    if "branches" not in d:
        raise ParameterError(f"tree file {path}: missing field 'branches'")
    br = _section(path, d, "branches")
    if br is None:
        raise ParameterError(f"tree file {path}: field 'branches' is null, expected an object")
    for k in _SECTIONS["branches"]:
        if k not in br and ("branches", k) not in _OPTIONAL:
            raise ParameterError(f"tree file {path}: missing field 'branches.{k}'")
    parent = _array(path, "branches", "parent", br["parent"], None, None, integer=True)
    n = parent.shape[0]
    if n > validate.MAX_BRANCHES:
        raise ParameterError(f"tree file {path}: {n} branches, expected at most {validate.MAX_BRANCHES}")
    arrays: dict[str, dict[str, np.ndarray]] = {"branches": {"parent": parent}}
    for k, tr in _SECTIONS["branches"].items():
        if k != "parent" and k in br and not (k in ("frame", "stiffness_factor") and br[k] is None):
            arrays["branches"][k] = _array(path, "branches", k, br[k], n, tr)
    for sec in ("planes", "leaves"):
        sd = _section(path, d, sec)
        if sd is not None:
            for k in _SECTIONS[sec]:
                if k not in sd:
                    raise ParameterError(f"tree file {path}: missing field '{sec}.{k}'")
            m = _array(path, sec, "branch", sd["branch"], None, None, integer=True).shape[0]
            if m > validate.MAX_LEAVES:
                raise ParameterError(f"tree file {path}: {m} {sec}, expected at most {validate.MAX_LEAVES}")
            arrays[sec] = {k: _array(path, sec, k, sd[k], m, tr, integer=(k == "branch"))
                           for k, tr in _SECTIONS[sec].items()}
    for k, (lo, hi) in (("length", validate.LENGTH_RANGE_M), ("radius", validate.RADIUS_RANGE_M)):
        v = arrays["branches"][k]
        bad = np.flatnonzero((v < lo) | (v > hi))
        if bad.size:
            i = int(bad[0])
            raise ParameterError(f"tree file {path}: branches.{k}[{i}] is {v[i]:g}, expected a positive number "
                                 f"(m) from {lo:g} to {hi:g}")
    mat = Materials()
    mats = _section(path, d, "materials")
    if mats:
        known = {f.name for f in fields(Materials)}
        unknown = set(mats) - known
        if unknown:
            raise ParameterError(f"tree file {path}: unknown materials field(s) {sorted(unknown)}, "
                                 f"expected some of {sorted(known)}")
        for k, v in mats.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ParameterError(f"tree file {path}: materials: expected numbers, materials.{k} is {_kind(v)}")
        try:
            mat = replace(mat, **{k: float(v) for k, v in mats.items()}).validated()
        except (TypeError, ValueError, OverflowError) as e:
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
    name = d.get("name", path.stem)
    name = name if isinstance(name, str) else str(name)[:200]
    foliage = _section(path, d, "foliage")
    if foliage and ("leaves" in arrays or "planes" in arrays):
        given = " and ".join(k for k in ("planes", "leaves") if k in arrays)
        raise ParameterError(f"tree file {path}: foliage and {given}: give one (foliage grows the leaves and "
                             f"planes of every terminal branch; {given} lists them), not both")
    try:
        if "leaves" not in arrays and "planes" not in arrays and foliage:
            model = _with_foliage(b, foliage, mat, name, path)
        else:
            model = build_model(b["parent"], b["base"], b["direction"], b["length"], b["radius"],
                                frames=b.get("frame"), materials=mat, name=name,
                                stiffness_factor=b.get("stiffness_factor"), **kw)
    except ParameterError as e:
        raise ParameterError(f"tree file {path}: {e}") from None
    _check_attached(path, model)
    return model


ATTACH_SLACK_M = 0.01
"""How far beyond its parent's surface (plus its own radius) a branch's base
may lie from its parent's axis, m (:func:`_check_attached`)."""


def _check_attached(path: Path, m: TreeModel) -> None:
    """Refuse a branch whose base is not on its parent: farther from the
    parent's segment (base to tip) than the two radii and
    :data:`ATTACH_SLACK_M` (a child may start on the parent's bark). Such a
    branch rode along with its parent, drawn floating beside it."""
    child = np.flatnonzero(m.branch_parent >= 0)
    if not child.size:
        return
    par = m.branch_parent[child]
    a, tip = m.branch_base[par], m.branch_tip[par]
    d = tip - a
    q = m.branch_base[child]
    t = np.clip(np.einsum("ij,ij->i", q - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-300), 0.0, 1.0)
    dist = np.linalg.norm(q - (a + t[:, None] * d), axis=1)
    room = m.branch_radius[par] + m.branch_radius[child] + ATTACH_SLACK_M
    bad = np.flatnonzero(dist > room)
    if bad.size:
        k = int(bad[np.argmax(dist[bad] - room[bad])])
        i, p = int(child[k]), int(par[k])
        more = f" (and {bad.size - 1} other branch{'es' if bad.size > 2 else ''})" if bad.size > 1 else ""
        raise ParameterError(f"tree file {path}: branches.base[{i}] lies {dist[k]:.3g} m from the axis of its "
                             f"parent, branch {p}{more}; expected on it, within the two radii and "
                             f"{ATTACH_SLACK_M:g} m ({room[k]:.3g} m): a branch starts on its parent")


def _with_foliage(b: dict[str, np.ndarray], foliage: dict[str, Any], mat: Materials, name: str,
                  path: Path) -> TreeModel:
    from treesway.trees.generate import TreeParams, _foliage

    allowed = {"leaves_per_terminal", "leaf_length_m", "leaf_width_m", "cluster_shelter", "planes_per_cluster",
               "seed"}
    unknown = set(foliage) - allowed
    if unknown:
        raise ParameterError(f"unknown foliage field(s) {sorted(unknown)}, expected some of {sorted(allowed)}")
    integers = {"leaves_per_terminal": 1000, "planes_per_cluster": 30, "seed": validate.MAX_SEED}
    try:
        values: dict[str, Any] = {}
        for k, v in foliage.items():
            if k in integers:
                values[k] = validate.integer(k, v, min=0 if k != "planes_per_cluster" else 1, max=integers[k])
            else:
                values[k] = validate.number(k, v, min=0.0, min_inclusive=False,
                                            max=validate.MAX_LEAF_SIZE_M if k.endswith("_m") else None)
        seed = values.pop("seed", 0)
        params = TreeParams(**values).validated()
    except ParameterError as e:
        raise ParameterError(f"foliage.{e}") from None
    # foliage is placed in the frames build_model derives: build once leafless to get the order
    bare = build_model(b["parent"], b["base"], b["direction"], b["length"], b["radius"], frames=b.get("frame"),
                       materials=mat, name=name, stiffness_factor=b.get("stiffness_factor"))
    n_leaf = bare.terminal.size * params.leaves_per_terminal
    if n_leaf > validate.MAX_LEAVES:
        raise ParameterError(f"foliage.leaves_per_terminal: {params.leaves_per_terminal} on each of "
                             f"{bare.terminal.size} terminal branches is {n_leaf} leaves, expected at most "
                             f"{validate.MAX_LEAVES}")
    kw = _foliage(params, bare.branch_parent, bare.branch_base, bare.branch_frame[:, :, 1], bare.branch_length,
                  bare.branch_radius, bare.terminal, np.random.default_rng(seed), frames=bare.branch_frame)
    return build_model(bare.branch_parent, bare.branch_base, bare.branch_frame[:, :, 1], bare.branch_length,
                       bare.branch_radius, frames=bare.branch_frame, materials=mat, name=name,
                       stiffness_factor=bare.branch_stiffness_factor, **kw)


def load_tree(path: str | os.PathLike) -> TreeModel:
    """Read a tree file (.json or .npz); a malformed file raises
    :class:`ParameterError` naming what is wrong."""
    path = Path(path)
    return from_dict(_read(path), path)
