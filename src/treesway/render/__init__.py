"""Real-time rendering of a swaying tree or forest (OpenGL 3.3 through moderngl).

From Python, :class:`Renderer` draws a scene offscreen and returns each frame
as an (H, W, 3) uint8 array::

    from treesway.render import Renderer
    with Renderer(scene, size=(640, 360)) as r:
        rgb = r.frame(camera="front")

Importing this package loads nothing heavy (``Renderer`` is imported when it
is first used, and GL when one is made); the commands ``treesway render`` and
``treesway view`` are :mod:`treesway.cli.render` and :mod:`treesway.cli.view`,
which import GL only when they run. The pieces:

- :mod:`.api`: :class:`Renderer`, frames as arrays;
- :mod:`.context`: headless (EGL) OpenGL context with a clear error;
- :mod:`.gl`: shader loading (``shaders/*.glsl``), programs cached per
  context, the offscreen :class:`~treesway.render.gl.RenderTarget`;
- :mod:`.mesh`: bark tube mesh skinned to the branch transforms;
- :mod:`.flutter`: leaf flutter computed in a vertex shader pass;
- :mod:`.renderer`: :class:`~treesway.render.renderer.TreeRenderer`, built
  once from a model, reads a Scene's transforms each frame;
- :mod:`.overlay`: captions and readouts drawn over a frame;
- :mod:`.lod`: GL-free level of detail, leaf-cluster cards, tree bounds;
- :mod:`.shadow`: the sun's shadow map;
- :mod:`.pull`: GL-free picking and the viewer's pull on a branch;
- :mod:`.camera`: orbit camera and ``--camera`` presets;
- :mod:`.video`: MP4 (PyAV, H.264), GIF (Pillow) and PNG output, written
  atomically;
- :mod:`.headless`: the ``treesway render`` loop;
- :mod:`.viewer`: the ``treesway view`` window (moderngl-window).

See docs/rendering.md.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .api import Renderer
    from .camera import Camera

_LAZY = {"Renderer": "api", "Camera": "camera"}
__all__ = ["Camera", "Renderer"]


def __getattr__(name: str) -> Any:
    # lazy, so that importing the package (the command line's parsing) loads no renderer code
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
