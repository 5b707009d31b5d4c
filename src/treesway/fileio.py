"""Writing output files safely: one place for every command.

- :func:`prepare_output` creates the output's folder if needed and proves a
  file can be created there *before* any long work starts;
- :func:`atomic_path` yields a temporary path beside the target and renames it
  over the target only when the block succeeds: readers never see a partial
  file, and a failure (or Ctrl-C, SIGTERM) leaves nothing behind;
- :class:`FileSet` writes a *set* of files (a folder of PNG frames, the
  outputs of ``analyze``) into a hidden temporary folder and installs them
  all at once, replacing only the files an earlier set listed in its marker
  file (a file of the same name that no marker lists is the user's: refused,
  :func:`check_set_folder`); the user's other files in the folder are never
  touched, and an error puts the old set back;
- nothing here ever deletes a file or folder it did not create: a folder is
  never replaced by another (:func:`commit` refuses a non-empty one);
- files get the usual mode (``0666 & ~umask``), not ``mkstemp``'s 0600;
- an output name that is a device, a FIFO or a socket (or a symbolic link to
  one), a dangling symbolic link or a loop of links is refused
  (:func:`output_target`): renaming over it would replace the node or the
  user's link; a symbolic link to a regular file is followed, so the file it
  points to is replaced (atomically, beside itself) and the link stays.

Before each rename into place, a signal that arrived (even one a C loop
swallowed, see :mod:`treesway.signals`) stops the commit; the renames
themselves run with the signals held, so an output is all old or all new.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import re
import shutil
import stat
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

from . import signals
from .validate import ParameterError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _node_kind(mode: int) -> str | None:
    """What a file mode is when it is neither a regular file nor a folder."""
    for test, kind in ((stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return kind
    return None


def output_target(path: str | os.PathLike, name: str = "-o") -> Path:
    """The file that writing the output ``path`` replaces: ``path`` itself,
    or -- where ``path`` is a symbolic link to a regular file (or a folder) --
    the file it points to, so that the link stays. Raises ParameterError for
    a dangling link, a loop of links, and a device, FIFO or socket (named
    directly or through a link): an output is a new file renamed into place,
    which would replace the node itself."""
    p = Path(path)
    try:
        st = os.lstat(p)
    except OSError:  # nothing there (or it cannot be looked at): writing says why
        return p
    real = p
    if stat.S_ISLNK(st.st_mode):
        try:
            real = Path(os.path.realpath(p, strict=True))
            st = os.stat(real)
        except OSError as e:
            if e.errno == errno.ELOOP:
                raise ParameterError(f"{name}: {str(path)!r} is a symbolic link that leads back to itself "
                                     "(a loop); not replacing it") from None
            try:
                dest = os.readlink(p)
            except OSError:
                dest = "?"
            raise ParameterError(f"{name}: {str(path)!r} is a symbolic link to {dest!r}, which does not exist; "
                                 "not replacing the link (remove it, or name the file itself)") from None
    kind = _node_kind(st.st_mode)
    if kind is not None:
        via = f" (through a symbolic link to {str(real)!r})" if real is not p else ""
        raise ParameterError(f"{name}: {str(path)!r} is {kind}{via}; treesway writes a new file and renames it "
                             "into place, which would replace it: name a regular file")
    return real


_MADE: list[Path] = []
"""The folders :func:`prepare_output` created in this process, in the order
made (only paths without ``..``: one that names a folder through ``..`` may
be a folder that was there before)."""


def _make_folders(parent: Path) -> None:
    """``parent.mkdir(parents=True, exist_ok=True)``, recording in
    :data:`_MADE` each folder it created."""
    missing = []
    q = parent
    while str(q) not in ("", ".", q.anchor) and not q.exists():
        missing.append(q)
        q = q.parent
    parent.mkdir(parents=True, exist_ok=True)
    _MADE.extend(m.absolute() for m in reversed(missing) if ".." not in m.parts and m.is_dir())


def made_folders_mark() -> int:
    """Where :data:`_MADE` stands now: :func:`remove_made_folders` from here
    leaves the folders made before (a command's, not the library's calls
    before it in the same process)."""
    return len(_MADE)


def remove_made_folders(since: int = 0) -> list[Path]:
    """Remove the folders :func:`prepare_output` created in this process
    since the mark ``since`` (:func:`made_folders_mark`) that are empty now
    (nothing was written into them: a command that failed or was
    interrupted, or an output named through ``a/../``), deepest first; the
    command line calls it as it ends, from its start's mark. Absolute
    paths: a change of the working folder meanwhile does not redirect it.
    Returns those removed."""
    removed = []
    while len(_MADE) > since:
        q = _MADE.pop()
        with contextlib.suppress(OSError):
            q.rmdir()  # only an empty folder goes
            removed.append(q)
    return removed


def prepare_output(path: str | os.PathLike, name: str = "-o", folder_ok: bool = False) -> Path:
    """Create the parent folder of ``path`` if needed and check that a file
    can be created in it. ``folder_ok``: ``path`` itself may be an existing
    folder (an output that is a folder of files). Raises ParameterError."""
    p = Path(path).expanduser()
    if p.is_dir() and not folder_ok:
        raise ParameterError(f"{name}: {str(path)!r} is a folder, expected a file name")
    real = output_target(p, name)
    parent = real.parent if str(real.parent) else Path(".")
    try:
        _make_folders(parent)
    except OSError as e:
        blocked = next((q for q in (parent, *parent.parents) if q.exists() and not q.is_dir()), None)
        if blocked is not None:  # a file where a folder of the path would go
            raise ParameterError(f"{name}: cannot create the folder {str(parent)!r}: {str(blocked)!r} is a file, "
                                 "not a folder") from None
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


def _left_file(name: str) -> re.Pattern:
    """The temporary files :func:`temp_beside` makes for the output ``name``:
    ``.NAME.pPID-XXXXXXXX.partial[SUFFIX]``, the writer's process id in it."""
    return re.compile(re.escape(f".{name}.p") + r"(\d+)-[^/.]+\.partial(\.[^/]*)?")


