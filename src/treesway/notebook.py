"""treesway in Jupyter: inline videos and tables, no window and no server.

::

    import treesway
    from treesway.scene import Scene

    scene = Scene.from_preset("paper")
    treesway.info(scene)                              # a table
    treesway.show(scene, seconds=4, size=(480, 270))  # an inline <video>
    treesway.compare(scene, "aero,spring")            # two methods side by side
    treesway.compare(scene, "paper,full")             # the paper's model beside whole-tree dynamics

:func:`show` and :func:`compare` render offscreen (the headless GL context of
``treesway render``), encode an H.264 MP4 in a temporary folder, and return a
:class:`Video` that the notebook shows as an HTML5 ``<video>`` with the MP4
embedded as base64 (it stays in the saved notebook). Importing this module
loads no GL, video or plotting library; they load when a video is made.
"""

from __future__ import annotations

import base64
import html
import math
import os
import tempfile
from pathlib import Path
from typing import Any

from . import validate
from .validate import ParameterError

MAX_VIDEO_FRAMES = 100_000
"""Most frames :func:`show` renders."""


class Video:
    """An MP4 clip that shows inline in a notebook (``_repr_html_``).

    Attributes:
        data: the MP4 file's bytes (H.264, yuv420p).
        size: (width, height), pixels.
        fps: frames per second.
        n_frames: number of frames.
    """

    def __init__(self, data: bytes, size: tuple[int, int], fps: float, n_frames: int):
        self.data = bytes(data)
        self.size = (int(size[0]), int(size[1]))
        self.fps = float(fps)
        self.n_frames = int(n_frames)

    @property
    def duration_s(self) -> float:
        """Length of the clip, s."""
        return self.n_frames / self.fps

    def _repr_html_(self) -> str:
        b64 = base64.b64encode(self.data).decode("ascii")
        w, h = self.size
        return (f'<video width="{w}" height="{h}" controls autoplay loop muted playsinline>'
                f'<source type="video/mp4" src="data:video/mp4;base64,{b64}">'
                "Your browser cannot play H.264 MP4 video.</video>")

    def __repr__(self) -> str:
        w, h = self.size
        return (f"<treesway Video {w}x{h}, {self.n_frames} frames at {self.fps:g} fps "
                f"({self.duration_s:.2f} s), {len(self.data) / 1e3:.0f} kB MP4>")

    def save(self, path: str | os.PathLike) -> Path:
        """Write the MP4 to ``path`` (atomically: never half a file), a name
        ending in ``.mp4`` (a ``.gif`` or ``.png`` name would hold MP4 bytes:
        the command `treesway render` writes those). Returns the path."""
        from .fileio import atomic_write_bytes, prepare_output

        suffix = Path(os.fspath(path)).suffix
        if suffix.lower() != ".mp4":
            raise ParameterError(f"path: got {os.fspath(path)!r}, expected a name ending in .mp4 (the video is "
                                 "MP4; the command treesway render writes .gif and .png)")
        p = prepare_output(path, name="path")
        atomic_write_bytes(p, self.data, name="path")
        return p


