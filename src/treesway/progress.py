"""Progress of long work, on a terminal and off one.

:func:`bar` is what every long loop of treesway reports through (render,
simulate, the bake of an export, analyze, a forest growing). On a terminal
(stderr a tty) it is a tqdm bar that is erased when the work is done. Off a
terminal -- a log file, a pipe, CI, ``nohup``, a notebook's captured stderr --
a bar would be a stream of carriage returns, so it prints plain lines
instead, on stderr:

- a start line once the work has run :data:`START_AFTER_S` (so a run shorter
  than that prints nothing, and an error stays its one line),
- a progress line at most every :data:`INTERVAL_S`, at the next step after it::

      render: 120/300 frames, 40 %, 12 s, about 18 s left

  (the time left at the pace since the first step: a first step that waited
  for numba to compile does not set it; no estimate before the second),

- and a last line when the work is done, if a line was printed before.

``enabled=False`` prints nothing either way.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections.abc import Iterable, Iterator
from typing import Any

START_AFTER_S = 1.0
"""Off a terminal, the start line is printed once the work has run this long, s."""
INTERVAL_S = 5.0
"""Off a terminal, at most one progress line this often, s."""


def human(seconds: float) -> str:
    """``seconds`` as a short duration: 40 s, 12 min, 3.5 h, 20 days."""
    if not math.isfinite(seconds):
        return "forever"
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    if seconds < 172800:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.3g} days"


def is_terminal(stream: Any = None) -> bool:
    """Whether ``stream`` (default: ``sys.stderr``) is a terminal."""
    s = sys.stderr if stream is None else stream
    try:
        return bool(s.isatty())
    except (AttributeError, ValueError, OSError):  # closed, or not a file
        return False


def bar(iterable: Iterable | None = None, *, total: int | None = None, desc: str = "", unit: str = "it",
        enabled: bool = True, start: str | None = None, **tqdm_kw: Any) -> Any:
    """A progress bar over ``iterable`` or ``total`` steps: a tqdm bar on a
    terminal, :class:`Lines` off one (see the module docstring), and one that
    shows nothing when not ``enabled``. Use it as tqdm: iterate it, or
    ``update(n)`` and ``close()`` (or ``with``); ``set_description(text)``.
    ``start``: off a terminal, this start line at once instead of the
    delayed one (for work whose steps are long)."""
    if enabled and is_terminal():
        from tqdm import tqdm

        tqdm_kw.setdefault("leave", False)
        return tqdm(iterable, total=total, desc=desc, unit=unit, file=sys.stderr, **tqdm_kw)
    return Lines(iterable, total=total, desc=desc, unit=unit, enabled=enabled, start=start)


class Lines:
    """Plain progress lines on stderr (see the module docstring); the
    subset of tqdm's interface treesway uses."""

    def __init__(self, iterable: Iterable | None = None, total: int | None = None, desc: str = "", unit: str = "it",
                 enabled: bool = True, start: str | None = None):
        self.iterable = iterable
        if total is None and iterable is not None and hasattr(iterable, "__len__"):
            total = len(iterable)  # type: ignore[arg-type]
        self.total = total
        self.desc = desc
        self.unit = unit
        self.n = 0
        self.enabled = enabled
        self._t0 = time.perf_counter()
        self._last = self._t0
        self._said = False
        self._closed = False
        self._lock = threading.Lock()
        self._timer: threading.Timer | None = None
        self._started = False
        # the first step's time and count: the estimate of the time left counts from there, so that what came
        # before it (numba compiling, a forest growing) is not taken for the pace of the steps
        self._t1: float | None = None
        self._n1 = 0
        if enabled and start is not None:
            self._say(start)
            self._started = True
        elif enabled:
            self._timer = threading.Timer(START_AFTER_S, self._start_line)
            self._timer.daemon = True
            self._timer.start()

    # tqdm's interface --------------------------------------------------------

    def __iter__(self) -> Iterator:
        if self.iterable is None:
            raise TypeError("progress: nothing to iterate (give an iterable)")
        try:
            for x in self.iterable:
                yield x
                self.update(1)
        finally:
            self.close()

    def __enter__(self) -> Lines:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def set_description(self, desc: str, refresh: bool = True) -> None:
        self.desc = desc

    def update(self, n: int = 1) -> None:
        self.n += n
        if self._t1 is None:
            self._t1, self._n1 = time.perf_counter(), self.n
        if not self.enabled:
            return
        if self.total and self.n >= self.total:
            return  # the last line is close()'s
        now = time.perf_counter()
        if not self._started and now - self._t0 >= START_AFTER_S:
            self._start_line()  # here when the timer's thread has not had its turn yet
        elif self._started and now - self._last >= INTERVAL_S:
            with self._lock:
                if not self._closed:
                    self._say(self.line(now))
                    self._last = now

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
            if self._timer is not None:
                self._timer.cancel()
            if self._said and (self.total is None or self.n >= self.total):
                self._say(self.line(time.perf_counter(), done=True))

    # the lines ---------------------------------------------------------------

    def _units(self, n: int | float) -> str:
        return self.unit if n == 1 or self.unit.endswith("s") else f"{self.unit}s"

    def line(self, now: float, done: bool = False) -> str:
        """The progress line at ``now`` (``time.perf_counter()``)."""
        el = now - self._t0
        head = f"{self.desc}: " if self.desc else ""
        if self.total:
            frac = min(self.n / self.total, 1.0)
            text = f"{head}{self.n}/{self.total} {self._units(self.total)}, {100 * frac:.0f} %, {el:.0f} s"
            if done:
                return text + ", done"
            if self._t1 is not None and self._n1 < self.n < self.total:  # the pace since the first step
                text += f", about {human((now - self._t1) * (self.total - self.n) / (self.n - self._n1))} left"
            return text
        return f"{head}{self.n} {self._units(self.n)}, {el:.0f} s" + (", done" if done else "")

    def _start_line(self) -> None:
        with self._lock:
            if self._closed or self._started:
                return
            self._started = True
            what = f"{self.total} {self._units(self.total)}" if self.total else "started"
            self._say(f"{self.desc}: {what} ..." if self.desc else f"{what} ...")
            self._last = time.perf_counter()

    def _say(self, text: str) -> None:
        self._said = True
        _stderr_line(text)


