"""Writing an export: pick the format from the extension, write atomically
(through :mod:`treesway.fileio`)."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from treesway.fileio import atomic_write_bytes, prepare_output
from treesway.validate import ParameterError

from .motion import BakedMotion

FORMATS = {".glb": "binary glTF 2.0", ".npz": "NumPy motion table", ".csv": "CSV motion table"}


@dataclass
class ExportResult:
    """Attributes: ``path``, ``format`` (the extension), ``size_bytes``, ``stats``
    (a :class:`~treesway.export.gltf.GltfStats` for .glb, else None)."""

    path: Path
    format: str
    size_bytes: int
    stats: Any = field(default=None)


def check_output_path(path: str | os.PathLike, name: str = "-o", create: bool = True) -> tuple[Path, str]:
    """The output path and its format; a ParameterError for an unknown
    extension, a folder, or a place where no file can be created, so a
    command can fail before it simulates anything. ``create``: create the
    missing parent folders and prove with a real (temporary) file that the
    output can be written there (see :func:`treesway.fileio.prepare_output`);
    ``False`` checks the name only."""
    p = Path(path).expanduser()
    ext = p.suffix.lower()
    if ext not in FORMATS:
        allowed = ", ".join(FORMATS)
        raise ParameterError(f"{name}: got {str(path)!r}, expected a file name ending in {allowed}")
    if p.is_dir():
        raise ParameterError(f"{name}: got {str(path)!r}, which is a folder (expected a file name)")
    if create:
        prepare_output(p, name=name)
    return p, ext


def export(motion: BakedMotion, path: str | os.PathLike, gltf_options=None, progress: bool = False) -> ExportResult:
    """Write ``motion`` to ``path``; the format follows the extension (.glb,
    .npz or .csv). ``gltf_options``: a :class:`~treesway.export.gltf.GltfOptions`
    (.glb only). Returns what was written."""
    p, ext = check_output_path(path)
    stats = None
    if ext == ".glb":
        from .gltf import glb_bytes

        data, stats = glb_bytes(motion, gltf_options, progress=progress)
    elif ext == ".npz":
        from .motion import npz_bytes

        data = npz_bytes(motion)
    else:
        from .motion import csv_bytes

        data = csv_bytes(motion)
    atomic_write_bytes(p, data)
    return ExportResult(path=p, format=ext, size_bytes=len(data), stats=stats)
