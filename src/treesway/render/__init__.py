"""Real-time rendering of a swaying tree (OpenGL 3.3 through moderngl).

Importing this package loads nothing heavy: :mod:`treesway.render.command`
registers ``treesway render`` and ``treesway view`` and imports GL only when a
command runs. The pieces:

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
