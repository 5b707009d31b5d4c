"""A kill that cannot be caught (SIGKILL, power loss) while a set of files
replaces an earlier one -- a frames folder, an analyze folder -- never leaves
a mix: the next run finds the old set whole, or installs the new one whole,
removes the temporaries and says so in one line."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from treesway.cli import main
from treesway.fileio import recover_sets

MARKER = ".treesway-frames"
OWNED = r"frame_\d{5,}\.png"

OLD = {f"frame_{i:05d}.png": f"old {i}".encode() for i in range(4)}
NEW = {f"frame_{i:05d}.png": f"new {i}".encode() for i in range(2)}  # fewer frames: the old 2 and 3 go

# kill the writer at its n-th rename or removal (os.rename, os.replace, shutil.rmtree; -1: while it writes)
WRITER = textwrap.dedent("""
    import os, shutil, sys
    from treesway.fileio import FileSet
    folder, step = sys.argv[1], int(sys.argv[2])
    calls = [0]
    def killing(real):
        def move(*a, **k):
            if calls[0] == step:
                os._exit(9)
            calls[0] += 1
            return real(*a, **k)
        return move
    os.rename, os.replace = killing(os.rename), killing(os.replace)
    shutil.rmtree = killing(shutil.rmtree)
    with FileSet(folder, MARKER, OWNED, kind="treesway-frames") as fs:
        for i in range(2):
            fs.write_bytes(f"frame_{i:05d}.png", f"new {i}".encode())
        if step < 0:
            os._exit(9)
        fs.commit()
    print(calls[0])
""").replace("MARKER, OWNED", f"{MARKER!r}, {OWNED!r}")


def _kill_at(folder: Path, step: int) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", WRITER, str(folder), str(step)], capture_output=True, text=True,
                          env=os.environ, timeout=120)


def _old_set(folder: Path) -> None:
    folder.mkdir()
    for n, b in OLD.items():
        (folder / n).write_bytes(b)
    (folder / MARKER).write_text(json.dumps({"format": "treesway-frames", "files": list(OLD)}))
    (folder / "mine.txt").write_text("the user's file")


def _frames(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.name.startswith("frame_")}


def _leftovers(where: Path) -> list[str]:
    return [str(p) for p in where.rglob("*") if p.name.endswith((".partial", ".commit"))]


def test_every_rename_of_a_replacement_is_counted(tmp_path):
    _old_set(tmp_path / "fr")
    r = _kill_at(tmp_path / "fr", 10**6)  # never killed: how many steps the replacement takes
    assert r.returncode == 0, r.stderr
    assert int(r.stdout) == 1 + 5 + 3 + 1  # the commit rename, 5 old files (with the marker) out, 3 new in, clean-up
    assert _frames(tmp_path / "fr") == NEW and not _leftovers(tmp_path)


@pytest.mark.parametrize("step", range(-1, 10))
def test_a_kill_at_any_step_of_replacing_a_set_is_recovered_on_the_next_run(tmp_path, step):
    folder = tmp_path / "fr"
    _old_set(folder)
    r = _kill_at(folder, step)
    assert r.returncode == 9, r.stderr
    assert _leftovers(tmp_path), "the kill left nothing to recover"
    if step <= 0:  # killed before the set was committed: the old set was never touched
        assert _frames(folder) == OLD
    note = recover_sets(folder)
    assert note is not None and len(note.splitlines()) == 1 and note.startswith(f"-o: {str(folder)!r}")
    assert "killed" in note
    expected = OLD if step <= 0 else NEW
    assert _frames(folder) == expected, (step, note)
    assert json.loads((folder / MARKER).read_text())["files"] == list(expected)
    assert (folder / "mine.txt").read_text() == "the user's file"
    assert not _leftovers(tmp_path)
    assert recover_sets(folder) is None  # nothing left the second time


def test_a_kill_while_a_new_folder_is_written_leaves_a_temporary_the_next_run_removes(tmp_path):
    folder = tmp_path / "fr"
    r = _kill_at(folder, 0)  # the set is staged beside the folder, and killed before its rename
    assert r.returncode == 9 and not folder.exists() and _leftovers(tmp_path)
    note = recover_sets(folder)
    assert note is not None and "removed 1 unfinished temporary folder" in note
    assert not _leftovers(tmp_path) and list(tmp_path.iterdir()) == []


def test_a_running_writer_s_temporary_is_left_alone(tmp_path):
    folder = tmp_path / "fr"
    _old_set(folder)
    mine = folder / f".treesway-p{os.getpid()}-abcdefgh.partial"  # this process is alive
    mine.mkdir()
    assert recover_sets(folder) is None and mine.is_dir()


def test_analyze_says_what_it_recovered(tmp_path, capsys):
    from treesway.cli.analyze import _recover

    folder = tmp_path / "report"
    _old_set(folder)
    assert _kill_at(folder, 3).returncode == 9
    _recover(folder)
    err = capsys.readouterr().err.strip()
    assert err.startswith("treesway analyze: note: -o:") and len(err.splitlines()) == 1
    assert _frames(folder) == NEW and not _leftovers(tmp_path)


def test_render_into_a_frames_folder_a_killed_run_left_says_so_and_works(tmp_path, capsys, ctx):
    folder = tmp_path / "fr"
    _old_set(folder)
    assert _kill_at(folder, 4).returncode == 9
    assert main(["render", "--preset", "small", "--seconds", "0.2", "--fps", "10", "--size", "32x32",
                 "--warmup", "0", "--quiet", "-o", str(folder)]) == 0
    err = capsys.readouterr().err.strip()
    assert err.startswith("treesway render: note: -o:") and "killed" in err and len(err.splitlines()) == 1
    frames = _frames(folder)
    assert frames and all(b.startswith(b"\x89PNG") for b in frames.values())  # the new run's frames
    assert (folder / "mine.txt").read_text() == "the user's file" and not _leftovers(tmp_path)


def test_export_into_a_vat_folder_a_killed_run_left_says_so(tmp_path, capsys):
    pytest.importorskip("pygltflib")
    folder = tmp_path / "x.vat"
    run = ["export", "--preset", "small", "--seconds", "0.5", "--fps", "10", "--warmup", "0", "--quiet",
           "-o", str(folder)]
    assert main(run) == 0
    (folder / "mine.txt").write_text("the user's file")
    assert _kill_at(folder, -1).returncode == 9  # a writer killed while it wrote its set into the folder
    capsys.readouterr()
    assert main(run) == 0
    err = capsys.readouterr().err.strip()
    assert err.startswith("treesway export: note: -o:") and "removed 1 unfinished" in err
    assert not _leftovers(tmp_path) and (folder / "mine.txt").exists()


# ---------------------------------------------------------------------------
# single files: the temporary beside the output
# ---------------------------------------------------------------------------

# write OUT through its temporary (atomic_path) and die half way, as SIGKILL would
FILE_WRITER = textwrap.dedent("""
    import os, sys
    from treesway.fileio import atomic_path
    with atomic_path(sys.argv[1], sys.argv[2]) as tmp:
        with open(tmp, "wb") as f:
            f.write(b"half a file")
            f.flush()
            os._exit(9)