def recover_file(path: str | os.PathLike, name: str = "-o") -> str | None:
    """Remove the temporary files (:func:`temp_beside`) that a killed run
    (SIGKILL, the OOM killer, power loss) left beside the output ``path``:
    those of a process that no longer runs; another writer's, still running,
    stay. The output itself was never touched. Returns one line saying what
    was removed, or None if nothing was left."""
    try:
        real = output_target(path, name)
    except ParameterError:
        return None  # refused where it is checked, in its own words
    parent = real.parent if str(real.parent) else Path(".")
    pattern = _left_file(real.name)
    try:
        entries = sorted(os.listdir(parent))
    except OSError:
        return None
    removed = []
    for entry in entries:
        m = pattern.fullmatch(entry)
        left = parent / entry
        if m is None or left.is_symlink() or not left.is_file() or _pid_alive(int(m.group(1))):
            continue
        with contextlib.suppress(FileNotFoundError):
            left.unlink()
            removed.append(entry)
    if not removed:
        return None
    what = f"its unfinished temporary file {removed[0]!r}" if len(removed) == 1 else \
        f"{len(removed)} unfinished temporary files ({removed[0]!r}, ...)"
    return f"{name}: {str(path)!r}: an earlier run was killed while writing it; removed {what} (the earlier " \
        "file was never touched)"


def temp_beside(path: Path, suffix: str = "", folder: bool = False, name: str = "-o") -> Path:
    """A new temporary file (or folder) next to the file that writing ``path``
    replaces (:func:`output_target`), with the usual mode. Its name holds this
    process's id, ``.NAME.pPID-XXXXXXXX.partial[SUFFIX]``, so that after a
    kill the next writer of ``path`` removes it (:func:`recover_file`, run
    here too) and leaves a running writer's alone."""
    given = path
    path = output_target(path, name)
    parent = path.parent if str(path.parent) else Path(".")
    pid = f"p{os.getpid()}-"
    if not folder:
        recover_file(path, name)
    try:
        if folder:
            tmp = tempfile.mkdtemp(prefix=f".{path.name}.{pid}", suffix=".partial", dir=parent)
            os.chmod(tmp, 0o777 & ~_umask())
        else:
            fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.{pid}", suffix=f".partial{suffix}", dir=parent)
            os.close(fd)
            os.chmod(tmp, 0o666 & ~_umask())
    except OSError as e:  # the disk filled since the probe: name the output, not the temporary
        raise ParameterError(f"{name}: cannot write {str(given)!r} ({e.strerror or e})") from None
    return Path(tmp)


