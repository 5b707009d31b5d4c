"""Writing frames: MP4 (H.264 through PyAV), GIF (Pillow, one shared
palette), a single PNG still, or a folder of PNG frames -- chosen by the
output path. Every writer works on a temporary path next to the output and
renames it into place on :meth:`FrameWriter.close`; :meth:`FrameWriter.abort`
(or any error) removes it, so no half-written output is ever left.

A frames folder carries a marker file, ``.treesway-frames``, listing the
frames it holds. An existing folder is used only if it is empty or has that
marker; then only the frames the marker lists are replaced, every other file
stays. Any other existing folder is refused before any work.
"""

from __future__ import annotations

import os
import queue
import threading
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from treesway import fileio
from treesway.fileio import FileSet, atomic_path, discard, finish, prepare_output, read_marker, temp_beside
from treesway.validate import ParameterError

U8 = NDArray[np.uint8]
KINDS = {".mp4": "mp4", ".gif": "gif", ".png": "png", "": "frames"}
FRAMES_MARKER = ".treesway-frames"
"""The marker file of a frames folder: JSON ``{"format": "treesway-frames", "files": [...]}``."""
FRAME_NAME = r"frame_\d{5,}\.png"


def output_kind(path: Path | str) -> str:
    """``mp4``, ``gif``, ``png`` (one still) or ``frames`` (a folder of PNGs:
    a path without an extension). Raises ParameterError for anything else."""
    if not str(path).strip():
        raise ParameterError("-o: got an empty name, expected a file name ending in .mp4, .gif, .png (one still) "
                             "or a folder name without an extension (PNG frames)")
    p = Path(path)
    ext = p.suffix.lower()
    s = str(path)
    if s.endswith(("/", os.sep)) and ext in KINDS and ext:  # (a Path drops the slash: pass the string)
        raise ParameterError(f"-o: got {s!r}, a folder name with the extension {ext!r}; expected a file name "
                             f"({s.rstrip('/' + os.sep)!r}) for {ext} output, or a folder name without an "
                             "extension for PNG frames")
    if p.is_dir() and ext in KINDS and ext:
        raise ParameterError(f"-o: {str(path)!r} is an existing folder, expected a file name for {ext} "
                             "output (or a folder name without an extension for PNG frames)")
    if str(path).endswith(("/", os.sep)) or (p.exists() and p.is_dir()):
        return "frames"
    if ext not in KINDS:
        raise ParameterError(f"-o: unknown output type {ext!r} in {str(path)!r}, expected .mp4, .gif, .png "
                             "(one still) or a folder name without an extension (PNG frames)")
    return KINDS[ext]


def check_writable(path: Path | str) -> Path:
    """Create the output's parent folder if needed and prove, with a real
    temporary file, that the output can be created there (see
    :func:`treesway.fileio.prepare_output`); ParameterError otherwise.
    Returns the path (``~`` expanded)."""
    kind = output_kind(path)
    if kind == "frames":
        check_frames_folder(path)
        if Path(path).expanduser().is_dir():  # the frames are staged inside it: prove that works
            prepare_output(Path(path).expanduser() / FRAMES_MARKER)
    p = prepare_output(path, folder_ok=(kind == "frames"))
    if kind == "frames" and p.exists() and not p.is_dir():
        raise ParameterError(f"-o: {str(path)!r} is a file, expected a folder name for PNG frames")
    return p


def check_frames_folder(path: Path | str) -> None:
    """An existing frames folder must be empty or one this program wrote (it
    has the marker file); otherwise ParameterError: its files are never
    replaced or removed."""
    p = Path(path).expanduser()
    fileio.recover_sets(p)  # what a killed run left: its new frames finished, its temporaries removed
    if not p.is_dir():
        return
    try:
        empty = not any(p.iterdir())
    except OSError as e:
        raise ParameterError(f"-o: cannot read the folder {str(path)!r} ({e.strerror or e})") from None
    if not empty and read_marker(p, FRAMES_MARKER, FRAME_NAME) is None:
        raise ParameterError(f"-o: {str(path)!r} is a folder that holds other files (it was not written by "
                             "treesway render); give a new folder name or an empty folder for PNG frames")


