"""``treesway view`` tested as a person would: under Xvfb, start the viewer,
press keys with xdotool, take screenshots (F12) and check the picture.

Needs the Debian packages ``xvfb`` and ``xdotool``; skipped without them."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
import warnings
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("moderngl_window")
pytest.importorskip("pyglet")

NEED = [t for t in ("Xvfb", "xdotool") if shutil.which(t) is None]
WINDOW_WAIT_S = 180.0
"""How long a test waits for the viewer's window: in a fresh clone numba's cache is cold, and the viewer compiles
the contact kernels of its scene before the window opens (17 s measured alone, 1.3 s warm); under the suite's two
processes a 60 s wait ran out in one of three fresh-clone runs."""


def _green(path: Path) -> float:
    from PIL import Image

    img = np.asarray(Image.open(path)).astype(int)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    top = slice(0, img.shape[0] // 2)
    return float(((g > r + 8) & (g > b + 8))[top].mean())


def _xvfb(size: str) -> tuple[subprocess.Popen, str]:
    """An Xvfb server of ``size`` (``"800x600"``) that answers a client;
    returns it and its display. First on a display number it picks itself
    (``-displayfd``: the first free one, so that two test processes at once
    never ask for the same); if that one does not answer (another X server
    can hold its socket where Xvfb cannot see its lock file), on a free
    number of its own, twice at most."""
    import random

    for attempt in range(3):
        number = None if attempt == 0 else next(
            n for n in random.sample(range(200, 900), 700) if not Path(f"/tmp/.X{n}-lock").exists())
        read, write = os.pipe()
        where = [] if number is None else [f":{number}"]
        xvfb = subprocess.Popen(["Xvfb", *where, "-displayfd", str(write), "-screen", "0", f"{size}x24",
                                 "-nolisten", "tcp"], pass_fds=(write,), stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        os.close(write)
        with os.fdopen(read) as f:
            said = f.readline().strip()  # written once the server listens; empty if it exited
        display = f":{said}"
        env = dict(os.environ, DISPLAY=display)
        if said.isdigit() and _wait_for(lambda env=env: subprocess.run(["xdotool", "getdisplaygeometry"], env=env,
                                                                       capture_output=True).returncode == 0, 10):
            return xvfb, display
        xvfb.kill()
        xvfb.wait()
    pytest.fail("Xvfb did not start, or no client could reach it, on three displays")


def _wait_for(pred, timeout=30.0, step=0.2):
    end = time.time() + timeout
    while time.time() < end:
        if pred():
            return True
        time.sleep(step)
    return False


DISPLAY_TRIES = 3
"""How many times a test starts its viewer when it exits saying it cannot
open a window: on a loaded machine the viewer's first connection to a fresh
Xvfb was refused once ('Cannot connect to ":0"') while the same server
answered xdotool; each retry is a warning in the test report."""


def _start_viewer(cmd: list[str], env: dict[str, str], **popen_kw) -> subprocess.Popen:
    """Start the viewer ``cmd`` and wait for its window; returns the running
    process. Fails with the viewer's own output when it exits before a
    window appears (after :data:`DISPLAY_TRIES` starts when it could not reach
    the display), or when none appears in :data:`WINDOW_WAIT_S`: then the
    viewer (``PYTHONFAULTHANDLER=1`` in :func:`_viewer_env`) is sent SIGABRT
    so that its output ends with where each of its threads was."""
    xdo = _xdo(env)
    for attempt in range(1, DISPLAY_TRIES + 1):
        _wait_for(lambda: xdo("getdisplaygeometry").returncode == 0, 20)
        viewer = subprocess.Popen(cmd, env=env, text=True, **popen_kw)
        end = time.time() + WINDOW_WAIT_S
        while time.time() < end and viewer.poll() is None:
            if xdo("search", "--name", "treesway").stdout.strip():
                return viewer
            time.sleep(0.2)
        if viewer.poll() is None:  # still running, no window
            viewer.send_signal(signal.SIGABRT)
            try:
                out, err = viewer.communicate(timeout=20)
            except subprocess.TimeoutExpired:
                viewer.kill()
                out, err = viewer.communicate()
            pytest.fail(f"no viewer window in {WINDOW_WAIT_S:g} s; the viewer said (SIGABRT's traceback last):\n"
                        f"{out or ''}{err or ''}")
        out, err = viewer.communicate(timeout=20)
        said = f"{out or ''}{err or ''}"
        if "cannot open a window" not in said or attempt == DISPLAY_TRIES:
            pytest.fail(f"the viewer exited (status {viewer.returncode}, start {attempt}) before its window "
                        f"appeared:\n{said}")
        warnings.warn(f"viewer start {attempt} could not open a window, started again: {said.strip()}",
                      stacklevel=2)
        time.sleep(1.0)
    raise AssertionError("unreachable")


def _xdo(env: dict[str, str]):
    """xdotool on the display of ``env``."""
    def xdo(*args):
        return subprocess.run(["xdotool", *args], env=env, capture_output=True, text=True)
    return xdo


def _viewer_env(display: str) -> dict[str, str]:
    return dict(os.environ, DISPLAY=display, PYTHONFAULTHANDLER="1")


@contextmanager
def _viewer(tmp_path, argv):
    """Xvfb, a viewer started by ``argv`` (the python arguments after the
    interpreter), its window focused; yields (process, xdotool, shot(n))."""
    xvfb, display = _xvfb("800x600")
    env = _viewer_env(display)
    shots = tmp_path / "shots"
    viewer = None
    try:
        time.sleep(1.0)
        xdo = _xdo(env)
        viewer = _start_viewer([sys.executable, *argv, "--screenshot-dir", str(shots)], env,
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        time.sleep(1.5)
        for wid in xdo("search", "--name", "treesway").stdout.split():
            xdo("windowfocus", wid)
        xdo("mousemove", "200", "150")

        def shot(n):
            xdo("key", "F12")
            assert _wait_for(lambda: (shots / f"treesway-{n:04d}.png").exists(), 20), f"screenshot {n} missing"
            time.sleep(0.2)
            return shots / f"treesway-{n:04d}.png"

        yield viewer, xdo, shot
    finally:
        if viewer is not None and viewer.poll() is None:
            viewer.kill()
            viewer.wait()
        xvfb.terminate()
        xvfb.wait()


@pytest.mark.skipif(bool(NEED), reason=f"needs {' and '.join(NEED)} (apt-get install xvfb xdotool)")
def test_viewer_keys_change_the_picture(tmp_path):
    argv = ["-m", "treesway.cli", "view", "--preset", "paper", "--size", "400x300", "--wind-speed", "6"]
    with _viewer(tmp_path, argv) as (viewer, xdo, shot):
        s0 = shot(0)
        time.sleep(1.0)
        s1 = shot(1)  # a second later: the tree moved
        xdo("key", "l")  # leafless
        time.sleep(1.0)
        s2 = shot(2)
        xdo("key", "space")  # pause: two shots are the same picture
        time.sleep(0.8)
        s3 = shot(3)
        time.sleep(0.6)
        s4 = shot(4)
        xdo("key", "q")
        assert viewer.wait(timeout=20) == 0

    from PIL import Image

    a0, a1 = (np.asarray(Image.open(p)).astype(int) for p in (s0, s1))
    assert a0.shape == (300, 400, 3)
    assert (np.abs(a0 - a1).sum(axis=2) > 30).mean() > 0.002, "running viewer: the tree should move"
    g_leafy, g_bare = _green(s1), _green(s2)
    assert g_leafy > 0.02 and g_bare < 0.5 * g_leafy, (g_leafy, g_bare)
    a3, a4 = (np.asarray(Image.open(p)).astype(int) for p in (s3, s4))
    # paused: the scene is still (only the fps readout in the top-left corner and the "saved ..." message at the
    # bottom, whole in the frame since long lines wrap, may change)
    assert np.array_equal(a3[60:-80], a4[60:-80]), "paused viewer should not move"


@pytest.mark.skipif(bool(NEED), reason=f"needs {' and '.join(NEED)} (apt-get install xvfb xdotool)")
def test_f12_after_the_window_was_resized_shoots_the_new_size(tmp_path):
    """F12 read the framebuffer at the size the window opened with: after a
    resize it failed ('cannot reshape array of size 388800 into shape (560,
    760, 3)', blamed on the folder)."""
    from PIL import Image

    argv = ["-m", "treesway.cli", "view", "--preset", "small", "--size", "320x240"]
    with _viewer(tmp_path, argv) as (viewer, xdo, shot):
        assert np.asarray(Image.open(shot(0))).shape == (240, 320, 3)
        for wid in xdo("search", "--name", "treesway").stdout.split():
            xdo("windowsize", wid, "480", "300")
        time.sleep(1.5)
        big = np.asarray(Image.open(shot(1)))
        assert big.shape == (300, 480, 3), big.shape
        assert big.std() > 5  # a picture, not an empty buffer
        xdo("key", "q")
        out = viewer.communicate(timeout=20)[0]
        assert viewer.returncode == 0 and "screenshot not saved" not in out, out


