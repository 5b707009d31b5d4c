"""The GL plumbing every drawing module shares: shader sources (with
``#include``), compiled programs cached per context, and the offscreen
:class:`RenderTarget`.

Nothing here knows about trees; :mod:`.renderer`, :mod:`.flutter` and
:mod:`.overlay` build on it (and not on each other).
"""

from __future__ import annotations

import functools
from importlib import resources

import numpy as np
from numpy.typing import NDArray

U8 = NDArray[np.uint8]


def shader_source(name: str) -> str:
    """Text of ``shaders/<name>`` in the package, with ``#include "file"`` lines
    replaced by that file's text (once per file)."""
    return _with_includes(name, set())


def _with_includes(name: str, seen: set[str]) -> str:
    text = resources.files("treesway.render").joinpath("shaders", name).read_text(encoding="utf-8")
    lines = []
    for line in text.splitlines():
        s = line.strip()
        if s.startswith("#include"):
            inc = s[len("#include"):].strip().strip('"')
            if inc not in seen:
                seen.add(inc)
                lines.append(_with_includes(inc, seen))
            continue
        lines.append(line)
    return "\n".join(lines) + "\n"


def make_current(ctx) -> None:
    """Make ``ctx`` the current GL context of this thread. GL calls go to the
    current context, and a context made later -- a second ``Renderer``, a
    ``treesway render`` in the same process -- is current from its making on:
    without this, a renderer's calls would go to that one (a wrong picture,
    not an error). (moderngl's ``ctx.__enter__``; its ``__exit__`` leaves no
    context current rather than the one before, so a drawing method does not
    call it.)"""
    ctx.__enter__()


def on_context(method):
    """Run ``method`` with its object's context (``self.ctx``) current (:func:`make_current`)."""

    @functools.wraps(method)
    def run(self, *args, **kwargs):
        make_current(self.ctx)
        return method(self, *args, **kwargs)

    return run


def on_context_init(init):
    """:func:`on_context` for an ``__init__(self, ctx, ...)``: with its ``ctx`` argument current."""

    @functools.wraps(init)
    def run(self, ctx, *args, **kwargs):
        make_current(ctx)
        init(self, ctx, *args, **kwargs)

    return run


def program(ctx, name: str, defines: tuple[str, ...] = (), varyings: tuple[str, ...] = ()):
    """Compile ``shaders/<name>.glsl`` (both stages, with ``common.glsl``), cached
    per context. ``defines`` are ``#define``d before the source; with
    ``varyings`` the program is vertex-only, for transform feedback."""
    cache = getattr(ctx, "extra", None)
    if not isinstance(cache, dict):
        cache = {}
        ctx.extra = cache
    key = f"treesway.program.{name}.{','.join(defines)}.{','.join(varyings)}"
    if key not in cache:
        common = shader_source("common.glsl")
        body = shader_source(f"{name}.glsl")
        head = "#version 330 core\n" + "".join(f"#define {d}\n" for d in defines)
        vertex = f"{head}#define VERTEX_SHADER\n{common}\n{body}"
        if varyings:
            cache[key] = ctx.program(vertex_shader=vertex, varyings=list(varyings))
        else:
            cache[key] = ctx.program(vertex_shader=vertex,
                                     fragment_shader=f"{head}#define FRAGMENT_SHADER\n{common}\n{body}")
    return cache[key]


class RenderTarget:
    """An offscreen colour + depth framebuffer of ``size`` (w, h) pixels, with
    ``samples`` MSAA samples (0 = off; clamped to what the context allows)."""

    @on_context_init
    def __init__(self, ctx, size: tuple[int, int], samples: int = 0):
        self.ctx = ctx
        self.size = (int(size[0]), int(size[1]))
        self.samples = int(min(max(samples, 0), ctx.max_samples))
        if self.samples == 1:
            self.samples = 0
        self._resolve = ctx.framebuffer(color_attachments=[ctx.renderbuffer(self.size, 4)],
                                        depth_attachment=ctx.depth_renderbuffer(self.size))
        if self.samples:
            self.fbo = ctx.framebuffer(
                color_attachments=[ctx.renderbuffer(self.size, 4, samples=self.samples)],
                depth_attachment=ctx.depth_renderbuffer(self.size, samples=self.samples))
        else:
            self.fbo = self._resolve

    def use(self) -> None:
        self.fbo.use()

    @on_context
    def clear(self) -> None:
        self.fbo.use()
        self.fbo.clear(0.6, 0.7, 0.85, 1.0, depth=1.0)

    @on_context
    def read(self) -> U8:
        """(h, w, 3) uint8 RGB, top row first."""
        if self.samples:
            self.ctx.copy_framebuffer(self._resolve, self.fbo)
        data = self._resolve.read(components=3, alignment=1)
        w, h = self.size
        return np.frombuffer(data, np.uint8).reshape(h, w, 3)[::-1].copy()

    @on_context
    def release(self) -> None:
        if self.fbo is not self._resolve:
            self.fbo.release()
        self._resolve.release()


BRANCHES_PER_ROW = 1024
"""Branches per texture row of a :class:`BranchTexture` (so a forest of
hundreds of thousands of branches stays within any GL's texture size)."""


class BranchTexture:
    """Float data per branch for shaders: ``texels`` texels of ``components``
    float32 each per branch, :data:`BRANCHES_PER_ROW` branches per texture
    row (fewer for a small tree). The shaders read it with
    ``branch_texel(sampler, branch, k, texels)`` (``common.glsl``).

    The branch transforms use 3 RGBA texels (the rows of the world-from-local
    matrix), the leaf flutter's 1 RGBA texel (the wind gain, then the
    branch's wind in its own frame over the tilt speed)."""

    def __init__(self, ctx, n_branch: int, texels: int, components: int):
        import moderngl

        self.n = int(n_branch)
        self.per_row = min(max(self.n, 1), BRANCHES_PER_ROW)
        self.rows = -(-max(self.n, 1) // self.per_row)
        self.texels, self.components = int(texels), int(components)
        self.texture = ctx.texture((self.texels * self.per_row, self.rows), self.components, dtype="f4")
        self.texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self._buf = np.zeros((self.rows * self.per_row, self.texels, self.components), np.float32)

    def write(self, data) -> None:
        """Upload (n_branch, texels, components) values (any float dtype)."""
        self._buf[: self.n] = np.asarray(data).reshape(self.n, self.texels, self.components)
        self.texture.write(self._buf)

    def write_transforms(self, rot, pos) -> None:
        """Upload branch transforms: rotations (n, 3, 3) and base positions (n, 3)
        as the rows of each 3 x 4 world-from-local matrix (``texels`` = 3, RGBA)."""
        self._buf[: self.n, :, :3] = rot
        self._buf[: self.n, :, 3] = pos
        self.texture.write(self._buf)

    def use(self, unit: int) -> None:
        self.texture.use(unit)

    def release(self) -> None:
        self.texture.release()
