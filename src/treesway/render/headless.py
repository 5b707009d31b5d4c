"""``treesway render``: simulate and render a scene offscreen, write a video.

Simulation time is decoupled from rendering: frame ``k`` shows the state at
``warmup + k / fps`` seconds whatever the render speed, so the same settings
give the same motion (and, on the same GL, the same pixels).
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from treesway.dynamics import DynamicsParams
from treesway.model import TreeModel, without_leaves
from treesway.validate import ParameterError
from treesway.wind import WindParams

from .camera import Camera
from .lod import LOD_DISTANCE_M

COMPARES = {"aero,spring": "method", "spring,aero": "method", "paper,full": "model", "full,paper": "model",
            "leafy,leafless": "foliage", "leafless,leafy": "foliage"}
"""The comparisons of ``--compare`` and what each varies. A method or model
varied takes its own defaults, as it would alone
(:meth:`~treesway.dynamics.DynamicsParams.variant`): ``paper,full`` is the
paper's model with its trunk held beside the full model with its trunk swaying,
unless the trunk was held or freed on purpose."""

COMPARE_NAMES = "aero,spring, paper,full or leafy,leafless"


def compare_captions(names: list[str], kind: str, variants: list[DynamicsParams]) -> list[str]:
    """The captions of the views of a method or model comparison (a model's
    says whether its trunk is held)."""
    if kind == "method":
        return [f"{n} ({'aerodynamic' if n == 'aero' else 'spring'} model)" for n in names]
    return [f"{n} model (trunk {'held' if d.fix_roots else 'sways'})" for n, d in zip(names, variants)]


@dataclass
class RenderSettings:
    """What ``treesway render`` renders.

    Attributes:
        seconds: video length, s of simulated time. Default 10.
        fps: frames per second of the video (and frame step of the
            simulation, 1/fps s). Default 30.
        size: (width, height) in pixels of the whole frame. Default 1280x720.
        camera: ``--camera`` spec (see :func:`treesway.render.camera.camera_for`)
            or a :class:`~treesway.render.camera.Camera`; None for the scene's
            default (:func:`treesway.render.camera.default_camera`). Default ``front``.
        compare: None, ``aero,spring``, ``paper,full`` or ``leafy,leafless``
            (or the other way round): two simulations side by side, each half
            of the frame, same wind and seed (:data:`COMPARES`). Default None.
        samples: MSAA samples, 0 = off. Default 0.
        warmup: simulated seconds before the first frame, so the video starts
            swaying rather than from rest, s. Default 3.
        leaves: draw leaves (False also simulates the tree leafless). Default True.
        arrow: draw the wind arrow. Default True.
        cpu_leaves: leaf flutter on the CPU, uploaded every frame, instead
            of in the vertex shader. Default False.
        progress: show a progress bar on stderr. Default True.
        captions: one caption per view, drawn at its top. Default none (the
            comparisons name their views).
        shadows: cast the sun's shadows with a shadow map. Default True.
        wind_sheen: the gusts as paler foliage where the wind at a branch
            beats the stand's mean at its height (``treesway.render.sheen``).
            Default True.
        lod_distance: distance from the camera beyond which trees are drawn
            coarse (fewer tube sides, leaf-cluster cards), m; None draws every
            tree in full. Default 40.
        motion_lod: twig generations (1-8) that the trees beyond
            ``lod_distance`` at the start drop from their motion: the scenes
            then step those trees on reduced skeletons
            (:meth:`~treesway.scene.Scene.set_motion_lod`, which stays after
            the render; a scene's own reduced trees stay reduced). 0 leaves
            the scenes as they are. Default 0 (``treesway render``: 2).
        leaf_params: the leaves' flutter of the scenes :func:`render_video`
            builds (:class:`~treesway.leaves.LeafParams`; ``render_scenes``
            draws its scenes' own). Default None: ``LeafParams()``.
    """

    seconds: float = 10.0
    fps: float = 30.0
    size: tuple[int, int] = (1280, 720)
    camera: str | Camera | None = "front"
    compare: str | None = None
    samples: int = 0
    warmup: float = 3.0
    leaves: bool = True
    arrow: bool = True
    cpu_leaves: bool = False
    progress: bool = True
    captions: list[str] = field(default_factory=list)
    shadows: bool = True
    wind_sheen: bool = True
    lod_distance: float | None = LOD_DISTANCE_M
    motion_lod: int = 0
    leaf_params: Any = None
    keep_full: Any = None
    """Trees never reduced for their distance (one bool per tree, a scene
    file's ``lod = false``), or None."""


def parse_size(text: object) -> tuple[int, int]:
    """``"WxH"`` -> (w, h), each 16..8192 pixels; ParameterError otherwise."""
    s = str(text).strip().lower().replace("\u00d7", "x")
    parts = s.split("x")
    ok = len(parts) == 2 and all(re.fullmatch("[0-9]{1,6}", p.strip()) for p in parts)  # ASCII digits only
    if ok:
        w, h = int(parts[0]), int(parts[1])
        if 16 <= w <= 8192 and 16 <= h <= 8192:
            return w, h
    raise ParameterError(f"--size: got {text!r}, expected WIDTHxHEIGHT in pixels, each 16..8192 (e.g. 1280x720)")


def build_scenes(model: TreeModel, wind: WindParams, dynamics: DynamicsParams, seed: int,
                 compare: str | None, leaves: bool = True, motion_lod: Any = None, lod_levels: int = 2,
                 leaf_params: Any = None):
    """The scene(s) of a render and their captions (``motion_lod``,
    ``lod_levels``: the trees that step reduced skeletons, as
    :class:`~treesway.scene.Scene` takes them; ``leaf_params``: its
    ``leaves``)."""
    from functools import partial

    from treesway.scene import Scene

    make = partial(Scene, motion_lod=motion_lod, lod_levels=max(1, lod_levels), leaves=leaf_params)

    if compare is None:
        m = model if leaves else without_leaves(model)
        return [make(m, wind, dynamics, seed=seed)], []
    kind = COMPARES.get(compare.replace(" ", ""))
    if kind is None:
        raise ParameterError(f"--compare: got {compare!r}, expected {COMPARE_NAMES}")
    names = compare.replace(" ", "").split(",")
    if kind in ("method", "model"):
        if kind == "model" and dynamics.method != "aero":
            raise ParameterError(f"--compare {compare}: compares the aero method's two models; cannot be combined "
                                 "with --method spring")
        m = model if leaves else without_leaves(model)
        variants = [dynamics.variant(**{kind: n}) for n in names]
        return [make(m, wind, d, seed=seed) for d in variants], compare_captions(names, kind, variants)
    if not model.has_leaves:
        raise ParameterError(f"--compare: got {compare!r}, but tree {model.name!r} has no leaves")
    if not leaves:
        raise ParameterError("--compare leafy,leafless: cannot be combined with --no-leaves")
    bare = without_leaves(model)
    return [make(model if n == "leafy" else bare, wind, dynamics, seed=seed) for n in names], names


def reduce_far_trees(scene, eye, distance: float, levels: int, keep_full: Any = None) -> None:
    """Step the trees of ``scene`` farther than ``distance`` m from ``eye``
    (and those it already reduces) on their reduced skeletons with
    ``levels`` twig generations off (:meth:`~treesway.scene.Scene.set_motion_lod`);
    ``keep_full`` (one bool per tree): trees never reduced for their distance."""
    from .lod import far_trees

    marks = far_trees(scene.model, eye, distance, keep_full)
    if scene.lod is not None:
        marks |= scene.lod.trees
    if marks.any():
        scene.set_motion_lod(marks, levels)


def render_video(out: Path | str, model: TreeModel, wind: WindParams, dynamics: DynamicsParams, seed: int = 0,
                 settings: RenderSettings | None = None, ctx=None, motion_lod: Any = None) -> dict:
    """Render ``settings.seconds`` of the scene to ``out`` (MP4, GIF, PNG or
    a folder of PNGs by its extension). Returns timing statistics. Leaves no
    file behind on an error or an interrupt. ``motion_lod``: trees that step
    reduced skeletons whatever the camera (a scene file's ``lod`` marks; see
    :class:`~treesway.scene.Scene`), with ``settings.motion_lod`` levels."""
    from treesway import validate

    from .video import check_writable, output_kind

    st = settings or RenderSettings()
    validate.duration("--seconds", st.seconds)
    validate.number("--fps", st.fps, min=1.0, max=240.0, unit="frames/s")
    validate.duration("--warmup", st.warmup, positive=False)
    output_kind(out)
    check_writable(out)
    marks = motion_lod if st.motion_lod > 0 else None
    scenes, captions = build_scenes(model, wind, dynamics, seed, st.compare, st.leaves, marks, st.motion_lod,
                                    st.leaf_params)
    return render_scenes(out, scenes, replace(st, captions=list(st.captions or captions)), ctx=ctx)


def render_scenes(out: Path | str, scenes: list, settings: RenderSettings | None = None, ctx=None) -> dict:
    """Render ``scenes`` side by side (each an equal share of the frame's
    width, captioned by ``settings.captions``) to ``out``, stepping them in
    place: ``settings.warmup`` s first, then one frame per ``1 / fps`` s.
    ``settings.compare`` is ignored here (:func:`build_scenes` makes the
    compared scenes). Leaves no file behind on an error or an interrupt.

    Returns ``{"path", "frames", "size", "wall_s", "fps", "sim_ms",
    "render_ms", "renderer", "motion_lod_trees", "motion_lod_levels"}``: the
    file written, frames, (w, h), wall time (s), frames per second of the
    whole loop, mean simulation and render (draw + read-back) time per frame
    (ms), the GL renderer string, and the trees that stepped reduced
    skeletons and with how many twig generations off (0, 0: none)."""
    from treesway.progress import bar as progress_bar
    from treesway.scene import warm_up

    from .camera import resolve_camera, view_lod_distance
    from .context import create_headless_context, renderer_string
    from .gl import RenderTarget
    from .overlay import Overlay
    from .renderer import TreeRenderer
    from .video import open_writer, output_kind

    st = settings or RenderSettings()
    if not st.seconds > 0 or not st.fps > 0:
        raise ParameterError("--seconds and --fps must be positive")
    if not scenes:
        raise ParameterError("render: expected at least one scene")
    captions = list(st.captions)
    w, h = st.size
    n_views = len(scenes)
    view_w = w // n_views
    cameras = [resolve_camera(sc, st.camera, view_w / h) for sc in scenes]
    # a narrow view (the halves of --compare) moves the camera back so the tree fits, at the same size in
    # the picture: the level of detail goes by that size, so the distances grow with the camera's
    lod_distance = view_lod_distance(st.lod_distance, st.camera, view_w / h)
    if lod_distance is not None and st.motion_lod > 0:
        for sc, cam in zip(scenes, cameras):
            reduce_far_trees(sc, cam.eye, lod_distance, st.motion_lod, st.keep_full)
    own_ctx = ctx is None
    ctx = ctx or create_headless_context()
    try:
        renderers = []
        for sc in scenes:
            r = TreeRenderer(ctx, sc.model, seed=sc.seed, show_leaves=st.leaves, show_arrow=st.arrow,
                             cpu_leaves=st.cpu_leaves, shadows=st.shadows, lod_distance=lod_distance,
                             wind_sheen=st.wind_sheen)
            renderers.append(r)
        target = RenderTarget(ctx, (w, h), st.samples)
        overlay = Overlay(ctx, font_px=max(14, h // 26)) if captions else None
        dt = 1.0 / st.fps
        for sc in scenes:  # the kernels first: not counted as progress
            warm_up(sc.sim.method, sc.model.n_tree, leaves=st.leaves and st.cpu_leaves and sc.model.n_leaf > 0)
        for _ in range(int(round(st.warmup / dt))):
            for sc in scenes:
                sc.advance(dt)
        n_frames = 1 if output_kind(out) == "png" else max(1, int(round(st.seconds * st.fps)))
        t_render = t_sim = 0.0
        t0 = time.perf_counter()
        bar = progress_bar(total=n_frames, unit="frame", desc="render", enabled=st.progress, dynamic_ncols=True,
                           mininterval=0.5)
        with open_writer(out, st.fps, (w, h)) as writer:
            for k in range(n_frames):
                a = time.perf_counter()
                if k:
                    for sc in scenes:
                        sc.advance(dt)
                b = time.perf_counter()
                target.clear()
                for i, (sc, r, cam) in enumerate(zip(scenes, renderers, cameras)):
                    r.update(sc)
                    vx = i * view_w
                    r.render(cam, target, (vx, 0, view_w if i < n_views - 1 else w - vx, h))
                if overlay is not None:
                    for i, cap in enumerate(captions[:n_views]):
                        overlay.draw(cap, (w, h), i * view_w + view_w // 2, max(6, h // 40), "tc")
                frame = target.read()
                c = time.perf_counter()
                writer.write(frame)
                t_sim += b - a
                t_render += c - b
                bar.update(1)
            bar.close()
            path = writer.close()
        wall = time.perf_counter() - t0
        gl = renderer_string(ctx)
    finally:
        if own_ctx:
            ctx.release()
    return {"path": str(path), "frames": n_frames, "size": (w, h), "wall_s": wall,
            "fps": n_frames / max(wall, 1e-9), "sim_ms": 1e3 * t_sim / n_frames,
            "render_ms": 1e3 * t_render / n_frames, "renderer": gl,
            "motion_lod_trees": 0 if scenes[0].lod is None else int(scenes[0].lod.trees.sum()),
            "motion_lod_levels": 0 if scenes[0].lod is None else scenes[0].lod.levels}