@pytest.mark.skipif(bool(NEED), reason=f"needs {' and '.join(NEED)} (apt-get install xvfb xdotool)")
@pytest.mark.parametrize("flag", ["on", "off"])
def test_w_hides_and_shows_the_wind_sheen(tmp_path, flag):
    """Paused in a gusty wind, W hides the sheen (the foliage greener, nothing
    else changes) and W again shows it: the first picture back. A view opened
    with --wind-sheen off has none: W changes nothing and says so."""
    argv = ["-m", "treesway.cli", "view", "--preset", "paper", "--size", "400x300", "--wind-speed", "9",
            "--turbulence", "3", "--wind-sheen", flag]
    with _viewer(tmp_path, argv) as (viewer, xdo, shot):
        time.sleep(1.0)
        xdo("key", "space")  # paused: only the sheen may change the picture
        time.sleep(0.8)
        s0 = shot(0)
        xdo("key", "w")
        time.sleep(0.8)
        s1 = shot(1)
        xdo("key", "w")
        time.sleep(0.8)
        s2 = shot(2)
        xdo("key", "q")
        assert viewer.wait(timeout=20) == 0
        said = viewer.stdout.read()

    from PIL import Image

    a0, a1, a2 = (np.asarray(Image.open(p)).astype(int)[60:-80] for p in (s0, s1, s2))  # (not the readout,
    # nor the message at the bottom: two lines where it wraps)
    assert np.array_equal(a0, a2), "W twice: the picture it started from"
    if flag == "off":
        assert np.array_equal(a0, a1), "no sheen to hide"
        return
    changed = (a0 != a1).any(2)
    assert changed.mean() > 0.002, "W should hide the sheen"
    lum = np.array([0.2126, 0.7152, 0.0722])
    assert ((a0 - a1) @ lum)[changed].mean() > 0, "the sheen pales the foliage: hidden, it is darker"
    assert "Traceback" not in said


