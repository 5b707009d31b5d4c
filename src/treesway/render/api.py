"""An offscreen renderer for Python code: frames of a scene as numpy arrays.

::

    from treesway.render import Renderer
    from treesway.scene import Scene

    scene = Scene.from_preset("paper")
    with Renderer(scene, size=(640, 360)) as r:
        for _ in range(30):
            scene.advance(1 / 30)
        rgb = r.frame(camera="three-quarter")     # (360, 640, 3) uint8

It wraps what ``treesway render`` uses: a headless OpenGL context
(:func:`~treesway.render.context.create_headless_context`: EGL, the GPU's driver
where there is one, Mesa's software renderer otherwise), a
:class:`~treesway.render.renderer.TreeRenderer` and a
:class:`~treesway.render.gl.RenderTarget`. GL loads when a Renderer is
made, not when this module is imported.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from treesway import validate
from treesway.validate import ParameterError

from .camera import Camera, resolve_camera, view_lod_distance
from .lod import LOD_DISTANCE_M

if TYPE_CHECKING:
    from treesway.scene import Scene

U8 = NDArray[np.uint8]

MAX_SIDE_PX = 8192
"""Largest width or height of a frame, pixels."""


def check_scene(scene: object, name: str = "scene") -> None:
    """ParameterError (one line) unless ``scene`` is a
    :class:`~treesway.scene.Scene` (a model or a preset's name says how to make one)."""
    from treesway.model import TreeModel
    from treesway.scene import Scene

    if isinstance(scene, Scene):
        return
    got = "None" if scene is None else type(scene).__name__
    hint = ""
    if isinstance(scene, TreeModel):
        hint = " (Scene(model) makes one)"
    elif isinstance(scene, str):
        hint = f" (Scene.from_preset({scene!r}) makes one)"
    raise ParameterError(f"{name}: expected a Scene, got {got}{hint}")


def check_size(size: object, name: str = "size") -> tuple[int, int]:
    """``(width, height)`` as two ints of 16..8192 pixels; ParameterError otherwise."""
    parts = tuple(size) if isinstance(size, (tuple, list)) else ()
    if len(parts) != 2:
        raise ParameterError(f"{name}: got {size!r}, expected (width, height) in pixels")
    w_, h_ = parts
    return (validate.integer(f"{name} width", w_, min=16, max=MAX_SIDE_PX),
            validate.integer(f"{name} height", h_, min=16, max=MAX_SIDE_PX))


class Renderer:
    """Draws a :class:`~treesway.scene.Scene` offscreen and returns frames as arrays.

    The renderer only reads the scene (its branch and leaf transforms, the
    wind at the crown, the time); step the scene with
    :meth:`~treesway.scene.Scene.advance` between frames. It holds GL
    resources: use it as a context manager, or call :meth:`close`.

    Args:
        scene: the scene to draw.
        size: (width, height) of a frame, pixels, each 16..8192. Default (640, 360).
        camera: the camera :meth:`frame` uses when given none: a preset name
            (``front``, ``three-quarter``, ``side``, ``top``, ``close``;
            ``overview``, ``walk`` for a forest), ``"AZIMUTH,ELEVATION,DISTANCE"``
            (degrees, degrees, m), a :class:`~treesway.render.camera.Camera`, or
            None for the scene's (the scene file's camera, else ``overview``
            for several trees and ``front`` for one).
        samples: MSAA samples, 0 = off (clamped to what the GL allows). Default 0.
        leaves: draw the leaves. Default True.
        arrow: draw the wind arrow. Default False.
        cpu_leaves: upload the CPU's leaf transforms each frame instead of
            computing the flutter in a shader pass. Default False.
        shadows: cast the sun's shadows with a shadow map. Default True.
        wind_sheen: lighten the foliage toward its paler underside where the
            wind at its branch beats the stand's mean at that height (the
            gusts as pale patches; ``treesway.render.sheen``). Default True.
        lod_distance: distance from the camera to a tree's centre beyond which
            the tree is drawn coarse (fewer tube sides, its leaves as
            leaf-cluster cards), m, > 0; None draws every tree in full. Default 40.
        ctx: a moderngl context to draw with (left open by :meth:`close`).
            Default: a new headless one, released by :meth:`close`.

    Raises:
        ParameterError: a bad size or camera.
        GLUnavailable: no OpenGL 3.3 context could be made (one line).
    """

    def __init__(self, scene: Scene, size: tuple[int, int] = (640, 360), camera: str | Camera | None = None, *,
                 samples: int = 0, leaves: bool = True, arrow: bool = False, cpu_leaves: bool = False,
                 shadows: bool = True, lod_distance: float | None = LOD_DISTANCE_M, wind_sheen: bool = True,
                 ctx: Any = None):
        from .context import create_headless_context
        from .gl import RenderTarget
        from .renderer import TreeRenderer

        check_scene(scene)
        self.scene = scene
        self.size = check_size(size)
        samples = validate.integer("samples", samples, min=0, max=64)
        if lod_distance is not None:
            lod_distance = validate.positive("lod_distance", lod_distance, "m")
        lod_distance = view_lod_distance(lod_distance, camera, self.size[0] / self.size[1])  # (as render_scenes)
        shadows = validate.boolean("shadows", shadows)
        wind_sheen = validate.boolean("wind_sheen", wind_sheen)
        self.default_camera = self.camera(camera)  # checks the camera before any GL work
        self._own_ctx = ctx is None
        self._tree: Any = None
        self._target: Any = None
        self.ctx = ctx or create_headless_context()
        try:
            self._tree = TreeRenderer(self.ctx, scene.model, seed=scene.seed, show_leaves=leaves,
                                      show_arrow=arrow, cpu_leaves=cpu_leaves, shadows=bool(shadows),
                                      lod_distance=lod_distance, wind_sheen=bool(wind_sheen))
            self._target = RenderTarget(self.ctx, self.size, samples)
        except BaseException:
            self.close()
            raise

    @property
    def gl_renderer(self) -> str:
        """The GL's renderer and version, one line (``llvmpipe`` is Mesa's software renderer)."""
        from .context import renderer_string

        return renderer_string(self.ctx)

    def camera(self, spec: str | Camera | None = None) -> Camera:
        """The :class:`~treesway.render.camera.Camera` that ``spec`` names for
        this scene and frame size (see the class's ``camera`` argument);
        None gives the scene's default. ParameterError for an unknown name."""
        w, h = self.size
        return resolve_camera(self.scene, spec, w / h)

    def frame(self, camera: str | Camera | None = None) -> U8:
        """Draw the scene as it is now and return the picture.

        Args:
            camera: a preset name, ``"AZIMUTH,ELEVATION,DISTANCE"``, a
                :class:`~treesway.render.camera.Camera`, or None for the
                renderer's camera (its ``camera`` argument). Default None.

        Returns:
            (height, width, 3) uint8 RGB, top row first.
        """
        if self.ctx is None:
            raise RuntimeError("this Renderer is closed")
        cam = self.default_camera if camera is None else self.camera(camera)
        self._tree.update(self.scene)
        self._target.clear()
        self._tree.render(cam, self._target)
        return self._target.read()

    def close(self) -> None:
        """Release the GL resources (and the context, if the renderer made it).
        Calling it again does nothing."""
        target = getattr(self, "_target", None)
        if target is not None:
            target.release()
            self._target = None
        ctx = getattr(self, "ctx", None)
        if ctx is not None and getattr(self, "_own_ctx", False):
            ctx.release()
        self.ctx = None
        self._tree = None

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()