def discard(tmp: Path) -> None:
    """Remove a temporary file or folder, ignoring errors."""
    with contextlib.suppress(OSError):
        if tmp.is_dir():
            shutil.rmtree(tmp)
        else:
            tmp.unlink()


def commit(tmp: Path, path: Path, name: str = "-o") -> Path:
    """Move a finished temporary file or folder onto ``path`` (a rename). A
    file replaces a file (through a symbolic link: the file it points to); a
    folder only takes the place of nothing or of an empty folder: an existing
    folder with anything in it is never removed (OSError). A device, FIFO,
    socket, dangling link or loop of links there is never replaced
    (ParameterError, checked again now: it may have appeared meanwhile).
    Stops (KeyboardInterrupt) if a signal arrived."""
    with signals.deferred():
        signals.check()
        real = output_target(path, name)
        if tmp.is_dir() and real.is_dir() and any(real.iterdir()):
            raise OSError(39, "the folder exists and is not empty", str(path))
        os.replace(tmp, real)
    return path


def finish(tmp: Path, path: str | os.PathLike, name: str = "-o") -> Path:
    """Commit a finished temporary file or folder onto ``path``; if that fails,
    remove it and raise a one-line ParameterError."""
    p = Path(path)
    try:
        return commit(tmp, p, name)
    except OSError as e:
        discard(tmp)
        raise ParameterError(f"{name}: cannot write {str(p)!r} ({e.strerror or e})") from None
    except BaseException:  # a signal: nothing was renamed
        discard(tmp)
        raise


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = "", folder: bool = False,
                name: str = "-o") -> Iterator[Path]:
    """``with atomic_path(out) as tmp: write(tmp)`` -- ``tmp`` replaces ``out``
    only if the block finishes; otherwise it is removed."""
    p = Path(path)
    tmp = temp_beside(p, suffix or p.suffix, folder=folder, name=name)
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
    return atomic_write_parts(path, [data], name=name)


def atomic_write_parts(path: str | os.PathLike, parts, name: str = "-o") -> Path:
    """Write the byte strings ``parts`` one after another to ``path``
    atomically (a large file from its pieces, never joined in memory)."""
    with atomic_path(path, name=name) as tmp:
        with open(tmp, "wb") as f:
            for part in parts:
                f.write(part)
            f.flush()
            os.fsync(f.fileno())
    return Path(path)