class FrameWriter:
    """Base writer: ``write(rgb)`` per frame, then ``close()`` (or ``abort()``).
    Also a context manager that aborts on an exception."""

    def __init__(self, path: Path, fps: float, size: tuple[int, int]):
        self.path = Path(path)
        self.fps = float(fps)
        self.size = (int(size[0]), int(size[1]))
        self.frames = 0

    def write(self, rgb: U8) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def close(self) -> Path:  # pragma: no cover - abstract
        raise NotImplementedError

    def abort(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            self.abort()
            if isinstance(exc, OSError):  # a full disk and the like: one line naming the output, not the temporary
                raise ParameterError(f"-o: cannot write {str(self.path)!r} ({exc.strerror or exc})") from None
        return False


class Mp4Writer(FrameWriter):
    """H.264 (libx264, yuv420p) in MP4 through PyAV, encoded on a background
    thread so rendering and encoding overlap. Odd sizes are padded by one
    edge pixel to the even size yuv420p needs.

    Args:
        crf: constant rate factor, lower is better quality. Default 20.
        preset: x264 speed preset. Default ``veryfast``.
    """

    def __init__(self, path: Path, fps: float, size: tuple[int, int], crf: int = 20, preset: str = "veryfast"):
        import av

        super().__init__(path, fps, size)
        self.tmp = temp_beside(self.path, ".mp4")
        w, h = self.size
        self.enc_size = (w + (w & 1), h + (h & 1))
        try:
            self.container = av.open(str(self.tmp), mode="w", format="mp4")
        except OSError as e:
            discard(self.tmp)
            raise ParameterError(f"-o: cannot write {str(self.path)!r} ({e.strerror or e})") from None
        except BaseException:
            discard(self.tmp)
            raise
        rate = Fraction(self.fps).limit_denominator(1001)
        self.stream = self.container.add_stream("libx264", rate=rate)
        self.stream.width, self.stream.height = self.enc_size
        self.stream.pix_fmt = "yuv420p"
        self.stream.options = {"crf": str(crf), "preset": preset, "movflags": "+faststart"}
        self._av = av
        self._q: queue.Queue = queue.Queue(maxsize=6)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="treesway-encode", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            while True:
                rgb = self._q.get()
                if rgb is None:
                    break
                frame = self._av.VideoFrame.from_ndarray(rgb, format="rgb24")
                for packet in self.stream.encode(frame):
                    self.container.mux(packet)
            for packet in self.stream.encode():
                self.container.mux(packet)
        except BaseException as e:  # reported on the caller's thread
            self._error = e
            while True:  # drain so the producer never blocks
                try:
                    if self._q.get_nowait() is None:
                        break
                except queue.Empty:
                    break

    def _raise_error(self) -> None:
        e = self._error
        if isinstance(e, OSError):  # the disk is full (the writer names the output, not the temporary)
            raise OSError(e.errno, e.strerror or str(e))
        raise RuntimeError(f"video encoder failed: {e}")

    def write(self, rgb: U8) -> None:
        if self._error is not None:
            self._raise_error()
        w, h = self.enc_size
        if rgb.shape[1] != w or rgb.shape[0] != h:
            rgb = np.pad(rgb, ((0, h - rgb.shape[0]), (0, w - rgb.shape[1]), (0, 0)), mode="edge")
        self._q.put(np.ascontiguousarray(rgb))
        self.frames += 1

    def close(self) -> Path:
        self._q.put(None)
        self._thread.join()
        try:
            self.container.close()  # writes the index (+faststart moves it to the front): the disk may fill here
        except BaseException:
            discard(self.tmp)
            raise
        if self._error is not None:
            discard(self.tmp)
            self._raise_error()
        return finish(self.tmp, self.path)

    def abort(self) -> None:
        try:
            self._error = self._error or RuntimeError("aborted")
            self._q.put(None, timeout=5)
            self._thread.join(timeout=10)
            self.container.close()
        except Exception:
            pass
        discard(self.tmp)


def _arrow_shades(n: int = 8) -> list[int]:
    """The wind arrow's colour lit from dim to bright, sRGB bytes (flat):
    kept in a GIF's palette, which is fitted to the first frame's area and
    had no orange for a mark of a few hundred pixels (the arrow came out
    green)."""
    from .renderer import Look

    lin = np.asarray(Look().arrow_color, np.float64)
    out: list[int] = []
    for k in np.linspace(0.35, 1.4, n):
        c = np.clip(lin * k, 0.0, 1.0)
        srgb = np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)
        out += [int(round(255 * v)) for v in srgb]
    return out


