"""No command deletes what it did not write; signals clean up; output sets are atomic."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from treesway import ParameterError
from treesway.cli import main
from treesway.fileio import finish, temp_beside

RENDER = ["render", "--preset", "small", "--seconds", "0.2", "--fps", "10", "--size", "32x32", "--warmup", "0",
          "--quiet"]


def _tree(folder: Path) -> dict[str, bytes]:
    """Every file below ``folder`` (relative name -> bytes)."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _user_files(folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "treesway.mp4").write_bytes(b"the user's video")
    (folder / "tree.glb").write_bytes(b"the user's model")
    (folder / "report").mkdir(exist_ok=True)
    (folder / "report" / "metrics.json").write_text("{}")


@pytest.mark.parametrize("name", ["keep", "clip.mp4", "x.png", "x.gif"])
def test_render_refuses_an_existing_folder_it_did_not_write(tmp_path, capsys, name):
    target = tmp_path / name
    _user_files(target)
    before = _tree(tmp_path)
    assert main([*RENDER, "-o", str(target)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("treesway render: error: -o:") and len(err.splitlines()) == 1 and "folder" in err
    assert _tree(tmp_path) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]


@pytest.mark.parametrize("out", [".", ".."])
def test_render_into_the_current_or_parent_folder_loses_nothing(tmp_path, capsys, monkeypatch, out):
    here = tmp_path / "parent" / "here"
    _user_files(here)
    (tmp_path / "parent" / "notes.txt").write_text("keep me")
    monkeypatch.chdir(here)
    before = _tree(tmp_path)
    assert main([*RENDER, "-o", out]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "holds other files" in err
    assert _tree(tmp_path) == before


def test_frames_replace_only_the_frames_treesway_wrote(tmp_path, capsys, ctx):
    out = tmp_path / "frames"
    assert main([*RENDER, "--seconds", "0.3", "-o", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == [".treesway-frames", "frame_00000.png", "frame_00001.png",
                                                      "frame_00002.png"]
    (out / "notes.txt").write_text("the user's notes")
    (out / "frame_99999.png").write_bytes(b"a file of the user's that looks like a frame")
    assert main([*RENDER, "--seconds", "0.1", "-o", str(out)]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == [".treesway-frames", "frame_00000.png", "frame_99999.png", "notes.txt"]
    assert (out / "notes.txt").read_text() == "the user's notes"
    assert (out / "frame_00000.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not [p for p in tmp_path.rglob("*") if ".partial" in p.name]


def test_commit_never_removes_a_folder(tmp_path):
    target = tmp_path / "out"
    _user_files(target)
    before = _tree(target)
    tmp = temp_beside(target, folder=True)
    (tmp / "frame_00000.png").write_bytes(b"new")
    with pytest.raises(ParameterError, match="not empty"):
        finish(tmp, target)
    assert _tree(target) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def _old_set(folder: Path) -> dict[str, bytes]:
    folder.mkdir(exist_ok=True)
    for n in ("metrics.json", "report.html", "calm.png"):
        (folder / n).write_bytes(f"old {n}".encode())
    (folder / ".treesway-analyze").write_text('{"format": "treesway-analyze", "files": '
                                              '["metrics.json", "report.html", "calm.png"]}')
    (folder / "mine.txt").write_text("the user's file")
    return _tree(folder)


@pytest.fixture(scope="module")
def result():
    from treesway import WindParams, preset
    from treesway.analysis.common import AnalysisParams
    from treesway.analysis.run import run_analysis

    return run_analysis(preset("small"), WindParams(),
                        AnalysisParams(seconds=0.7, warmup=0.0, seeds=1, calm=False, gust_seconds=0.5))


@pytest.fixture
def quick_plots(monkeypatch):
    """Plots off (each maker returns None), so a write takes milliseconds."""
    import treesway.analysis.report as report

    for name in dir(report):
        if name.startswith("plot_"):
            monkeypatch.setattr(report, name, lambda *a, **k: None)
    return report


def test_analyze_outputs_are_one_set_a_late_failure_keeps_the_old_set(tmp_path, result, quick_plots,
                                                                      monkeypatch):
    before = _old_set(tmp_path)

    def full_disk(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(quick_plots, "html_report", full_disk)  # after metrics.json was made
    with pytest.raises(ParameterError, match="No space left on device"):
        quick_plots.write_outputs(result, tmp_path)
    assert _tree(tmp_path) == before
    assert not list(tmp_path.glob("*.partial"))


def test_analyze_outputs_a_failure_while_moving_in_puts_the_old_set_back(tmp_path, result, quick_plots,
                                                                        monkeypatch):
    before = _old_set(tmp_path)
    real = os.replace
    calls = []

    def flaky(src, dst):
        calls.append(dst)
        if len(calls) == 2:
            raise OSError(5, "Input/output error")
        real(src, dst)

    monkeypatch.setattr(os, "replace", flaky)
    with pytest.raises(ParameterError, match="Input/output error"):
        quick_plots.write_outputs(result, tmp_path)
    monkeypatch.setattr(os, "replace", real)
    assert _tree(tmp_path) == before
    assert not list(tmp_path.glob("*.partial"))


def test_analyze_outputs_replace_the_old_set_and_nothing_else(tmp_path, result, quick_plots):
    _old_set(tmp_path)
    quick_plots.write_outputs(result, tmp_path)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == [".treesway-analyze", "metrics.json", "mine.txt", "report.html"]  # calm.png was ours
    assert (tmp_path / "mine.txt").read_text() == "the user's file"
    assert (tmp_path / "metrics.json").read_text().startswith("{")


def test_file_set_refuses_to_replace_a_folder(tmp_path):
    from treesway.fileio import FileSet

    (tmp_path / "metrics.json").mkdir()
    (tmp_path / "metrics.json" / "x").write_text("x")
    (tmp_path / ".m").write_text('{"files": ["metrics.json"]}')  # even one its marker lists
    with FileSet(tmp_path, ".m", r"metrics\.json", "k") as fs:
        fs.write_bytes("metrics.json", b"{}")
        with pytest.raises(ParameterError, match="is a folder"):
            fs.commit()
    assert (tmp_path / "metrics.json" / "x").read_text() == "x"
    assert sorted(p.name for p in tmp_path.iterdir()) == [".m", "metrics.json"]


def test_ctrl_c_that_numpy_swallows_still_stops_the_csv_export(tmp_path, capsys, monkeypatch):
    """numpy's string formatting runs the Python signal handler and drops the
    KeyboardInterrupt it raises (measured: a SIGINT sent during
    ``np.char.mod`` on 3e6 numbers is lost). Emulate exactly that; the export
    must still stop and keep the old file."""
    out = tmp_path / "x.csv"
    out.write_text("old")
    real = np.char.mod
    fired = []

    def mod_dropping_a_ctrl_c(fmt, values):
        if not fired:
            fired.append(1)
            try:
                signal.getsignal(signal.SIGINT)(signal.SIGINT, None)
            except KeyboardInterrupt:
                pass  # what numpy does
        return real(fmt, values)

    monkeypatch.setattr(np.char, "mod", mod_dropping_a_ctrl_c)
    rc = main(["export", "--preset", "small", "--seconds", "0.5", "--warmup", "0", "--quiet", "-o", str(out)])
    assert fired and rc == 130
    assert capsys.readouterr().err.strip() == "treesway export: interrupted"
    assert out.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.csv"]


def _wait(pred, timeout=60.0):
    end = time.time() + timeout
    while time.time() < end:
        if pred():
            return True
        time.sleep(0.05)
    return False


@pytest.mark.skipif(os.name != "posix", reason="POSIX signals")
@pytest.mark.parametrize("out", ["v.mp4", "frames"])
def test_sigterm_removes_the_temporaries_like_ctrl_c(tmp_path, ctx, out):
    proc = subprocess.Popen([sys.executable, "-m", "treesway.cli", *RENDER, "--seconds", "600", "--size", "64x48",
                             "-o", str(tmp_path / out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert _wait(lambda: any(".partial" in p.name for p in tmp_path.iterdir())), "no temporary appeared"
        time.sleep(0.5)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 128 + signal.SIGTERM
    assert err.strip().splitlines()[-1] == "treesway render: terminated"
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------
# what an output name points at: devices, FIFOs, symbolic links
# ---------------------------------------------------------------------------

EXPORT = ["export", "--preset", "small", "--seconds", "0.2", "--warmup", "0", "--quiet"]


def _special(tmp_path: Path, kind: str) -> Path:
    p = tmp_path / "out.glb"
    if kind == "fifo":
        os.mkfifo(p)
    elif kind == "link-to-fifo":
        os.mkfifo(tmp_path / "pipe")
        p.symlink_to(tmp_path / "pipe")
    elif kind == "link-to-device":
        p.symlink_to("/dev/null")
    elif kind == "dangling-link":
        p.symlink_to(tmp_path / "missing.glb")
    elif kind == "link-loop":
        p.symlink_to(tmp_path / "loop.glb")
        (tmp_path / "loop.glb").symlink_to(p)
    else:
        raise AssertionError(kind)
    return p


def _nodes(folder: Path) -> dict[str, tuple[int, str]]:
    """Each entry of ``folder``: (its lstat mode, the link it holds or '')."""
    return {p.name: (p.lstat().st_mode, os.readlink(p) if p.is_symlink() else "") for p in folder.iterdir()}


SPECIAL = ["fifo", "link-to-fifo", "link-to-device", "dangling-link", "link-loop"]


@pytest.mark.skipif(not hasattr(os, "mkfifo") or not os.path.exists("/dev/null"), reason="POSIX nodes")
@pytest.mark.parametrize("kind", SPECIAL)
def test_an_output_that_is_a_device_fifo_or_odd_link_is_refused_and_kept(tmp_path, capsys, kind):
    p = _special(tmp_path, kind)
    before = _nodes(tmp_path)
    assert main([*EXPORT, "-o", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("treesway export: error: -o: "), err
    assert _nodes(tmp_path) == before


@pytest.mark.skipif(not hasattr(os, "mkfifo") or not os.path.exists("/dev/null"), reason="POSIX nodes")
@pytest.mark.parametrize("kind", SPECIAL)
def test_the_atomic_writer_never_replaces_a_device_fifo_or_odd_link(tmp_path, kind):
    """The check is in the one writer every output uses, not only in the
    command line's early check (``view --pull-log`` writes at the end)."""
    from treesway.fileio import atomic_write_bytes

    p = _special(tmp_path, kind)
    before = _nodes(tmp_path)
    with pytest.raises(ParameterError, match="^--pull-log: "):
        atomic_write_bytes(p, b"{}\n", name="--pull-log")
    assert _nodes(tmp_path) == before


@pytest.mark.skipif(not hasattr(os, "mkfifo") or not os.path.exists("/dev/null"), reason="POSIX nodes")
@pytest.mark.parametrize("kind", ["fifo", "link-to-device"])
def test_view_pull_log_onto_a_device_or_fifo_is_one_line(tmp_path, capsys, kind):
    p = _special(tmp_path, kind)
    before = _nodes(tmp_path)
    assert main(["view", "--preset", "small", "--pull-log", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("treesway view: error: --pull-log: "), err
    assert _nodes(tmp_path) == before


def test_an_output_through_a_link_to_a_file_replaces_the_file_and_keeps_the_link(tmp_path, capsys):
    real = tmp_path / "models" / "tree.glb"
    real.parent.mkdir()
    real.write_bytes(b"old")
    link = tmp_path / "latest.glb"
    link.symlink_to(real)
    assert main([*EXPORT, "-o", str(link)]) == 0, capsys.readouterr().err
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert real.read_bytes()[:4] == b"glTF"
    assert sorted(p.name for p in real.parent.iterdir()) == ["tree.glb"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["latest.glb", "models"]


@pytest.mark.parametrize("mine", [["report.html"], ["metrics.json", "notes.txt"], ["spectra.png"]])
def test_analyze_refuses_a_folder_with_the_users_own_report_files(tmp_path, capsys, mine):
    """Without treesway's marker, a report.html, metrics.json or plot of the
    same name is the user's: refused before any work, never replaced."""
    out = tmp_path / "an"
    out.mkdir()
    for n in mine:
        (out / n).write_bytes(f"the user's {n}".encode())
    before = _tree(tmp_path)
    t0 = time.perf_counter()
    assert main(["analyze", "--preset", "small", "--seconds", "1", "--warmup", "0", "--seeds", "1", "--no-calm",
                 "--no-progress", "-o", str(out)]) == 2
    assert time.perf_counter() - t0 < 10
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("treesway analyze: error: -o: "), err
    assert ".treesway-analyze" in err and [n for n in mine if n.endswith((".html", ".json", ".png"))][0] in err
    assert _tree(tmp_path) == before
    assert sorted(p.name for p in out.iterdir()) == sorted(mine)


def test_a_file_set_never_replaces_a_file_its_marker_does_not_list(tmp_path, result, quick_plots):
    """The same rule at the moment of the move (the folder may have changed
    while the analysis ran): a marker that lists only metrics.json does not
    make the user's report.html treesway's."""
    (tmp_path / ".treesway-analyze").write_text('{"format": "treesway-analyze", "files": ["metrics.json"]}')
    (tmp_path / "metrics.json").write_text("old")
    (tmp_path / "report.html").write_text("the user's report")
    before = _tree(tmp_path)
    with pytest.raises(ParameterError, match="report.html"):
        quick_plots.write_outputs(result, tmp_path)
    assert _tree(tmp_path) == before
    assert not list(tmp_path.glob("*.partial"))


def test_screenshots_take_the_next_free_number_and_never_overwrite(tmp_path):
    """F12 in ``view``: the user's treesway-0000.png (or a link of that name,
    or one made by another viewer meanwhile) is never replaced; the shot takes
    the next free number, claimed with an exclusive create."""
    from treesway.render.viewer import save_screenshot

    (tmp_path / "treesway-0000.png").write_bytes(b"the user's picture")
    (tmp_path / "treesway-0001.png").symlink_to(tmp_path / "elsewhere.png")  # dangling: not followed
    (tmp_path / "treesway-0003.png").write_bytes(b"another viewer's shot")
    png = b"\x89PNG\r\n\x1a\n fake"
    path, n = save_screenshot(tmp_path, 0, png)
    assert (path.name, n) == ("treesway-0002.png", 2) and path.read_bytes() == png
    path, n = save_screenshot(tmp_path, n + 1, png)
    assert (path.name, n) == ("treesway-0004.png", 4)
    assert (tmp_path / "treesway-0000.png").read_bytes() == b"the user's picture"
    assert (tmp_path / "treesway-0003.png").read_bytes() == b"another viewer's shot"
    assert (tmp_path / "treesway-0001.png").is_symlink() and not (tmp_path / "elsewhere.png").exists()
    assert not [p for p in tmp_path.iterdir() if ".partial" in p.name]


_SIGNAL_DURING_IMPORT = """
import builtins, os, signal, sys
real = builtins.__import__
fired = []
def imp(name, *a, **k):
    if name.split(".")[0] in ("numpy", "numba") and not fired:  # the first heavy import: the first instant
        fired.append(1)
        os.kill(os.getpid(), getattr(signal, sys.argv[1]))
    return real(name, *a, **k)
builtins.__import__ = imp
from treesway.cli import main
sys.exit(main(sys.argv[2:]))
"""


@pytest.mark.skipif(os.name != "posix", reason="POSIX signals")
@pytest.mark.parametrize("sig, rc, word", [("SIGINT", 130, "interrupted"), ("SIGTERM", 143, "terminated")])
@pytest.mark.parametrize("argv", [
    ["info", "--preset", "small"], ["simulate", "--preset", "small"], ["view", "--preset", "small"],
    ["render", "--preset", "small", "-o", "x.mp4"], ["render", "--preset", "small", "-o", "frames/"],
    ["analyze", "--preset", "small", "-o", "report"], ["analyze", "--wind", "-o", "wind"],
    ["export", "--preset", "small", "-o", "x.glb"], ["export", "--preset", "small", "-o", "x.vat"],
    ["export", "--preset", "small", "-o", "x.usdc"]])
def test_a_signal_while_the_command_is_still_importing_is_one_line(tmp_path, sig, rc, word, argv):
    """The handlers are installed before numpy and numba are imported (the
    first second of a cold start): Ctrl-C or SIGTERM then is one line, not a
    traceback or a silent death."""
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1] / "src")}
    proc = subprocess.run([sys.executable, "-c", _SIGNAL_DURING_IMPORT, sig, *argv], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.stderr.strip() == f"treesway {argv[0]}: {word}", proc.stderr
    assert proc.returncode == rc
    assert list(tmp_path.iterdir()) == []


_LONG_RUNS = [
    ["simulate", "--preset", "paper", "--seconds", "30000"],
    ["render", "--preset", "small", "--seconds", "300", "--size", "160x90", "-o", "x.mp4"],
    ["render", "--preset", "small", "--seconds", "300", "--size", "160x90", "-o", "frames/"],
    ["analyze", "--preset", "paper", "--seconds", "300", "-o", "report"],
    ["export", "--preset", "small", "--seconds", "300", "-o", "x.glb"],
    ["export", "--preset", "paper", "--seconds", "300", "-o", "x.vat"],
    ["export", "--preset", "small", "--seconds", "300", "-o", "x.usdc"],
]


@pytest.mark.skipif(os.name != "posix", reason="POSIX signals")
@pytest.mark.parametrize("argv", _LONG_RUNS, ids=lambda a: "-".join([a[0], a[-1]]))
def test_a_signal_in_the_middle_of_a_run_is_one_line_and_leaves_nothing(tmp_path, argv):
    """Ctrl-C a few seconds into a long run of every command and output kind:
    one line, exit 130, and nothing in the folder (no output, no temporary)."""
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1] / "src")}
    proc = subprocess.Popen([sys.executable, "-m", "treesway.cli", *argv], cwd=tmp_path, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    time.sleep(4.0)
    assert proc.poll() is None, "the run ended before the signal: make it longer"
    proc.send_signal(signal.SIGINT)
    # a signal is served when the compiled call it lands in returns (a bake
    # step, a key reduction): a few seconds here, so wait long enough
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == f"treesway {argv[0]}: interrupted", err
    # one error line; besides it only notes and the progress lines a run off a terminal prints
    # ("simulate: 900000 frames ...", "analyze cases: aero-leafy: ...", "compiling kernels, once, ...")
    progress = (f"treesway {argv[0]}: note", f"{argv[0]}: ", f"{argv[0]} ", "compiling kernels")
    assert len([ln for ln in err.strip().splitlines() if not ln.startswith(progress)]) == 1, err
    assert list(tmp_path.iterdir()) == []


def test_an_output_under_a_file_says_the_file_is_in_the_way(tmp_path, capsys):
    """-o out/a.mp4/x.mp4 with out/a.mp4 a file said "cannot create the
    folder ... (File exists)"; it names the file in the way. And a scene
    file given as --tree says where it goes."""
    from treesway.cli import main

    (tmp_path / "a.mp4").write_text("mine")
    assert main(["render", "--preset", "small", "--seconds", "0.1", "-o", str(tmp_path / "a.mp4" / "x.mp4")]) == 2
    err = capsys.readouterr().err
    assert f"'{tmp_path / 'a.mp4'}' is a file, not a folder" in err, err
    assert (tmp_path / "a.mp4").read_text() == "mine"
    scene = tmp_path / "s.toml"
    scene.write_text('[[tree]]\npreset = "small"\n')
    assert main(["info", "--tree", str(scene)]) == 2
    assert "(a scene file, TOML, goes with --scene" in capsys.readouterr().err


def test_folders_made_for_an_output_that_was_not_written_are_removed(tmp_path):
    """An interrupted or failed command left the folders it had made for its
    output (``render -o rd/sub/x.mp4`` stopped by Ctrl-C left ``rd/sub/``);
    the command line removes those that are still empty as it ends: not one
    that holds a file, nor one that was there before."""
    from treesway.fileio import made_folders_mark, prepare_output, remove_made_folders

    mark = made_folders_mark()  # (what this process made before: other tests')
    before = tmp_path / "was-here"
    before.mkdir()
    prepare_output(tmp_path / "rd" / "sub" / "x.mp4")
    prepare_output(tmp_path / "kept" / "y.glb")
    (tmp_path / "kept" / "y.glb").write_bytes(b"x")
    prepare_output(before / "z.glb")
    prepare_output(tmp_path / "a" / ".." / "was-here" / "w.glb")
    assert (tmp_path / "rd" / "sub").is_dir() and (tmp_path / "a").is_dir()
    removed = remove_made_folders(mark)
    assert not (tmp_path / "rd").exists() and not (tmp_path / "a").exists()
    assert (tmp_path / "kept" / "y.glb").exists() and before.is_dir()
    assert len(removed) == 3 and all(p.is_absolute() for p in removed)


def test_the_command_line_removes_only_its_own_folders_from_another_working_folder(tmp_path, monkeypatch):
    """A folder made by a library call before, under another working folder:
    a command afterwards removed the user's own empty folder of the same
    relative name (the paths were relative, and every earlier one was
    swept)."""
    from treesway.fileio import prepare_output

    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    monkeypatch.chdir(a)
    prepare_output("out/x.glb")  # the library's own: made in a/
    monkeypatch.chdir(b)
    (b / "out").mkdir()  # the user's, empty
    assert main(["info", "--preset", "small"]) == 0
    assert (b / "out").is_dir() and (a / "out").is_dir()


def test_an_output_named_through_dotdot_leaves_no_stray_folder(tmp_path, monkeypatch):
    """``export -o a/../b.glb`` wrote b.glb and left an empty ``a/``."""
    monkeypatch.chdir(tmp_path)
    assert main(["export", "--preset", "small", "--seconds", "0.2", "--quiet", "-o", "a/../b.glb"]) == 0
    assert (tmp_path / "b.glb").stat().st_size > 0 and not (tmp_path / "a").exists()