def write_new_numbered(folder: str | os.PathLike, template: str, start: int, data: bytes,
                       tries: int = 100_000) -> tuple[Path, int]:
    """Write ``data`` to ``folder / template.format(n)`` for the first
    ``n >= start`` whose name is free, and return (that path, ``n``). Never
    replaces anything: the name is claimed with an exclusive create
    (``O_CREAT | O_EXCL``, which also refuses a symbolic link, even a dangling
    one), so a file made meanwhile by someone else is skipped too; the content
    is then written to a temporary file and renamed onto the claimed (empty)
    name, so it appears whole. OSError if it cannot be written."""
    d = Path(folder)
    d.mkdir(parents=True, exist_ok=True)
    for n in range(start, start + tries):
        path = d / template.format(n)
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        tmp: Path | None = None
        try:
            tmp = temp_beside(path, path.suffix)
            with open(tmp, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except BaseException:
            if tmp is not None:
                discard(tmp)
            with contextlib.suppress(OSError):
                path.unlink()
            raise
        return path, n
    raise OSError(errno.EEXIST, f"every name from {template.format(start)} on is taken", str(d))


# ---------------------------------------------------------------------------
# sets of files
# ---------------------------------------------------------------------------


def read_marker(folder: Path, marker: str, owned: str) -> list[str] | None:
    """The file names an earlier :class:`FileSet` listed in ``folder/marker``
    that match the regular expression ``owned`` (plain names only, never a
    path), or None if there is no readable marker."""
    try:
        data = json.loads((folder / marker).read_text("utf-8"))
        files = data["files"]
    except (OSError, ValueError, TypeError, KeyError, RecursionError):
        return None
    if not isinstance(files, list):
        return None
    return [f for f in files if isinstance(f, str) and os.path.basename(f) == f and re.fullmatch(owned, f)]


PLAN = ".plan"
"""The file in a set's temporary folder that lists, once the set is complete,
the moves that install it (JSON ``{"names", "remove"}``)."""


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return True
    return True


def _move_in(work: Path, folder: Path, names: list[str], remove: list[str]) -> None:
    """The moves of a committed set, from its folder ``work``: the old files
    of ``names`` and ``remove`` into ``work/.old``, then the new ones from
    ``work`` into ``folder``. Idempotent: run again after a kill, it does
    only what is left (a new file already moved in is not in ``work``)."""
    backup = work / ".old"
    backup.mkdir(exist_ok=True)
    for n in dict.fromkeys([*names, *remove]):
        if n in names and not os.path.lexists(work / n):
            continue  # moved in already: what is in the folder is the new file
        if os.path.lexists(folder / n) and not os.path.lexists(backup / n):
            os.replace(folder / n, backup / n)
    for n in names:
        if os.path.lexists(work / n):
            os.replace(work / n, folder / n)


def replace_files(src: Path, folder: Path, names: list[str], remove: Iterable[str] = (), name: str = "-o") -> None:
    """Move the files ``names`` from the temporary folder ``src`` (on the same
    file system) into ``folder``, replacing files of those names, and take away
    ``remove`` (files of an earlier set): all or nothing. The old files are
    first moved into ``src``; on any error (or a signal) everything moved is
    put back and the error raised. Signals are held meanwhile. ``src`` is
    removed at the end.

    Against a kill that cannot be caught (SIGKILL, power loss): the plan of
    the moves is written into ``src`` and ``src`` renamed from
    ``*.partial`` to ``*.commit`` before the first move; from then on the set
    is complete, and :func:`recover_sets` on the next run finishes the moves
    that a kill left undone. Before that rename the old set is untouched and
    the next run just removes the unfinished ``*.partial`` folder."""
    remove = list(remove)
    with signals.deferred():
        try:
            signals.check()
            for n in dict.fromkeys([*names, *remove]):  # each once, in order
                if (folder / n).is_dir() and not (folder / n).is_symlink():
                    raise ParameterError(f"{name}: {str(folder / n)!r} is a folder; it would not be replaced")
                with contextlib.suppress(OSError):
                    kind = _node_kind(os.lstat(folder / n).st_mode)
                    if kind is not None:
                        raise ParameterError(f"{name}: {str(folder / n)!r} is {kind}; it would not be replaced")
            with open(src / PLAN, "w", encoding="utf-8") as f:
                json.dump({"names": names, "remove": remove}, f)
                f.flush()
                os.fsync(f.fileno())
            work = src.with_name(src.name.removesuffix(".partial") + ".commit")
            os.rename(src, work)  # the point of no return: the new set is whole in `work`
            src = work
            backup = src / ".old"
            backup.mkdir()
            moved_old: list[str] = []
            moved_new: list[str] = []
            try:
                for n in dict.fromkeys([*names, *remove]):
                    if os.path.lexists(folder / n):
                        os.replace(folder / n, backup / n)
                        moved_old.append(n)
                for n in names:
                    os.replace(src / n, folder / n)
                    moved_new.append(n)
            except BaseException:
                for n in reversed(moved_new):
                    with contextlib.suppress(OSError):
                        os.replace(folder / n, src / n)
                for n in reversed(moved_old):
                    with contextlib.suppress(OSError):
                        os.replace(backup / n, folder / n)
                raise
        except OSError as e:
            discard(src)
            raise ParameterError(f"{name}: cannot write into {str(folder)!r} ({e.strerror or e}); "
                                 "the earlier files are kept") from None
        except BaseException:
            discard(src)
            raise
    discard(src)


_LEFT_INSIDE = re.compile(r"\.treesway-p(\d+)-[^/]*\.(partial|commit)")


def _left_beside(folder: Path) -> re.Pattern:
    return re.compile(re.escape(f".{folder.name}.p") + r"(\d+)-[^/]*\.partial")


def recover_sets(folder: str | os.PathLike, name: str = "-o") -> str | None:
    """Clean up after a run that was killed (SIGKILL, power loss) while it
    wrote a set (:class:`FileSet`) into ``folder``: an unfinished temporary
    folder (``*.partial``, inside ``folder`` or beside it) of a process that
    no longer runs is removed -- the old set was never touched -- and a set
    whose moves had begun (``*.commit``) is installed whole. Returns one line
    saying what was done, or None if nothing was left."""
    p = Path(str(folder).rstrip("/" + os.sep) or str(folder)).expanduser()
    removed = finished = 0
    places: list[tuple[Path, re.Pattern]] = [(p.parent if str(p.parent) else Path("."), _left_beside(p))]
    if p.is_dir() and not p.is_symlink():
        places.append((p, _LEFT_INSIDE))
    for where, pattern in places:
        try:
            entries = sorted(os.listdir(where))
        except OSError:
            continue
        for entry in entries:
            m = pattern.fullmatch(entry)
            left = where / entry
            if m is None or not left.is_dir() or left.is_symlink() or _pid_alive(int(m.group(1))):
                continue
            if entry.endswith(".commit"):
                try:
                    plan = json.loads((left / PLAN).read_text("utf-8"))
                    names = [n for n in plan["names"] if isinstance(n, str) and os.path.basename(n) == n]
                    old = [n for n in plan["remove"] if isinstance(n, str) and os.path.basename(n) == n]
                    _move_in(left, p, names, old)
                except (OSError, ValueError, TypeError, KeyError) as e:
                    raise ParameterError(f"{name}: {str(left)!r} holds a set an interrupted run began to move "
                                         f"into {str(folder)!r}, and it cannot be finished "
                                         f"({getattr(e, 'strerror', None) or e}); look at it and remove it") from None
                discard(left)
                finished += 1
            else:
                discard(left)
                removed += 1
    if not (removed or finished):
        return None
    said = []
    if finished:
        said.append("finished moving in the new files a killed run had left half moved")
    if removed:
        said.append(f"removed {removed} unfinished temporary folder{'s' if removed > 1 else ''} "
                    "(the earlier files were never touched)")
    return f"{name}: {str(folder)!r}: an earlier run was killed while writing it; " + " and ".join(said)


def check_set_folder(folder: str | os.PathLike, marker: str, owned: str, names: Iterable[str],
                     name: str = "-o") -> None:
    """Refuse (ParameterError) to write the files ``names`` into ``folder``
    where a file of one of those names is there and the marker of an earlier
    set does not list it: that file is the user's, not treesway's."""
    p = Path(folder)
    recover_sets(p, name)  # a set a killed run left half moved in is finished first
    if not p.is_dir():
        return
    listed = read_marker(p, marker, owned)
    theirs = [n for n in dict.fromkeys(names) if os.path.lexists(p / n) and n not in (listed or [])]
    if theirs:
        why = f"no {marker} marker is there" if listed is None else f"its {marker} marker does not list them"
        shown = ", ".join(theirs[:5]) + (f" and {len(theirs) - 5} more" if len(theirs) > 5 else "")
        raise ParameterError(f"{name}: {str(folder)!r} holds {shown}, which treesway did not write ({why}); "
                             "not replacing them: give a new folder or move them away")


class FileSet:
    """A set of files written together into ``folder``: each file goes into a
    hidden temporary folder (:meth:`path`, :meth:`write_bytes`), and
    :meth:`commit` installs the whole set at once with a marker file
    ``marker`` that lists it. A later set replaces the files of the same
    names and removes those the marker of the earlier set lists (matching the
    regular expression ``owned``); every other file in the folder stays, and
    a file of one of the set's names that the marker does not list is never
    replaced (ParameterError at :meth:`commit`).

    If ``folder`` does not exist yet, the temporary folder is made beside it
    and renamed into place; otherwise it is made inside it (the same file
    system, so every move is a rename). :meth:`discard` (or an exception in a
    ``with`` block) removes the temporary folder and leaves the old set as it
    was."""

    def __init__(self, folder: str | os.PathLike, marker: str, owned: str, kind: str, name: str = "-o"):
        self.folder = Path(str(folder).rstrip("/" + os.sep) or str(folder))
        self.marker, self.owned, self.kind, self.name = marker, owned, kind, name
        self.names: list[str] = []
        recover_sets(self.folder, name)  # what a killed run left here
        self._inside = self.folder.is_dir()
        pid = f"p{os.getpid()}-"  # whose it is: recover_sets removes it once that process is gone
        try:
            if self._inside:
                d = tempfile.mkdtemp(prefix=f".treesway-{pid}", suffix=".partial", dir=self.folder)
            else:
                parent = self.folder.parent if str(self.folder.parent) else Path(".")
                d = tempfile.mkdtemp(prefix=f".{self.folder.name}.{pid}", suffix=".partial", dir=parent)
            os.chmod(d, 0o777 & ~_umask())
        except OSError as e:
            raise ParameterError(f"{name}: cannot write {str(self.folder)!r} ({e.strerror or e})") from None
        self.tmp = Path(d)

    def path(self, fname: str) -> Path:
        """Where to write the file ``fname`` of the set (a plain name)."""
        if os.path.basename(fname) != fname or fname in (self.marker, PLAN, ".old", "", ".", ".."):
            raise ValueError(f"not a plain file name: {fname!r}")
        if fname not in self.names:
            self.names.append(fname)
        return self.tmp / fname

    def write_bytes(self, fname: str, data: bytes) -> Path:
        with open(self.path(fname), "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        return self.folder / fname

    def commit(self) -> Path:
        """Install the set; raises ParameterError (old set kept) on failure."""
        try:
            with open(self.tmp / self.marker, "w", encoding="utf-8") as f:
                json.dump({"format": self.kind, "files": self.names}, f)
                f.write("\n")
        except OSError as e:
            self.discard()
            raise ParameterError(f"{self.name}: cannot write {str(self.folder)!r} ({e.strerror or e})") from None
        for fname in (self.marker, *self.names):
            os.chmod(self.tmp / fname, 0o666 & ~_umask())
        if not self._inside and not os.path.lexists(self.folder):
            return finish(self.tmp, self.folder, self.name)
        try:
            check_set_folder(self.folder, self.marker, self.owned, self.names, self.name)
        except ParameterError:
            self.discard()
            raise
        old = read_marker(self.folder, self.marker, self.owned) or []
        replace_files(self.tmp, self.folder, [*self.names, self.marker],
                      remove=[f for f in old if f not in self.names], name=self.name)
        return self.folder

    def discard(self) -> None:
        discard(self.tmp)

    def __enter__(self) -> FileSet:
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            self.discard()
            if isinstance(exc, OSError):  # a full disk while writing a member: name the set, not the temporary
                raise ParameterError(f"{self.name}: cannot write {str(self.folder)!r} ({exc.strerror or exc}); "
                                     "nothing was changed") from None
        return False


def check_side_folder(d: Path, owner, what: str, marker: str, names: str, name: str = "-o") -> None:
    """A folder ``d`` that holds ``what`` of the file ``owner`` (its textures,
    its tree layers) must be absent, empty or one treesway wrote (``marker``
    in it, listing ``names``); otherwise ParameterError naming ``name``."""
    if os.path.lexists(d) and not d.is_dir():
        raise ParameterError(f"{name}: {str(d)!r}, where the {what} of {str(owner)!r} go, is not a folder; "
                             "not replacing it")
    if not d.is_dir():
        return
    try:
        empty = not any(d.iterdir())
    except OSError as e:
        raise ParameterError(f"{name}: cannot read the folder {str(d)!r} ({e.strerror or e})") from None
    if not empty and read_marker(d, marker, names) is None:
        raise ParameterError(f"{name}: {str(d)!r}, where the {what} of {str(owner)!r} go, is a folder that "
                             f"treesway did not write (no {marker} marker in it); not writing into it")