""")


def _kill_file_writer(out: Path, suffix: str = "") -> list[Path]:
    r = subprocess.run([sys.executable, "-c", FILE_WRITER, str(out), suffix], capture_output=True, text=True,
                       env=os.environ, timeout=120)
    assert r.returncode == 9, r.stderr
    left = [p for p in out.parent.iterdir() if ".partial" in p.name]
    assert len(left) == 1 and left[0].name.startswith(f".{out.name}.p"), left  # the writer's pid in the name
    return left


def test_a_killed_writer_s_temporary_file_is_removed_by_the_next_run_into_that_output(tmp_path):
    from treesway.fileio import recover_file

    out = tmp_path / "clip.mp4"
    out.write_bytes(b"the earlier video")
    left = _kill_file_writer(out, ".mp4")
    assert left[0].name.endswith(".partial.mp4")
    (tmp_path / ".other.mp4.p1-abcdefgh.partial.mp4").write_bytes(b"another output's")  # not clip.mp4's
    note = recover_file(out)
    assert note == (f"-o: {str(out)!r}: an earlier run was killed while writing it; removed its unfinished "
                    f"temporary file {left[0].name!r} (the earlier file was never touched)")
    assert sorted(p.name for p in tmp_path.iterdir()) == [".other.mp4.p1-abcdefgh.partial.mp4", "clip.mp4"]
    assert out.read_bytes() == b"the earlier video"
    assert recover_file(out) is None  # nothing left the second time


def test_a_running_writer_s_temporary_file_is_left_alone(tmp_path):
    from treesway.fileio import atomic_path, recover_file

    out = tmp_path / "x.glb"
    with atomic_path(out) as tmp:  # this process is alive and writing
        tmp.write_bytes(b"being written")
        assert recover_file(out) is None and tmp.exists()
        (tmp_path / f".x.glb.p{os.getpid()}-abcdefgh.partial.glb").write_bytes(b"mine too")
        assert recover_file(out) is None
    assert out.read_bytes() == b"being written"


def test_export_to_a_file_a_killed_run_left_a_temporary_of_says_so(tmp_path, capsys):
    out = tmp_path / "x.glb"
    _kill_file_writer(out)
    assert main(["export", "--preset", "small", "--seconds", "0.2", "--warmup", "0", "--quiet", "-o", str(out)]) == 0
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"treesway export: note: -o: {str(out)!r}: an earlier run was killed while writing it; "
                          "removed its unfinished temporary file '.x.glb.p") and len(err.splitlines()) == 1, err
    assert [p.name for p in tmp_path.iterdir()] == ["x.glb"]


def test_any_writer_of_the_output_removes_a_killed_one_s_temporary(tmp_path):
    from treesway.fileio import atomic_write_bytes

    out = tmp_path / "tree.json"
    _kill_file_writer(out)
    atomic_write_bytes(out, b"{}")  # the library, with no command line to say it: removed quietly
    assert [p.name for p in tmp_path.iterdir()] == ["tree.json"]