@pytest.mark.skipif(bool(NEED), reason=f"needs {' and '.join(NEED)} (apt-get install xvfb xdotool)")
def test_f12_into_an_unwritable_folder_says_so_and_keeps_running(tmp_path):
    """The screenshot folder, writable when the viewer opened (it is checked
    then), is a regular file by the time F12 is pressed: no one, root
    included, can write into it. F12 must say so in one line and the window
    must stay."""
    xvfb, display = _xvfb("640x480")
    env = _viewer_env(display)
    shots = tmp_path / "a-file"
    shots.mkdir()
    viewer = None
    try:
        time.sleep(1.0)
        xdo = _xdo(env)
        viewer = _start_viewer(
            [sys.executable, "-m", "treesway.cli", "view", "--preset", "small", "--size", "320x240",
             "--screenshot-dir", str(shots)], env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        time.sleep(1.0)
        shots.rmdir()
        shots.write_text("not a folder")  # (the folder gone, a file in its place)
        for wid in xdo("search", "--name", "treesway").stdout.split():
            xdo("windowfocus", wid)
        xdo("key", "F12")
        time.sleep(2.0)
        assert viewer.poll() is None, "the viewer closed after F12"
        assert xdo("search", "--name", "treesway").stdout.strip() != ""
        xdo("key", "q")
        out, err = viewer.communicate(timeout=20)
        assert viewer.returncode == 0, err
        lines = [ln for ln in err.splitlines() if ln.startswith("treesway view:")]
        assert len(lines) == 1 and lines[0].startswith("treesway view: warning: screenshot not saved: cannot write "
                                                       f"into {str(shots)!r}"), err
        assert "Traceback" not in err
        assert (tmp_path / "a-file").read_text() == "not a folder"
    finally:
        if viewer is not None and viewer.poll() is None:
            viewer.kill()
            viewer.wait()
        xvfb.terminate()
        xvfb.wait()


@pytest.mark.parametrize("where, fragment", [
    ("{d}/a-file/shots", "--screenshot-dir: cannot create the folder"),
    ("{d}/a-file", "--screenshot-dir: "),
])
def test_an_unwritable_screenshot_folder_is_refused_before_the_window(tmp_path, capsys, monkeypatch, where,
                                                                      fragment):
    """It opened the window and said so only at the first F12 (--pull-log was
    checked before): now one line, exit 2, before any window (no display
    needed to see it)."""
    from treesway.cli import main

    (tmp_path / "a-file").write_text("not a folder")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["view", "--preset", "small", "--screenshot-dir", where.format(d=tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("treesway view: error: " + fragment) and "\n" not in err, err
    assert (tmp_path / "a-file").read_text() == "not a folder"


def test_view_without_display_says_so(capsys, monkeypatch):
    from treesway.cli import main

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["view", "--preset", "small"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "no display" in err and "treesway render" in err


DIVERGING_VIEWER = """
import sys, time
from treesway.scene import Scene
from treesway.validate import SimulationError
real = Scene.advance
t0 = []
def advance(self, dt):  # the first scene goes non-finite 3 s after it starts, once
    t0.append(time.time())
    if len(t0) > 1 and t0[-1] - t0[0] > 3.0 and not getattr(Scene, "failed_once", False):
        Scene.failed_once = True
        raise SimulationError("tree 'paper' (tree 0 of 1) went non-finite at t = 2.0000 s")
    real(self, dt)
Scene.advance = advance
from treesway.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.skipif(bool(NEED), reason=f"needs {' and '.join(NEED)} (apt-get install xvfb xdotool)")
def test_viewer_shows_a_diverged_simulation_instead_of_drawing_it(tmp_path):
    """A SimulationError in the viewer: the window stays, shows the message
    and no tree (never a torn one); R starts again."""
    argv = ["-c", DIVERGING_VIEWER, "view", "--preset", "paper", "--size", "400x300"]
    with _viewer(tmp_path, argv) as (viewer, xdo, shot):
        time.sleep(4.0)  # past the failure
        failed = shot(0)
        assert viewer.poll() is None, "the viewer must stay open"
        xdo("key", "r")
        time.sleep(1.5)
        again = shot(1)
        xdo("key", "q")
        assert viewer.wait(timeout=20) == 0
    assert _green(failed) < 0.002, "a diverged state must not be drawn"
    assert _green(again) > 0.02, "R starts the tree again"


def _limb_point_on_screen(size):
    """A point 80 % along the small tree's longest main limb at rest, and where it
    is in a ``size`` window's front view, pixels from the top left."""
    from treesway import preset
    from treesway.render.camera import camera_for, fit_aspect

    m = preset("small")
    limbs = np.flatnonzero(m.branch_depth == 1)
    i = int(limbs[np.argmax(m.branch_length[limbs])])
    p = m.branch_base[i] + 0.8 * (m.branch_tip[i] - m.branch_base[i])
    w, h = size
    cam = fit_aspect(camera_for(m, "front"), w / h)
    q = cam.view_proj(w / h) @ np.append(p, 1.0)
    x, y = (q[0] / q[3] + 1) / 2 * w, (1 - q[1] / q[3]) / 2 * h
    return p, int(round(x)), int(round(y)), cam.right


@pytest.mark.skipif(bool(NEED), reason=f"needs {' and '.join(NEED)} (apt-get install xvfb xdotool)")
def test_viewer_pull_moves_the_branch_toward_the_cursor_and_it_rings_down(tmp_path):
    import json

    xvfb, display = _xvfb("800x600")
    env = _viewer_env(display)
    log = tmp_path / "pull.jsonl"
    viewer = None
    try:
        time.sleep(1.0)
        xdo = _xdo(env)
        viewer = _start_viewer(
            [sys.executable, "-m", "treesway.cli", "view", "--preset", "small", "--size", "400x300",
             "--wind-speed", "0", "--turbulence", "0", "--no-arrow", "--pull-log", str(log)],
            env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        time.sleep(1.5)
        wid = xdo("search", "--name", "treesway").stdout.split()[0]
        xdo("windowfocus", wid)
        rest, x, y, _ = _limb_point_on_screen((400, 300))
        assert 0 < x < 400 and 0 < y < 300
        xdo("key", "p")  # pull mode
        time.sleep(0.3)
        xdo("mousemove", "--window", wid, str(x), str(y))
        time.sleep(0.3)
        xdo("mousedown", "1")
        for k in range(1, 11):  # drag 50 px to the right over half a second
            xdo("mousemove", "--window", wid, str(x + 5 * k), str(y))
            time.sleep(0.05)
        time.sleep(1.5)
        xdo("mouseup", "1")
        time.sleep(6.0)
        xdo("key", "q")
        assert viewer.wait(timeout=20) == 0
    finally:
        if viewer is not None:
            if viewer.poll() is None:
                viewer.kill()
                viewer.wait()
            viewer.stdout.close()
        xvfb.terminate()
        xvfb.wait()

    rows = [json.loads(line) for line in log.read_text().splitlines()]
    held = [r for r in rows if r["held"]]
    free = [r for r in rows if not r["held"]]
    assert len(held) > 10 and len(free) > 10, (len(held), len(free))
    assert len({r["branch"] for r in rows}) == 1
    start = np.array(held[0]["rest"])
    assert np.linalg.norm(start - rest) < 0.05  # the limb we aimed at (or one crossing it there)
    # while held, the point moved toward the cursor's target
    target, point = np.array(held[-1]["target"]), np.array(held[-1]["point"])
    pull = target - start
    assert np.linalg.norm(pull) > 0.1
    along = float((point - start) @ pull / (pull @ pull))
    assert along > 0.3, along
    # after release it swings back through where it was, and the swing dies down
    # (the small tree's limbs swing at about 0.7 Hz in still air)
    t0 = free[0]["t"]
    disp = [(r["t"] - t0, np.linalg.norm(np.array(r["point"]) - start)) for r in free]
    assert disp[-1][0] > 4.0, disp[-1][0]
    early = max(d for t, d in disp if t < 2.0)
    late = max(d for t, d in disp if t > disp[-1][0] - 1.5)
    assert min(d for t, d in disp if t < 2.0) < 0.3 * early  # it came back through its rest position
    assert late < 0.6 * early, (early, late)
    assert all(r["force_N"] == [0.0, 0.0, 0.0] for r in free)


def test_view_without_display_says_so_before_growing_the_trees(capsys, monkeypatch):
    """A scene's trees took their time to grow (the example forest: seconds)
    before the viewer said there was no display: it says so once the flags
    are checked, and grows nothing."""
    from treesway.cli import main
    from treesway.scene import file as scenefile

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)

    def grow(*a, **k):
        raise AssertionError("grew the trees")

    monkeypatch.setattr(scenefile, "build_forest", grow)
    assert main(["view", "--forest", "3", "--preset", "small"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "no display" in err, err
    assert main(["view", "--forest", "0"]) == 2  # a bad flag is still said first
