"""Writing an export: pick the format from the extension, write atomically
(through :mod:`treesway.fileio`): files through a temporary file renamed over
the target, a ``.vat/`` folder as one :class:`~treesway.fileio.FileSet`."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from treesway import validate
from treesway.fileio import atomic_path, atomic_write_bytes, atomic_write_parts, output_target, prepare_output
from treesway.validate import ParameterError

from .motion import BakedMotion

FORMATS = {".glb": "binary glTF 2.0", ".vat": "vertex animation textures (a folder)", ".usda": "USD (text)",
           ".usdc": "USD (binary)", ".usdz": "USD (zip package)", ".npz": "NumPy motion table",
           ".csv": "CSV motion table"}
FOLDER_FORMATS = (".vat",)
GLB_FOLDER = "/"
"""The format of ``-o NAME/``: a folder of one .glb per individual and
``scene.json`` (:mod:`treesway.export.shards`), written by the bake's tasks."""
USD_FORMATS = (".usda", ".usdc", ".usdz")


@dataclass
class ExportResult:
    """Attributes: ``path``, ``format`` (the extension), ``size_bytes``, ``stats``
    (a :class:`~treesway.export.gltf.GltfStats` for .glb, else None),
    ``distributed`` (for a bake on a Dask cluster: workers, groups, tasks,
    worker seconds; else None), ``clips`` (a wind set: each animation's
    extras; else None), ``index`` (``-o NAME/``: its ``scene.json``; else None)."""

    path: Path
    format: str
    size_bytes: int
    stats: Any = field(default=None)
    distributed: dict | None = field(default=None)
    clips: list[dict] | None = field(default=None)
    index: dict | None = field(default=None)


def check_output_path(path: str | os.PathLike, name: str = "path", create: bool = True) -> tuple[Path, str]:
    """The output path and its format; a ParameterError for an unknown
    extension, a folder, or a place where no file can be created, so a
    command can fail before it simulates anything. ``create``: create the
    missing parent folders and prove with a real (temporary) file that the
    output can be written there (see :func:`treesway.fileio.prepare_output`);
    ``False`` checks the name only."""
    from .shards import check_folder_output, is_folder_output

    if not str(path).strip():
        raise ParameterError(f"{name}: got an empty name, expected a file name ending in "
                             f"{', '.join(e for e in FORMATS if e not in FOLDER_FORMATS)}, or a folder name")
    bare = Path(str(path).rstrip("/\\") or ".").name.lower()
    if bare in FORMATS:  # '.vat/' was a hidden folder of .glb files, not a VAT
        kind = f"NAME{bare}/" if bare in FOLDER_FORMATS else f"NAME{bare}"
        raise ParameterError(f"{name}: got {str(path)!r}, a name without its stem; expected {kind} (e.g. "
                             f"tree{bare}{'/' if bare in FOLDER_FORMATS else ''})")
    if is_folder_output(path):  # NAME/: a .glb per individual and scene.json
        p = check_folder_output(path, name)
        if create:
            prepare_output(p, name=name, folder_ok=True)
        return p, GLB_FOLDER
    p = Path(path).expanduser()
    ext = p.suffix.lower()
    if ext not in FORMATS:
        files = ", ".join(e for e in FORMATS if e not in FOLDER_FORMATS)
        folders = ", ".join(e + "/" for e in FOLDER_FORMATS)
        hint = f" ({str(path)!r} is a folder: end it with / for a .glb per individual in it)" if p.is_dir() else ""
        raise ParameterError(f"{name}: got {str(path)!r}, expected a file name ending in {files}, "
                             f"a folder name ending in {folders}, or NAME/ (a folder: a .glb per individual "
                             f"and scene.json){hint}")
    if ext in FOLDER_FORMATS:
        if p.exists() and not p.is_dir():
            raise ParameterError(f"{name}: got {str(path)!r}, which is a file (expected a folder name ending in {ext})")
        from .vat import VAT_MARKER, check_vat_folder

        check_vat_folder(p, name)
        if create and p.is_dir():  # the set is staged inside it: prove that works
            prepare_output(p / VAT_MARKER, name=name)
    elif p.is_dir():
        raise ParameterError(f"{name}: got {str(path)!r}, which is a folder (expected a file name)")
    if ext in USD_FORMATS:
        try:
            from treesway.signals import deferred

            # USD's modules loaded here, whole, with the signals held: a Ctrl-C inside their
            # initialisation printed USD's own warning ("Error occurred postprocessing module
            # pxr.Tf._tf!") beside the one interrupted line; held, it is served once they are in
            with deferred():
                from pxr import Gf, Kind, Sdf, Tf, Usd, UsdGeom, UsdShade, UsdSkel, UsdUtils, Vt  # noqa: F401
        except ImportError:
            raise ParameterError(f"{name}: writing {ext} needs usd-core, which is not installed "
                                 f"(pip install 'treesway[usd]')") from None
        if ext != ".usdz":
            from .shards import check_tree_layer_folder
            from .usd import check_texture_folder

            check_texture_folder(output_target(p, name), name)
            check_tree_layer_folder(output_target(p, name), name)
    if create:
        prepare_output(p, name=name, folder_ok=ext in FOLDER_FORMATS)
    return p, ext


