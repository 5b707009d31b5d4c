"""Writing an export: pick the format from the extension, write atomically."""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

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


def check_output_path(path: str | os.PathLike, name: str = "-o") -> tuple[Path, str]:
    """The output path and its format; a ParameterError for an unknown
    extension or a folder that does not exist or cannot be written, so a
    command can fail before it simulates anything."""
    p = Path(path)
    ext = p.suffix.lower()
    if ext not in FORMATS:
        allowed = ", ".join(FORMATS)
        raise ParameterError(f"{name}: got {str(path)!r}, expected a file name ending in {allowed}")
    if p.is_dir():
        raise ParameterError(f"{name}: got {str(path)!r}, which is a folder (expected a file name)")
    folder = p.parent if str(p.parent) else Path(".")
    if not folder.is_dir():
        raise ParameterError(f"{name}: got {str(path)!r}, but the folder {str(folder)!r} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ParameterError(f"{name}: got {str(path)!r}, but the folder {str(folder)!r} is not writable")
    if p.exists() and not os.access(p, os.W_OK):
        raise ParameterError(f"{name}: got {str(path)!r}, an existing file that is not writable")
    return p, ext


def atomic_write(path: Path, data: bytes, name: str = "-o") -> None:
    """Write ``data`` to a temporary file next to ``path``, then rename it over
    ``path``: readers never see a partial file, and a failure leaves none."""
    folder = path.parent if str(path.parent) else Path(".")
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
        tmp = None
    except OSError as e:
        raise ParameterError(f"{name}: cannot write {str(path)!r}: {e.strerror or e}") from None
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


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
    atomic_write(p, data)
    return ExportResult(path=p, format=ext, size_bytes=len(data), stats=stats)
