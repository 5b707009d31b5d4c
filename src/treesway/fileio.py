"""Writing output files safely: one place for every command.

- :func:`prepare_output` creates the output's folder if needed and proves a
  file can be created there *before* any long work starts;
- :func:`atomic_path` yields a temporary path beside the target and renames it
  over the target only when the block succeeds: readers never see a partial
  file, and a failure (or Ctrl-C) leaves nothing behind;
- files get the usual mode (``0666 & ~umask``), not ``mkstemp``'s 0600.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from .validate import ParameterError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def prepare_output(path: str | os.PathLike, name: str = "-o", folder_ok: bool = False) -> Path:
    """Create the parent folder of ``path`` if needed and check that a file
    can be created in it. ``folder_ok``: ``path`` itself may be an existing
    folder (an output that is a folder of files). Raises ParameterError."""
    p = Path(path).expanduser()
    if p.is_dir() and not folder_ok:
        raise ParameterError(f"{name}: {str(path)!r} is a folder, expected a file name")
    parent = p.parent if str(p.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ParameterError(f"{name}: cannot create the folder {str(parent)!r} ({e.strerror or e})") from None
    try:
        fd, probe = tempfile.mkstemp(prefix=".treesway-probe-", dir=parent)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise ParameterError(f"{name}: cannot create a file in {str(parent)!r} ({e.strerror or e})") from None
    if p.exists() and not p.is_dir() and not os.access(p, os.W_OK):
        raise ParameterError(f"{name}: {str(path)!r} exists and is not writable")
    return p


def temp_beside(path: Path, suffix: str = "", folder: bool = False) -> Path:
    """A new temporary file (or folder) next to ``path``, with the usual mode."""
    parent = path.parent if str(path.parent) else Path(".")
    if folder:
        name = tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".partial", dir=parent)
        os.chmod(name, 0o777 & ~_umask())
    else:
        fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".partial{suffix}", dir=parent)
        os.close(fd)
        os.chmod(name, 0o666 & ~_umask())
    return Path(name)


def discard(tmp: Path) -> None:
    """Remove a temporary file or folder, ignoring errors."""
    with contextlib.suppress(OSError):
        if tmp.is_dir():
            shutil.rmtree(tmp)
        else:
            tmp.unlink()


def commit(tmp: Path, path: Path) -> Path:
    """Move a finished temporary file or folder onto ``path``."""
    if tmp.is_dir() and path.is_dir():
        shutil.rmtree(path)
    os.replace(tmp, path)
    return path


def finish(tmp: Path, path: str | os.PathLike, name: str = "-o") -> Path:
    """Commit a finished temporary file or folder onto ``path``; if that fails,
    remove it and raise a one-line ParameterError."""
    p = Path(path)
    try:
        return commit(tmp, p)
    except OSError as e:
        discard(tmp)
        raise ParameterError(f"{name}: cannot write {str(p)!r} ({e.strerror or e})") from None


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = "", folder: bool = False,
                name: str = "-o") -> Iterator[Path]:
    """``with atomic_path(out) as tmp: write(tmp)`` -- ``tmp`` replaces ``out``
    only if the block finishes; otherwise it is removed."""
    p = Path(path)
    tmp = temp_beside(p, suffix or p.suffix, folder=folder)
    try:
        yield tmp
    except OSError as e:
        discard(tmp)
        raise ParameterError(f"{name}: cannot write {str(p)!r} ({e.strerror or e})") from None
    except BaseException:
        discard(tmp)
        raise
    finish(tmp, p, name)


def atomic_write_bytes(path: str | os.PathLike, data: bytes, name: str = "-o") -> Path:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path, name=name) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
    return Path(path)