def export(motion: BakedMotion, path: str | os.PathLike, gltf_options=None, progress: bool = False,
           path_name: str = "path", leaf_angles: bool = False) -> ExportResult:
    """Write ``motion`` to ``path``; the format follows the extension (.glb,
    .vat folder, .usda/.usdc/.usdz, .npz or .csv). ``gltf_options``: a
    :class:`~treesway.export.gltf.GltfOptions` (.glb, .vat, USD). ``path_name``:
    how errors name the output (the command line passes ``-o``).
    ``leaf_angles``: a .npz also holds every leaf's flutter angles
    (``leaf_branch``, ``leaf_angles_rad``: 12 bytes a leaf and frame; the
    clip baked with its leaves, ``bake(..., leaves=True)``), as
    ``--leaf-angles``. Returns what was written."""
    p, ext = check_output_path(path, name=path_name)
    leaf_angles = validate.boolean("leaf_angles", leaf_angles)
    if leaf_angles and ext == ".npz" and not motion.has_leaf_angles and motion.model.n_leaf:
        raise ParameterError("leaf_angles: this clip was baked without its leaves (bake(..., leaves=True) "
                             "records what their angles are made of)")
    if gltf_options is not None:
        from .targets import check_target

        check_target(gltf_options.target, ext, gltf_options.compress, rig=gltf_options.rig)
    stats: Any = None
    if ext == GLB_FOLDER:
        raise ParameterError(f"{path_name}: got {str(path)!r}: a folder of one .glb per individual is written by "
                             "the bake itself (treesway.export.save, or treesway export -o NAME/), not from a "
                             "baked clip")
    if ext == ".vat":
        from .vat import write_vat

        stats, size = write_vat(motion, p, gltf_options, path_name=path_name)
        return ExportResult(path=p, format=ext, size_bytes=size, stats=stats)
    if ext in USD_FORMATS:
        from .usd import write_usd

        with atomic_path(p, name=path_name) as tmp:
            stats = write_usd(motion, tmp, gltf_options, final=output_target(p, path_name), path_name=path_name)
        return ExportResult(path=p, format=ext, size_bytes=p.stat().st_size, stats=stats)
    if ext == ".glb":
        from .glb import glb_file_parts

        parts, stats = glb_file_parts(motion, gltf_options, progress=progress)
        if gltf_options is None or gltf_options.compress == "none":
            atomic_write_parts(p, parts, name=path_name)  # the file's pieces, never joined in memory
            return ExportResult(path=p, format=ext, size_bytes=sum(len(x) for x in parts), stats=stats)
        from .compress import check_compress, meshopt

        check_compress(gltf_options.compress, ext)
        data = meshopt(b"".join(parts))
    elif ext == ".npz":
        from .motion import npz_bytes

        data = npz_bytes(motion, leaf_angles=leaf_angles)
    else:
        from .motion import csv_bytes

        data = csv_bytes(motion)
    atomic_write_bytes(p, data, name=path_name)
    return ExportResult(path=p, format=ext, size_bytes=len(data), stats=stats)
