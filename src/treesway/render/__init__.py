"""Real-time rendering of a swaying tree (OpenGL 3.3 through moderngl).

From Python, :class:`Renderer` draws a scene offscreen and returns each frame
as an (H, W, 3) uint8 array::

    from treesway.render import Renderer
    with Renderer(scene, size=(640, 360)) as r:
        rgb = r.frame(camera="front")

Importing this package loads nothing heavy (``Renderer`` is imported when it
is first used, and GL when one is made): :mod:`treesway.render.command`
registers ``treesway render`` and ``treesway view`` and imports GL only when a
command runs. The pieces:

- :mod:`.api`: :class:`Renderer`, frames as arrays;
- :mod:`.context`: headless (EGL) OpenGL context with a clear error;
- :mod:`.mesh`: bark tube mesh skinned to the branch transforms;
- :mod:`.renderer`: :class:`~treesway.render.renderer.TreeRenderer`, built
  once from a model, reads a Scene's transforms each frame;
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
    # lazy, so that ``treesway.render.command`` (parsing only) imports no renderer code
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
