"""Preloaded into the worker processes of the local cluster that
``export --workers`` starts (``distributed.LocalCluster(preload=...)``).

A Ctrl-C at a terminal reaches the whole process group: the worker
processes too, and each printed its own KeyboardInterrupt traceback beside
the command's one line. The command handles the interrupt and closes the
cluster (which stops its workers), so the workers ignore SIGINT."""

from __future__ import annotations

import signal
import threading


def dask_setup(worker) -> None:  # noqa: ARG001 - Dask's preload interface
    """Ignore SIGINT in this worker process (Dask calls this at its start)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