def show(*scenes: Any, seconds: float = 4.0, fps: float = 24.0, size: tuple[int, int] = (640, 360),
         camera: Any = None, warmup_s: float = 0.0, captions: list[str] | None = None, samples: int = 0,
         leaves: bool = True, arrow: bool = True, progress: bool = False) -> Video:
    """Render scenes to an inline video (several scenes: side by side).

    The scenes are stepped in place, not copied: ``warmup_s`` first, then
    ``1 / fps`` s a frame; frame 0 shows each scene as it is after the
    warm-up, and each is left where the last frame shows it (``warmup_s +
    (frames - 1) / fps`` s later), so a second ``show``, a ``bake`` or a
    ``save`` continues from there. To keep a scene where it is, show a copy:
    ``show(scene.copy())`` (:func:`compare` shows copies). The MP4 is
    embedded in the notebook (the ``paper`` tree at 480x270: about 0.1 MB per
    second of video).

    Args:
        *scenes: one or more :class:`~treesway.scene.Scene`; each gets an equal
            share of the frame's width.
        seconds: video length, s of simulated time (> 0). Default 4.
        fps: frames per second, 1/s (> 0, at most 240). Default 24.
        size: (width, height) of the whole frame, pixels, each 16..8192.
            Default (640, 360).
        camera: a preset name (``front``, ``three-quarter``, ``side``, ``top``,
            ``close``, ``overview``, ``walk``), ``"AZIMUTH,ELEVATION,DISTANCE"``
            (degrees, degrees, m), a :class:`~treesway.render.camera.Camera`, or
            None for each scene's default. Default None.
        warmup_s: simulated time before the first frame, s (>= 0). Default 0.
        captions: one caption per scene, drawn at the top of its view.
            Default none.
        samples: MSAA samples, 0 = off. Default 0.
        leaves: draw the leaves. Default True.
        arrow: draw the wind arrow. Default True.
        progress: show a progress bar while rendering. Default False.

    Returns:
        the :class:`Video`; a notebook shows it when it is a cell's value.

    Raises:
        ParameterError: a bad setting, before anything is rendered.
        GLUnavailable: no OpenGL 3.3 context could be made.
    """
    from .render.api import check_scene, check_size
    from .render.camera import resolve_camera
    from .render.headless import RenderSettings, render_scenes

    if not scenes:
        raise ParameterError("show: expected at least one scene")
    for i, sc in enumerate(scenes):
        check_scene(sc, "show: scene" if len(scenes) == 1 else f"show: scene {i + 1}")
    if len({id(sc) for sc in scenes}) < len(scenes):
        raise ParameterError("show: the same scene twice (it would be stepped twice a frame); show a copy: "
                             "show(scene, scene.copy())")
    samples = validate.integer("samples", samples, min=0, max=64)
    seconds = validate.positive("seconds", seconds, "s")
    fps = validate.number("fps", fps, min=0.0, min_inclusive=False, max=240.0, unit="frames/s")
    warmup_s = validate.non_negative("warmup_s", warmup_s, "s")
    w, h = check_size(size)
    n_frames = max(1, int(round(seconds * fps)))
    if n_frames > MAX_VIDEO_FRAMES:
        raise ParameterError(f"show: {n_frames} frames, expected at most {MAX_VIDEO_FRAMES} (fewer seconds or a "
                             "lower fps)")
    if w // len(scenes) < 16:
        raise ParameterError(f"size: width {w} px for {len(scenes)} views, expected at least 16 px a view")
    caps = [str(c) for c in (captions or [])]
    if len(caps) > len(scenes):
        raise ParameterError(f"captions: got {len(caps)}, expected at most one per scene ({len(scenes)})")
    for sc in scenes:
        resolve_camera(sc, camera, (w // len(scenes)) / h)  # a bad camera fails before any GL work
    settings = RenderSettings(seconds=seconds, fps=fps, size=(w, h), camera=camera, samples=samples,
                              warmup=warmup_s, leaves=leaves, arrow=arrow, progress=progress, captions=caps)
    with tempfile.TemporaryDirectory(prefix="treesway-") as d:
        stats = render_scenes(Path(d) / "clip.mp4", list(scenes), settings)
        data = Path(stats["path"]).read_bytes()
    return Video(data, (w, h), fps, stats["frames"])


def compare(scene: Any, what: str = "aero,spring", **kwargs: Any) -> Video:
    """Two variants of ``scene`` side by side in one inline video, as
    ``treesway render --compare`` does.

    Both start from a copy of the scene's current state, in the same wind
    with the same seed; ``scene`` itself is not stepped.

    Args:
        scene: a :class:`~treesway.scene.Scene`.
        what: ``"aero,spring"`` (the aerodynamic method beside the spring
            baseline), ``"spring,aero"``, ``"paper,full"`` or
            ``"full,paper"`` (the aero method's two models: the paper's, trunk
            held, beside whole-tree dynamics, trunk swaying), ``"leafy,leafless"``
            or ``"leafless,leafy"`` (the tree with and without its leaves, in
            the scene's dynamics). A method or model compared takes its own
            defaults, as it would alone, except a trunk hold the scene chose
            against its model's default
            (:meth:`~treesway.dynamics.DynamicsParams.variant`). Default
            ``aero,spring``.
        **kwargs: the settings of :func:`show` (``seconds``, ``fps``,
            ``size``, ``camera``, ``warmup_s``, ...). ``captions`` default to
            the names of the variants.

    Returns:
        the :class:`Video`.
    """
    from .model import without_leaves
    from .render.api import check_scene
    from .render.headless import COMPARES, compare_captions

    check_scene(scene, "compare: scene")
    key = str(what).replace(" ", "")
    kind = COMPARES.get(key)
    if kind is None:
        raise ParameterError(f"compare: got {what!r}, expected one of {', '.join(COMPARES)}")
    names = key.split(",")
    if kind in ("method", "model"):
        if kind == "model" and scene.sim.params.method != "aero":
            raise ParameterError(f"compare: got {what!r}, which compares the aero method's two models, but the "
                                 "scene runs the spring method")
        variants = [scene.sim.params.variant(**{kind: n}) for n in names]
        scenes = [scene.copy(dynamics=d) for d in variants]
        captions = compare_captions(names, kind, variants)
    else:
        if not scene.model.has_leaves:
            raise ParameterError(f"compare: got {what!r}, but tree {scene.model.name!r} has no leaves")
        bare = without_leaves(scene.model)
        scenes = [scene.copy() if n == "leafy" else scene.copy(model=bare) for n in names]
        captions = names
    kwargs.setdefault("captions", captions)
    return show(*scenes, **kwargs)


class Table(dict):
    """A dict that a notebook shows as a two-column table (``_repr_html_``).

    Attributes:
        title: the table's caption.
    """

    def __init__(self, data: dict[str, Any] | None = None, title: str = ""):
        super().__init__(data or {})
        self.title = title

    def _repr_html_(self) -> str:
        rows = "".join(f"<tr><th style='text-align:left'>{html.escape(str(k))}</th>"
                       f"<td style='text-align:left'>{html.escape(_fmt(v))}</td></tr>" for k, v in self.items())
        cap = f"<caption style='text-align:left'><b>{html.escape(self.title)}</b></caption>" if self.title else ""
        return f"<table>{cap}{rows}</table>"


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        return "n/a" if not math.isfinite(v) else f"{v:.4g}"
    if isinstance(v, dict):
        return ", ".join(f"{k}: {_fmt(x)}" for k, x in v.items())
    if isinstance(v, list) and v and all(isinstance(m, dict) and "frequency_hz" in m for m in v):
        # the whole-tree modes: each one's frequency and what moves
        return "; ".join(f"{_fmt(m['frequency_hz'])} Hz {m.get('moves', '')}".rstrip() for m in v)
    if v is None:
        return "none"
    return str(v)


def info(tree: Any, fix_roots: bool | None = None) -> Table:
    """A tree's counts, size, mass and natural frequencies, as ``treesway info``
    prints them, in a :class:`Table` (a dict; a notebook shows it as a table).

    Keys (units in the names): ``name``, ``n_branches``, ``n_terminal``,
    ``n_leaves``, ``n_planes``, ``depth``, ``height_m``, ``mass_kg``,
    ``leaf_area_m2``, ``trunk_diameter_m``, ``limb_frequency_hz`` (the lowest
    first natural frequency of the main limbs, or of the trunk when it
    sways), ``twig_frequency_hz`` (median over terminal branches),
    ``trunk_fixed`` (whether ``limb_frequency_hz`` is the held trunk's
    limbs'), ``overlapping_pairs_at_rest`` and
    ``overlapping_pairs_between_trees_at_rest`` (branch pairs that overlap
    at rest, left out of contact), ``modes`` (the 5 lowest modes of the
    whole linearised tree, its trunk swaying whatever ``trunk_fixed`` says:
    each a dict of ``frequency_hz``, ``moves`` -- trunk, limb or twig --,
    ``shares`` of the kinetic energy and ``depth``) and ``modes_tree`` (for
    a forest: the name of the tree those modes are of; None for one tree);
    for a forest also ``n_trees`` and ``species`` (name -> count).

    Args:
        tree: a :class:`~treesway.scene.Scene` or a :class:`~treesway.model.TreeModel`.
        fix_roots: whether ``limb_frequency_hz`` is of the held trunk's limbs
            (True) or of the swaying trunk (False). Default: the scene's
            setting; True for a model (as ``treesway info`` without
            ``--sway-trunk``).
    """
    from treesway.trees.info import tree_info

    from .model import TreeModel

    if isinstance(tree, TreeModel):
        model = tree
        fixed = True if fix_roots is None else validate.boolean("fix_roots", fix_roots)
    elif isinstance(getattr(tree, "model", None), TreeModel):
        model = tree.model
        fixed = bool(tree.sim.params.fix_roots) if fix_roots is None else validate.boolean("fix_roots", fix_roots)
    else:
        raise ParameterError(f"info: got {type(tree).__name__}, expected a Scene or a TreeModel")
    d = tree_info(model, fix_roots=fixed)
    if model.n_tree > 1:
        from treesway.scene.file import species_counts

        d["n_trees"] = model.n_tree
        d["species"] = species_counts(model)
    return Table(d, title=f"tree {model.name}")