def _stderr_line(text: str) -> None:
    """``text`` as a line on stderr, flushed; nothing when stderr is closed or
    gone (progress and notes are not worth an error: the work goes on)."""
    try:
        print(text, file=sys.stderr, flush=True)
    except (OSError, ValueError):
        pass


_NOTES: dict[str, Any] = {"who": None, "quiet": False}


def command_notes(who: str | None = None, quiet: bool = False) -> None:
    """Set by the command line around one command: the one-time notes of the
    library (:func:`note`: the compile lines) then read ``treesway CMD:
    note: ...`` like the command's own notes, and ``quiet`` (``--quiet``)
    silences them. ``command_notes()`` puts the library's default back."""
    _NOTES["who"], _NOTES["quiet"] = who, bool(quiet)


def note(text: str) -> None:
    """Print a one-time note of the library on stderr (a first run's compile
    line): as is from Python, prefixed by the command under the command line
    (:func:`command_notes`), nothing under ``--quiet``."""
    if _NOTES["quiet"]:
        return
    who = _NOTES["who"]
    _stderr_line(f"treesway {who}: note: {text}" if who else text)


def kernels_cached(dispatchers: Iterable[Any]) -> bool | None:
    """Whether numba's on-disk cache holds this version of every one of
    ``dispatchers`` (numba ``njit`` functions), so that a first run loads
    them instead of compiling: what the compile lines say (the scene's
    kernels, the generator's). None: cannot tell (another numba's internals)."""
    try:
        return all(bool(d._cache._cache_file._load_index()) for d in dispatchers)  # numba's cache index
    except Exception:
        return None
