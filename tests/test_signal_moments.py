"""A signal at any moment of a command, the last ones included, is one line.

The ``treesway`` program is run in a subprocess and sends itself the signal
at a chosen moment -- just after the output is renamed into place, just after
the ``wrote`` line, after ``main`` returned, in an ``atexit`` callback, while
the interpreter joins a thread at exit -- so the moments are exact however
loaded the machine is. Whatever the moment, the command either finished
(exit 0, no line) or stopped with exactly one line and 130 (143 for SIGTERM):
never a death by the signal (-2, -15) or a traceback.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(os.name != "posix", reason="POSIX signals")

SRC = str(Path(__file__).resolve().parents[1] / "src")

EXPORT = ["export", "--preset", "small", "--seconds", "0.2", "--warmup", "0", "-o", "x.glb"]
ANALYZE = ["analyze", "--preset", "small", "--seconds", "1", "--warmup", "0", "--seeds", "1", "--dt", "0.05",
           "--no-calm", "--no-progress", "-o", "out"]

_SIGNAL_AT = """
import atexit, os, signal, sys, threading, time
moment, sig = sys.argv[1], getattr(signal, sys.argv[2])
sys.argv = ["treesway", *sys.argv[3:]]

def kill():
    os.kill(os.getpid(), sig)
    time.sleep(0.5)  # the handler runs here, or the process is gone

if moment == "last-atexit":
    atexit.register(kill)  # registered before main's: runs after every other callback
if moment == "renamed":
    import treesway.fileio as fileio
    real_commit = fileio.commit
    def commit(*a, **k):
        out = real_commit(*a, **k)
        kill()
        return out
    fileio.commit = commit
if moment == "wrote":
    class Out:
        def __init__(self, stream):
            self.stream = stream
        def write(self, text):
            n = self.stream.write(text)
            if text.startswith("wrote"):
                self.stream.flush()
                kill()
            return n
        def __getattr__(self, name):
            return getattr(self.stream, name)
    sys.stdout = Out(sys.stdout)

from treesway.cli import main
status = main()
if moment == "returned":
    kill()
elif moment == "atexit":
    atexit.register(kill)  # registered last: runs first
elif moment == "thread":
    threading.Thread(target=kill).start()  # not a daemon: joined while the interpreter exits
sys.exit(status)
"""


def _run(tmp_path: Path, moment: str, sig: str, argv: list[str]) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": SRC}
    return subprocess.run([sys.executable, "-c", _SIGNAL_AT, moment, sig, *argv], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=300)


def _check(proc: subprocess.CompletedProcess, command: str, sig: str, word: str) -> None:
    """Finished (0, nothing on stderr) or stopped: one line and 128 + the signal."""
    assert proc.returncode in (0, 128 + getattr(signal, sig)), (proc.returncode, proc.stderr)
    if proc.returncode:
        assert proc.stderr == f"treesway {command}: {word}\n", proc.stderr
    else:
        assert proc.stderr == "", proc.stderr


SIGNALS = [("SIGINT", "interrupted"), ("SIGTERM", "terminated")]


@pytest.mark.parametrize("sig, word", SIGNALS)
@pytest.mark.parametrize("moment", ["renamed", "wrote", "returned", "atexit", "thread", "last-atexit"])
def test_a_signal_at_the_end_of_export_is_one_line_or_none(tmp_path, moment, sig, word):
    proc = _run(tmp_path, moment, sig, [*EXPORT, "--quiet"] if moment != "wrote" else EXPORT)
    _check(proc, "export", sig, word)
    if moment in ("renamed", "wrote", "returned", "atexit", "thread"):  # Python still runs: the line
        assert proc.returncode == 128 + getattr(signal, sig)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.glb"]  # written whole before the signal


@pytest.mark.parametrize("moment", ["wrote", "thread"])
def test_a_signal_at_the_end_of_analyze_is_one_line(tmp_path, moment):
    proc = _run(tmp_path, moment, "SIGINT", ANALYZE)
    assert proc.returncode == 130, proc.stderr
    assert proc.stderr == "treesway analyze: interrupted\n", proc.stderr
    assert (tmp_path / "out" / "report.html").is_file()
    assert not [p for p in (tmp_path / "out").iterdir() if ".partial" in p.name or ".commit" in p.name]


def test_ctrl_c_soon_after_the_output_appears_is_never_a_death_by_the_signal(tmp_path):
    """The real thing, from outside: SIGINT at several delays after the
    output file appears (the last milliseconds of the run and its exit)."""
    env = {**os.environ, "PYTHONPATH": SRC}
    for delay in (0.0, 0.005, 0.02, 0.05, 0.1):
        for p in tmp_path.iterdir():
            p.unlink()
        proc = subprocess.Popen([sys.executable, "-m", "treesway.cli", *EXPORT, "--quiet"], cwd=tmp_path, env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            end = time.monotonic() + 120
            while not (tmp_path / "x.glb").exists() and proc.poll() is None and time.monotonic() < end:
                time.sleep(0.001)
            time.sleep(delay)
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
            out, err = proc.communicate(timeout=120)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        _check(subprocess.CompletedProcess(proc.args, proc.returncode, out, err), "export", "SIGINT", "interrupted")
        assert sorted(p.name for p in tmp_path.iterdir()) == ["x.glb"]


def test_a_second_signal_during_the_cleanup_of_the_first_does_not_cut_it_short():
    """Ctrl-C twice: the second arrives while the first one's ``finally``
    removes the temporaries; it is recorded, not raised into the cleanup."""
    from treesway import signals

    cleaned = []
    with signals.handle_signals():
        handler = signal.getsignal(signal.SIGINT)
        with pytest.raises(KeyboardInterrupt):
            try:
                handler(signal.SIGINT, None)
            finally:
                handler(signal.SIGTERM, None)  # would have raised Terminated here
                cleaned.append(True)
        assert signals.received() == signal.SIGINT
        with pytest.raises(KeyboardInterrupt):  # outside a cleanup a signal raises again
            handler(signal.SIGINT, None)
    assert cleaned == [True]


@pytest.mark.parametrize("make, rc, word", [
    (lambda: KeyboardInterrupt(), 130, "interrupted"),
    (lambda: __import__("treesway.signals", fromlist=["Terminated"]).Terminated(15), 143, "terminated")])
def test_a_signal_that_comes_back_wrapped_is_still_one_line(monkeypatch, capsys, make, rc, word):
    """A signal that lands inside a C callback returns wrapped: numba's
    unpickler, interrupted while a fresh process loads a kernel, gave
    'SystemError: ... returned a result with an exception set' caused by the
    KeyboardInterrupt (seen in CI, Ctrl-C 4 s into a cold `simulate`)."""
    import treesway.cli.simulate as simulate
    from treesway.cli import main

    def wrapped(*a, **k):
        try:
            raise make()
        except KeyboardInterrupt as e:
            raise SystemError("<function _numba_unpickle> returned a result with an exception set") from e

    monkeypatch.setattr(simulate, "run_summary", wrapped)
    assert main(["simulate", "--preset", "small", "--seconds", "1"]) == rc
    err = capsys.readouterr().err
    assert err == f"treesway simulate: {word}\n", err


def test_an_error_without_a_signal_in_it_is_not_taken_for_one(monkeypatch):
    import treesway.cli.simulate as simulate
    from treesway.cli import main

    def broken(*a, **k):
        raise SystemError("a real internal error")

    monkeypatch.setattr(simulate, "run_summary", broken)
    with pytest.raises(SystemError, match="a real internal error"):
        main(["simulate", "--preset", "small", "--seconds", "1"])
