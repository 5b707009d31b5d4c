"""Vertex animation textures (``-o NAME.vat/``) in the layout of SideFX Labs
"Vertex Animation Textures 3.0", mode *Rigid-Body Dynamics*, so that its
public engine shaders (and ``examples/vat/``) play them.

One rigid *piece* per kept joint (the joint budget of
:mod:`treesway.export.skin`); every vertex of the tree belongs to the piece
of the joint its branch is bound to. The folder holds:

- ``NAME_mesh.glb``: the static mesh in the rest pose (one mesh, a bark and a
  leaf primitive, textures embedded) with, per vertex, ``TEXCOORD_0`` the
  material UV, ``TEXCOORD_1`` the piece's texel address, ``TEXCOORD_2.x`` and
  ``TEXCOORD_3`` its rest pivot (see below);
- ``NAME_pos.exr``: per frame and piece, RGB the piece's pivot in the world
  (absolute, metres), A the index of the quaternion component left out of the
  rotation texture, divided by 4 (the piece scale, stored in the same alpha,
  is 1);
- ``NAME_pos2.exr``: the positions' rounding residual x 100 (Labs' "Positions
  Require Two Textures": ``p = pos + pos2 / 100``);
- ``NAME_rot.exr``: RGB the three smallest components of the piece's rotation
  from its rest pose, A the signed angle to the next frame's rotation in
  half turns (Labs' interframe slerp; 0 holds the frame);
- ``NAME_data.json``: frame count, frame rate, the bounds (with Labs' flags in
  their second decimal), the material settings the Labs shaders read;
- ``NAME_wind.json``: the wind data (:mod:`treesway.export.winddata`);
- with an engine target (``unity``, ``unreal``; :mod:`treesway.export.targets`)
  ``NAME_import.json`` and ``NAME_import.md``: the engine's texture and mesh
  import settings and the material's values.

The textures, the pivots in the UVs and the bounds are in the target's axes
and units (default ``houdini``: right-handed, Y up, metres, as glTF); the
mesh's vertices stay glTF, which the engine's glTF importer converts the same
way.

Textures are RGBA half floats, OpenEXR with lossless ZIP compression, no mips: frame ``f``
(0-based) of piece ``p`` is the texel in column ``p % W`` and row ``p // W +
f * rows_per_frame`` counted from the top. A vertex at rest position ``x``
of a piece with rest pivot ``c``, pivot ``P(t)`` and rotation ``q(t)`` is at
``q(t) (x - c) q(t)* + P(t)``.

UV conventions are Houdini's and the engines' (``v`` up): the glTF file
stores ``1 - v`` as glTF does, so an engine's glTF importer hands the shader
the Labs values: ``uv1 = (u, v)`` with ``u = (column + 0.5) / W`` and ``v = 1 -
(row + 0.5) / H``; the pivot is ``(uv2.x, uv3.x, 1 - uv3.y)``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from treesway.version import __version__

from . import quat
from .images import exr_bytes
from .skin import select_joints, tree_ranges
from .winddata import wind_data

F64 = NDArray[np.float64]
MAX_WIDTH = 4096
"""Widest texture; more pieces wrap onto more rows per frame."""
VAT_FORMAT = "SideFX Labs VAT 3.0, Rigid-Body Dynamics"
MAX_HEIGHT = 16384
"""Rows of a texture at most: the largest texture Unity, Unreal and WebGL 2 load (a longer clip is refused)."""
MAX_HALF = 65504.0
"""The largest half float: a pivot farther from the origin (in the target's units) cannot be stored."""


def check_vat(model, n_frames: int, target_name: str | None, path_name: str = "path",
              pieces: int | None = None, pivots=None) -> None:
    """A VAT the textures cannot hold, refused in one line before anything is
    made (and again with the baked pivots, ``pivots`` in the target's units,
    and the pieces' count, before anything is written): more rows than
    :data:`MAX_HEIGHT` (one row of pieces a frame, 4096 pieces a row) or a
    pivot beyond :data:`MAX_HALF` (half floats: ``inf`` in the file)."""
    from treesway.validate import ParameterError

    from .targets import HOUDINI, vat_target

    target = HOUDINI if target_name is None else vat_target(target_name)
    rows = -(-max(int(pieces or 1), 1) // MAX_WIDTH)
    if rows * n_frames > MAX_HEIGHT:
        most = MAX_HEIGHT // rows
        raise ParameterError(f"{path_name}: a VAT of {n_frames} frames would be {rows * n_frames} texels tall, over "
                             f"the {MAX_HEIGHT} that engines load; at most {most} frames (shorten --seconds or lower "
                             "--fps), or bake a .glb")
    reach = 0.0
    if pivots is not None:
        reach = float(np.abs(pivots).max(initial=0.0))
    elif model.n_branch:  # the rest pose, with a tree's height for its sway
        ends = np.concatenate([model.branch_base, model.branch_tip])
        reach = float(np.abs(target.point(ends)).max()) + target.scale * float(np.ptp(ends[:, 1]))
    if not reach <= MAX_HALF:
        unit = "m" if target.scale == 1 else "cm" if target.scale == 100 else "units"
        raise ParameterError(f"{path_name}: the trees reach {reach:.6g} {unit} from the origin in {target.name}'s "
                             f"units, beyond the {MAX_HALF:g} that a VAT's half-float textures hold; move the scene "
                             "toward the origin (a VAT keeps absolute pivots)")


@dataclass
class VatStats:
    """What was written: pieces, texture size, the joint budget's error, files."""

    n_pieces: int = 0
    n_frames: int = 0
    width: int = 0
    height: int = 0
    rows_per_frame: int = 0
    n_joints: list[int] = field(default_factory=list)
    tip_error_rms_cm: float = 0.0
    tip_error_max_cm: float = 0.0
    files: list[str] = field(default_factory=list)


VAT_MARKER = ".treesway-vat"
"""The marker file of a VAT folder (:class:`treesway.fileio.FileSet`): JSON ``{"format", "files"}``."""


def owned_names(name: str) -> str:
    """Regular expression of the file names a VAT set ``name`` owns."""
    import re

    return re.escape(name) + r"_[A-Za-z0-9]+\.(exr|glb|json|md)"


def check_vat_folder(path: Path, name: str = "-o") -> None:
    """An existing VAT folder must be empty or one treesway wrote (it has the
    marker file); otherwise ParameterError: its files are never replaced."""
    from treesway.fileio import read_marker
    from treesway.validate import ParameterError

    p = Path(path)
    if not p.is_dir():
        return
    try:
        empty = not any(p.iterdir())
    except OSError as e:
        raise ParameterError(f"{name}: cannot read the folder {str(path)!r} ({e.strerror or e})") from None
    if not empty and read_marker(p, VAT_MARKER, owned_names(p.stem)) is None:
        raise ParameterError(f"{name}: {str(path)!r} is a folder that treesway did not write (no {VAT_MARKER} "
                             f"marker in it); not writing into it")


def smallest_three(q: F64) -> tuple[F64, NDArray[np.int64]]:
    """Labs' rigid rotation encoding of unit quaternions (..., 4) ``(x, y, z,
    w)``: the three stored components (..., 3) and the index of the largest
    component (0 = w, 1 = x, 2 = y, 3 = z), which is rebuilt from the others."""
    q = np.asarray(q, np.float64)
    mag = np.abs(np.stack([q[..., 3], q[..., 0], q[..., 1], q[..., 2]], axis=-1))
    idx = np.argmax(mag, axis=-1)
    out = np.empty(q.shape[:-1] + (3,))
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    # sign so that the dropped component decodes right: w >= 0, x >= 0, y <= 0, z <= 0
    lead = np.choose(idx, [w, x, -y, -z])
    s = np.where(lead < 0, -1.0, 1.0)
    x, y, z, w = x * s, y * s, z * s, w * s
    out[..., 0] = np.choose(idx, [x, w, x, x])
    out[..., 1] = np.choose(idx, [y, y, -w, y])
    out[..., 2] = np.choose(idx, [z, z, z, -w])
    return out, idx


def decode_smallest_three(r: F64, idx: NDArray[np.integer]) -> F64:
    """Inverse of :func:`smallest_three` as the Labs rigid shader reads it."""
    r = np.asarray(r, np.float64)
    w = np.sqrt(np.maximum(0.0, 1.0 - np.sum(r * r, axis=-1)))
    r0, r1, r2 = r[..., 0], r[..., 1], r[..., 2]
    q = np.stack([
        np.choose(idx, [r0, w, r0, r0]),
        np.choose(idx, [r1, r1, -w, r1]),
        np.choose(idx, [r2, r2, r2, -w]),
        np.choose(idx, [w, r0, -r1, -r2]),
    ], axis=-1)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _flag_bounds(lo: F64, hi: F64) -> tuple[list[float], list[float]]:
    """Bounds widened to tenths with Labs' flags in the second decimal: HDR
    textures (max z ends in 5), full active width and height, unscaled
    position alpha, no LDR rotation range (the other decimals 0)."""
    bmin = [math.floor(lo[0] * 10) / 10, math.floor(lo[1] * 10) / 10, math.floor(lo[2] * 10) / 10]
    bmax = [math.ceil(hi[0] * 10) / 10, math.ceil(hi[1] * 10) / 10, math.ceil(hi[2] * 10) / 10 + 0.05]
    return [round(v, 2) for v in bmin], [round(v, 2) for v in bmax]


def write_vat(motion, folder: Path, options=None, path_name: str = "path") -> tuple[VatStats, int]:
    """Write the VAT set of ``motion`` into ``folder`` (``NAME.vat``; files
    ``NAME_*``) as one :class:`treesway.fileio.FileSet`: all files appear at
    once, an earlier treesway set there is replaced, nothing else is touched
    (errors name the folder as ``path_name``). Returns the stats and the total size in bytes."""
    from treesway.fileio import FileSet

    folder = Path(folder)
    name = folder.stem
    from .glb import vat_mesh_glb
    from .options import GltfOptions

    opt = (options or GltfOptions()).for_model(motion.model)
    from .targets import HOUDINI, import_markdown, import_settings, vat_target

    target = HOUDINI if opt.target is None else vat_target(opt.target)
    m = motion.model
    nf = motion.n_frames
    sks = [select_joints(motion, br, opt.joints) for br in tree_ranges(m)]
    pieces = np.concatenate([sk.joints for sk in sks])
    piece_of = np.full(m.n_branch, -1, np.int64)
    first = 0
    for sk in sks:
        piece_of[sk.branches] = first + sk.owner[sk.branches]
        first += sk.n_joints
    n_p = pieces.size
    width = min(n_p, MAX_WIDTH)
    rows = -(-n_p // width)
    height = rows * nf
    col = np.arange(n_p) % width
    row0 = np.arange(n_p) // width

    rot, pos, _ = motion.world()
    p = target.point(pos[:, pieces])  # (F, P, 3) pivots, in the target's space
    check_vat(m, nf, opt.target, path_name, pieces=n_p, pivots=p)
    rel = np.einsum("fpij,pkj->fpik", rot[:, pieces], m.branch_frame[pieces])  # R(t) R_rest^T
    q = quat.make_continuous(target.quaternion(quat.from_matrix(rel)))
    three, idx = smallest_three(q)
    dots = np.sum(q[:-1] * q[1:], axis=-1)
    angle = np.zeros((nf, n_p))
    angle[:-1] = np.sign(dots) * np.arccos(np.clip(np.abs(dots), 0.0, 1.0)) / np.pi

    def image(values: F64) -> F64:
        out = np.zeros((height, width, 4), np.float32)
        r = row0[None, :] + rows * np.arange(nf)[:, None]  # (F, P)
        out[r, col[None, :]] = values
        return out

    pos_half = p.astype(np.float16).astype(np.float64)
    pos_tex = np.concatenate([p, (idx / 4.0)[..., None]], axis=-1)
    pos2_tex = np.concatenate([(p - pos_half) * 100.0, np.zeros((nf, n_p, 1))], axis=-1)
    rot_tex = np.concatenate([three, angle[..., None]], axis=-1)

    lo = p.reshape(-1, 3).min(axis=0)
    hi = p.reshape(-1, 3).max(axis=0)
    bmin, bmax = _flag_bounds(lo, hi)
    files: dict[str, bytes] = {
        f"{name}_pos.exr": exr_bytes(image(pos_tex)),
        f"{name}_pos2.exr": exr_bytes(image(pos2_tex)),
        f"{name}_rot.exr": exr_bytes(image(rot_tex)),
    }
    u = (col + 0.5) / width
    v = 1.0 - (row0 + 0.5) / height
    pivot = target.point(m.branch_base[pieces])
    files[f"{name}_mesh.glb"] = vat_mesh_glb(m, opt, piece_of, np.stack([u, v], 1), pivot)
    total_e2 = sum(sk.error.rms_m ** 2 * sk.branches.size for sk in sks)
    rms = math.sqrt(total_e2 / m.n_branch)
    mx = max(sk.error.max_m for sk in sks)
    data = {
        "generator": f"treesway {__version__}",
        "format": VAT_FORMAT,
        "mode": "Rigid-Body Dynamics",
        "Frame Count": nf, "Houdini FPS": motion.fps, "Number of Pieces": int(n_p),
        "Bound Min X": bmin[0], "Bound Min Y": bmin[1], "Bound Min Z": bmin[2],
        "Bound Max X": bmax[0], "Bound Max Y": bmax[1], "Bound Max Z": bmax[2],
        "Positions Require Two Textures": True, "HDR": True, "Axis System": target.axis_system,
        "target": target.name,
        "texture_width": width, "texture_height": height, "rows_per_frame": rows,
        "bounds_m" if target.scale == 1 else "bounds_cm": {"min": np.round(lo, 6).tolist(),
                                                          "max": np.round(hi, 6).tolist()},
        "loop": motion.loop, "duration_s": motion.duration_s,
        "unity_material": {
            "_frameCount": nf, "_houdiniFPS": motion.fps, "_B_autoPlayback": 1, "_playbackSpeed": 1,
            "_B_interpolate": 1, "_B_LOAD_POS_TWO_TEX": 1, "_B_pscaleAreInPosA": 1, "_globalPscaleMul": 1,
            "_B_LOAD_COL_TEX": 0, "_B_SMOOTH_TRAJECTORIES": 0, "_B_animateFirstFrame": 0,
            "_boundMinX": bmin[0], "_boundMinY": bmin[1], "_boundMinZ": bmin[2],
            "_boundMaxX": bmax[0], "_boundMaxY": bmax[1], "_boundMaxZ": bmax[2],
        },
        "joints": {"max_joints": opt.joints, "n_joints": [sk.n_joints for sk in sks],
                   "tip_error_rms_cm": round(100 * rms, 4), "tip_error_max_cm": round(100 * mx, 4)},
        "piece_branch": pieces.tolist(),
        "settings": json.loads(json.dumps(motion.settings)),
    }
    files[f"{name}_data.json"] = (json.dumps(data, indent=1) + "\n").encode()
    wind = {"trees": [wind_data(m, sk.branches, piece_of) for sk in sks]}
    files[f"{name}_wind.json"] = (json.dumps(wind) + "\n").encode()
    if target is not HOUDINI:
        settings = import_settings(target, name, data)
        files[f"{name}_import.json"] = (json.dumps(settings, indent=1) + "\n").encode()
        files[f"{name}_import.md"] = import_markdown(settings).encode()
    size = 0
    with FileSet(folder, VAT_MARKER, owned_names(name), kind="treesway-vat", name=path_name) as fs:
        for fname, blob in files.items():
            fs.write_bytes(fname, blob)
            size += len(blob)
        fs.commit()
    stats = VatStats(n_pieces=int(n_p), n_frames=nf, width=width, height=height, rows_per_frame=rows,
                     n_joints=[sk.n_joints for sk in sks], tip_error_rms_cm=100 * rms, tip_error_max_cm=100 * mx,
                     files=sorted(files))
    return stats, size
