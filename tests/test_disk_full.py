"""A full disk is one line naming the output (-o), and leaves nothing behind.

Each case runs twice where it can: on a real, nearly full file system (a
small tmpfs, mounted only where the tests run as root and may mount one;
skipped elsewhere) and with the write path made to fail with ENOSPC
(always)."""

from __future__ import annotations

import errno
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from treesway import ParameterError
from treesway.cli import main

EXPORT = ["export", "--preset", "small", "--seconds", "0.5", "--fps", "10", "--warmup", "0", "--quiet"]
NOSPACE = os.strerror(errno.ENOSPC)


def _listing(folder: Path) -> dict[str, bytes]:
    """Every file and folder below ``folder``, hidden ones included (name -> bytes, b'' for a folder)."""
    return {str(p.relative_to(folder)): (b"" if p.is_dir() else p.read_bytes()) for p in sorted(folder.rglob("*"))}


def _one_line(err: str, command: str, out: Path) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"treesway {command}: error: -o: cannot write {str(out)!r}"), err
    assert NOSPACE in lines[0] and ".partial" not in lines[0] and "Error in" not in lines[0], err


@pytest.fixture
def small_disk(tmp_path):
    """A 256 KiB tmpfs, filled to its last 4 KiB (a file ``fill``); skipped where none can be mounted."""
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a small file system needs root")
    disk = tmp_path / "disk"
    disk.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(disk)], capture_output=True)
    if r.returncode:
        pytest.skip(f"cannot mount a tmpfs: {r.stderr.decode(errors='replace').strip()}")
    try:
        fd = os.open(disk / "fill", os.O_WRONLY | os.O_CREAT, 0o644)
        try:
            with pytest.raises(OSError):
                while True:
                    os.write(fd, b"\0" * 4096)
        finally:
            os.close(fd)
        os.truncate(disk / "fill", max(os.path.getsize(disk / "fill") - 4096, 0))
        yield disk
    finally:
        subprocess.run(["umount", "-l", str(disk)], capture_output=True)


FORMATS = [".glb", ".npz", ".csv", ".vat", ".usda", ".usdc", ".usdz"]


def _needs(ext: str) -> None:
    pytest.importorskip("pygltflib")
    if ext.startswith(".usd"):
        pytest.importorskip("pxr")


@pytest.mark.parametrize("ext", FORMATS)
def test_export_onto_a_full_disk_is_one_line_naming_the_output(small_disk, capsys, ext):
    _needs(ext)
    out = small_disk / f"x{ext}"
    before = _listing(small_disk)
    assert main([*EXPORT, "-o", str(out)]) == 2
    _one_line(capsys.readouterr().err, "export", out)
    assert _listing(small_disk) == before  # no temporary file, no partial folder


@pytest.mark.parametrize("ext", [".glb", ".usda"])
def test_export_onto_a_full_disk_keeps_the_old_file(small_disk, capsys, ext):
    _needs(ext)
    out = small_disk / f"x{ext}"
    out.write_bytes(b"the old output")
    before = _listing(small_disk)
    assert main([*EXPORT, "-o", str(out)]) == 2
    _one_line(capsys.readouterr().err, "export", out)
    assert _listing(small_disk) == before


def _noise(n: int = 40, size: int = 96):
    rng = np.random.default_rng(1)
    return [rng.integers(0, 256, (size, size, 3), dtype=np.uint8) for _ in range(n)]


def _write_frames(out: Path) -> None:
    from treesway.render.video import open_writer

    frames = _noise()
    with open_writer(out, 10, (frames[0].shape[1], frames[0].shape[0])) as w:
        for f in frames:
            w.write(f)
        w.close()


@pytest.mark.parametrize("name", ["x.mp4", "x.gif", "frames"])
def test_video_and_frames_onto_a_full_disk_are_one_line_naming_the_output(small_disk, name):
    pytest.importorskip("PIL")
    if name.endswith(".mp4"):
        pytest.importorskip("av")
    out = small_disk / name
    before = _listing(small_disk)
    with pytest.raises(ParameterError) as e:
        _write_frames(out)
    assert str(e.value).startswith(f"-o: cannot write {str(out)!r}") and NOSPACE in str(e.value)
    assert ".partial" not in str(e.value)
    assert _listing(small_disk) == before


# --- the same with the write path made to fail (runs everywhere) ---------------------------------


def _enospc(*a, **k):
    raise OSError(errno.ENOSPC, NOSPACE)


