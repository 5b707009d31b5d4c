"""Signals: SIGINT (Ctrl-C), SIGTERM and SIGHUP stop a command the same way.

The ``treesway`` command installs :func:`handle_signals` around each run: a
signal raises :class:`KeyboardInterrupt` (:class:`Terminated`, a subclass, for
SIGTERM and SIGHUP), so every ``except BaseException`` / ``finally`` that
removes a temporary file runs, whatever the signal.

Some C loops (numpy's string formatting, for one) call the Python signal
handler and then drop the exception it raised, so the signal would be lost.
The handler therefore also records the signal; :func:`check` raises for a
recorded signal, and :mod:`treesway.fileio` calls it before every rename into
place, so an output is never committed after a signal. Long pure-numpy loops
call :func:`check` between chunks to stop promptly.

:func:`deferred` blocks these signals while a set of renames runs, so an
output is either all old or all new; a signal that arrives meanwhile is acted
on right after.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

HANDLED = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))


class Terminated(KeyboardInterrupt):
    """Raised on SIGTERM or SIGHUP: a request to stop, handled like Ctrl-C."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


_received: list[int] = []


def received() -> int | None:
    """The first signal recorded since :func:`handle_signals` began, or None."""
    return _received[0] if _received else None


def _exception(signum: int) -> KeyboardInterrupt:
    return KeyboardInterrupt() if signum == signal.SIGINT else Terminated(signum)


def _handler(signum, frame) -> None:
    _received.append(signum)
    raise _exception(signum)


def check() -> None:
    """Raise KeyboardInterrupt (or Terminated) if a handled signal arrived,
    even one whose exception a C loop swallowed."""
    if _received:
        raise _exception(_received[0])


def exit_status(exc: BaseException) -> int:
    """130 for Ctrl-C, 128 + the signal number for Terminated."""
    return 128 + exc.signum if isinstance(exc, Terminated) else 130


@contextlib.contextmanager
def handle_signals() -> Iterator[None]:
    """Within the block, SIGINT, SIGTERM and SIGHUP raise (see module doc).
    Outside the main thread this does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _received.clear()
    old = {}
    for s in HANDLED:
        with contextlib.suppress(OSError, ValueError):
            if signal.getsignal(s) is not signal.SIG_IGN or s == signal.SIGTERM:
                old[s] = signal.signal(s, _handler)
    try:
        yield
    finally:
        for s, h in old.items():
            with contextlib.suppress(OSError, ValueError, TypeError):
                signal.signal(s, h)
        _received.clear()


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Hold SIGINT, SIGTERM and SIGHUP until the block ends (where the system
    allows it); one that arrived meanwhile is then delivered as usual."""
    mask = getattr(signal, "pthread_sigmask", None)
    if mask is None or threading.current_thread() is not threading.main_thread():
        yield
        return
    old = mask(signal.SIG_BLOCK, HANDLED)
    try:
        yield
    finally:
        mask(signal.SIG_SETMASK, old)
