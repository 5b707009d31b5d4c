"""OpenGL context creation: headless EGL first (GPU when present, Mesa's
software renderer otherwise), then the platform default."""

from __future__ import annotations

import os


class GLUnavailable(RuntimeError):
    """No OpenGL 3.3 context could be created; the message is one line."""


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split()) or type(e).__name__


def create_headless_context():
    """A standalone moderngl context (OpenGL >= 3.3) that needs no display.

    Tries EGL (headless: a GPU's driver where there is one, Mesa llvmpipe
    otherwise), then the platform's default standalone context. Set
    ``TREESWAY_GL_BACKEND=egl`` (or another moderngl backend name) to force one.

    Raises :class:`GLUnavailable` naming what was tried.
    """
    try:
        import moderngl
    except ImportError as e:  # pragma: no cover - dependency missing
        raise GLUnavailable(f"moderngl is not installed ({_one_line(e)}); pip install 'treesway[render]'") from None
    forced = os.environ.get("TREESWAY_GL_BACKEND")
    tries: list[dict] = [{"backend": forced}] if forced else [{"backend": "egl"}, {}]
    errors = []
    for kw in tries:
        try:
            ctx = moderngl.create_context(standalone=True, require=330, **kw)
        except Exception as e:  # moderngl raises plain Exception subclasses
            errors.append(f"{kw.get('backend', 'default')}: {_one_line(e)}")
            continue
        return ctx
    raise GLUnavailable("no OpenGL 3.3 context could be created (" + "; ".join(errors) + ")")


def renderer_string(ctx) -> str:
    """``GL_RENDERER`` and ``GL_VERSION`` of a context, one line."""
    info = ctx.info
    return f"{info.get('GL_RENDERER', '?')} / OpenGL {info.get('GL_VERSION', '?')}"


def is_software(ctx) -> bool:
    """True for Mesa's software rasterisers (llvmpipe, softpipe, swrast)."""
    r = str(ctx.info.get("GL_RENDERER", "")).lower()
    return any(k in r for k in ("llvmpipe", "softpipe", "swrast", "software"))