@pytest.mark.parametrize("ext", [".glb", ".npz", ".csv", ".vat"])
def test_export_when_a_write_fails_for_space_is_one_line(tmp_path, capsys, monkeypatch, ext):
    _needs(ext)
    out = tmp_path / f"x{ext}"
    (tmp_path / "x.vat").mkdir()  # an earlier VAT set ...
    assert main([*EXPORT, "-o", str(tmp_path / "x.vat")]) == 0
    (tmp_path / "x.glb").write_bytes(b"old")  # ... and an earlier file stay as they are
    capsys.readouterr()
    before = _listing(tmp_path)
    monkeypatch.setattr(os, "fsync", _enospc)
    assert main([*EXPORT, "-o", str(out)]) == 2
    _one_line(capsys.readouterr().err, "export", out)
    assert _listing(tmp_path) == before


USD_FULL = ("\n\tError in 'pxrInternal::ArFilesystemWritableAsset::Write' at line 78 in file x.cpp : "
            f"'Error occurred writing file: {NOSPACE}'\n\tError in 'pxrInternal::Sdf_TextOutput::_FlushBuffer' "
            "at line 204 in file fileIO.h : 'Failed to write bytes'")


@pytest.mark.parametrize("ext", [".usda", ".usdc", ".usdz"])
def test_usd_onto_a_full_disk_prints_no_usd_errors(tmp_path, capsys, monkeypatch, ext):
    _needs(ext)
    from pxr import Sdf, Tf

    def save(self, force=False):
        raise Tf.ErrorException(USD_FULL)

    monkeypatch.setattr(Sdf.Layer, "Save", save)
    out = tmp_path / f"x{ext}"
    assert main([*EXPORT, "-o", str(out)]) == 2
    _one_line(capsys.readouterr().err, "export", out)
    assert list(tmp_path.iterdir()) == []


def test_a_usdz_package_usd_says_it_wrote_but_left_empty_is_refused(tmp_path, capsys, monkeypatch):
    _needs(".usdz")
    from pxr import UsdUtils

    def empty_package(asset, target, *a):
        Path(target).write_bytes(b"")  # what usd-core does on a full disk, and returns True
        return True

    monkeypatch.setattr(UsdUtils, "CreateNewUsdzPackage", empty_package)
    monkeypatch.setattr(shutil, "disk_usage", lambda p: shutil._ntuple_diskusage(10**6, 10**6, 0))
    out = tmp_path / "x.usdz"
    assert main([*EXPORT, "-o", str(out)]) == 2
    _one_line(capsys.readouterr().err, "export", out)
    assert list(tmp_path.iterdir()) == []


def test_frames_when_a_png_write_fails_for_space_are_one_line(tmp_path, monkeypatch):
    pytest.importorskip("PIL")
    from PIL import Image

    real = Image.Image.save
    calls = []

    def save(self, fp, *a, **k):
        calls.append(fp)
        if len(calls) > 3:
            raise OSError(errno.ENOSPC, NOSPACE)
        return real(self, fp, *a, **k)

    monkeypatch.setattr(Image.Image, "save", save)
    for out in (tmp_path / "frames", tmp_path / "x.png"):
        with pytest.raises(ParameterError) as e:
            _write_frames(out)
        assert str(e.value).startswith(f"-o: cannot write {str(out)!r}") and NOSPACE in str(e.value)
    assert list(tmp_path.iterdir()) == []


def test_mp4_when_the_encoder_cannot_write_is_one_line(tmp_path, monkeypatch):
    av = pytest.importorskip("av")
    real_open = av.open

    class Full:
        def __init__(self, container):
            self._c, self._n = container, 0

        def mux(self, packet):
            self._n += 1
            if self._n > 2:
                raise OSError(errno.ENOSPC, NOSPACE, "/somewhere/.x.mp4.abc.partial.mp4")
            return self._c.mux(packet)

        def __getattr__(self, name):
            return getattr(self._c, name)

    monkeypatch.setattr(av, "open", lambda *a, **k: Full(real_open(*a, **k)))
    out = tmp_path / "x.mp4"
    with pytest.raises(ParameterError) as e:
        _write_frames(out)
    assert str(e.value).startswith(f"-o: cannot write {str(out)!r}") and NOSPACE in str(e.value)
    assert ".partial" not in str(e.value)
    assert list(tmp_path.iterdir()) == []