def gif_delays_ms(n: int, fps: float) -> list[int]:
    """Each of ``n`` frames' delay in a GIF at ``fps``, ms: GIF counts in
    1/100 s, so each frame takes the whole centiseconds that keep the clip's
    time (at 30 fps 3, 3, 4, 3, 3, 4, ...: one delay of 3 cs for every
    frame played 30 frames in 0.9 s); at least 2 cs (viewers play a shorter
    delay as 10 cs), so above 50 fps a GIF plays slow."""
    ends = [round((k + 1) * 100.0 / fps) for k in range(n)]
    out, last = [], 0
    for e in ends:
        d = max(2, e - last)
        out.append(10 * d)
        last += d
    return out


class GifWriter(FrameWriter):
    """Animated GIF through Pillow: frames kept (as palette images) until
    :meth:`close`, all quantised to one 255-colour palette taken from the
    first frame (247 colours) and the wind arrow's shades (8), so colours do
    not flicker and the arrow keeps its colour. GIF timing is in 1/100 s."""

    def __init__(self, path: Path, fps: float, size: tuple[int, int]):
        super().__init__(path, fps, size)
        self._frames: list = []
        self._palette: Any = None

    def write(self, rgb: U8) -> None:
        from PIL import Image

        img = Image.fromarray(np.ascontiguousarray(rgb), "RGB")
        if self._palette is None:
            shades = _arrow_shades()
            fitted = img.quantize(colors=255 - len(shades) // 3, method=Image.Quantize.MEDIANCUT)
            colours = (fitted.getpalette() or [])[:3 * (255 - len(shades) // 3)]
            colours += [0] * (3 * (255 - len(shades) // 3) - len(colours))  # (a frame of fewer colours)
            self._palette = Image.new("P", (1, 1))
            self._palette.putpalette(colours + shades)
        self._frames.append(img.quantize(palette=self._palette, dither=Image.Dither.FLOYDSTEINBERG))
        self.frames += 1

    def close(self) -> Path:
        try:
            duration = gif_delays_ms(len(self._frames), self.fps)
            with atomic_path(self.path, ".gif") as tmp:
                self._frames[0].save(tmp, format="GIF", save_all=True, append_images=self._frames[1:],
                                     duration=duration, loop=0, optimize=False, disposal=1)
        finally:
            self._frames.clear()
        return self.path

    def abort(self) -> None:
        self._frames.clear()


class PngWriter(FrameWriter):
    """One PNG still (the first frame written)."""

    def __init__(self, path: Path, fps: float, size: tuple[int, int]):
        super().__init__(path, fps, size)
        self._first: U8 | None = None

    def write(self, rgb: U8) -> None:
        if self._first is None:
            self._first = np.ascontiguousarray(rgb)
        self.frames += 1

    def close(self) -> Path:
        from PIL import Image

        if self._first is None:
            raise RuntimeError("no frame was rendered")
        with atomic_path(self.path, ".png") as tmp:
            Image.fromarray(self._first, "RGB").save(tmp, format="PNG")
        return self.path

    def abort(self) -> None:
        self._first = None


class PngFolderWriter(FrameWriter):
    """A folder of ``frame_00000.png``... and the marker ``.treesway-frames``,
    written as a :class:`treesway.fileio.FileSet`: a new folder appears whole
    (with the usual mode, ``0777 & ~umask``) on :meth:`close`; in a folder
    written before, the new frames replace the old ones and nothing else."""

    def __init__(self, path: Path, fps: float, size: tuple[int, int]):
        super().__init__(Path(str(path).rstrip("/" + os.sep) or str(path)), fps, size)
        check_frames_folder(self.path)
        self.files = FileSet(self.path, FRAMES_MARKER, FRAME_NAME, kind="treesway-frames")
        self.tmp = self.files.tmp

    def write(self, rgb: U8) -> None:
        from PIL import Image

        Image.fromarray(np.ascontiguousarray(rgb), "RGB").save(self.files.path(f"frame_{self.frames:05d}.png"),
                                                               format="PNG", compress_level=1)
        self.frames += 1

    def close(self) -> Path:
        return self.files.commit()

    def abort(self) -> None:
        self.files.discard()


def open_writer(path: Path | str, fps: float, size: tuple[int, int]) -> FrameWriter:
    """The writer for ``path``'s kind (see :func:`output_kind`)."""
    kind = output_kind(path)
    p = check_writable(path)
    cls = {"mp4": Mp4Writer, "gif": GifWriter, "png": PngWriter, "frames": PngFolderWriter}[kind]
    return cls(p, fps, size)
