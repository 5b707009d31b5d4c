"""Text over a frame: captions (``treesway render --compare``) and the
viewer's readout and help, drawn with Pillow into a texture and blended on."""

from __future__ import annotations

import numpy as np

from .gl import on_context, on_context_init, program


class Overlay:
    """Text drawn with Pillow into a texture and blended over a frame
    (captions, readouts). ``set_text`` re-renders only when the text changes."""

    @on_context_init
    def __init__(self, ctx, font_px: int = 22):
        import moderngl

        self.ctx = ctx
        self._mgl = moderngl
        self.prog = program(ctx, "overlay")
        quad = np.array([[0, 0], [1, 0], [0, 1], [1, 1]], np.float32)
        self._vbo = ctx.buffer(quad.tobytes())
        self.vao = ctx.vertex_array(self.prog, [(self._vbo, "2f", "in_corner")])
        self.font_px = font_px
        self._cache: dict[tuple[str, int], tuple] = {}

    def _fitted(self, text: str, width: int):
        """The texture of ``text``, its lines wrapped at spaces where the box
        would be wider than ``width`` pixels (the viewer's help and readout in
        a small window were cut off at its edge)."""
        import textwrap

        tex, w, h = self._texture(text)
        room = width - 8
        lines = text.split("\n")
        chars = max(len(ln) for ln in lines)
        for _ in range(4):
            if w <= room or chars <= 12:
                break
            chars = max(12, int(chars * room / w))
            wrapped = "\n".join(textwrap.fill(ln, chars) if ln.strip() else ln for ln in lines)
            # a wrapped box is as wide as the room, so that a number that changes (the readout's fps)
            # does not move its edge
            tex, w, h = self._texture(wrapped, min_w=room)
        return tex, w, h

    def _texture(self, text: str, min_w: int = 0):
        key = (text, min_w)
        if key in self._cache:
            return self._cache[key]
        from PIL import Image, ImageDraw, ImageFont

        font = ImageFont.load_default(size=self.font_px)
        lines = text.split("\n")
        probe = ImageDraw.Draw(Image.new("RGBA", (1, 1)))
        boxes = [probe.textbbox((0, 0), ln or " ", font=font) for ln in lines]
        line_h = int(self.font_px * 1.25)
        pad = max(4, self.font_px // 3)
        w = max(int(max(b[2] for b in boxes)) + 2 * pad, min_w)
        h = line_h * len(lines) + 2 * pad
        img = Image.new("RGBA", (w, h), (12, 18, 28, 150))
        dr = ImageDraw.Draw(img)
        for k, ln in enumerate(lines):
            dr.text((pad, pad + k * line_h), ln, font=font, fill=(255, 255, 255, 255))
        tex = self.ctx.texture((w, h), 4, img.tobytes())
        tex.filter = (self._mgl.NEAREST, self._mgl.NEAREST)
        if len(self._cache) > 64:
            for t, _w, _h in self._cache.values():
                t.release()
            self._cache.clear()
        self._cache[key] = (tex, w, h)
        return self._cache[key]

    @on_context
    def draw(self, text: str, target_size: tuple[int, int], x: int, y: int, anchor: str = "tl") -> tuple[int, int]:
        """Draw ``text`` with its ``anchor`` corner (t/b + l/r/c) at pixel (x, y)
        from the top left of the current framebuffer of ``target_size``;
        returns the size of its box (w, h), pixels."""
        mgl = self._mgl
        W, H = target_size
        tex, w, h = self._fitted(text, W)
        x0 = x - (w if anchor[1] == "r" else w // 2 if anchor[1] == "c" else 0)
        y0 = y - (h if anchor[0] == "b" else 0)
        self.ctx.viewport = (0, 0, W, H)
        self.ctx.disable(mgl.DEPTH_TEST)
        self.ctx.enable(mgl.BLEND)
        self.ctx.blend_func = mgl.SRC_ALPHA, mgl.ONE_MINUS_SRC_ALPHA
        rect = (2 * x0 / W - 1, 1 - 2 * (y0 + h) / H, 2 * (x0 + w) / W - 1, 1 - 2 * y0 / H)
        self.prog["u_rect"].value = rect
        tex.use(0)
        self.prog["u_tex"].value = 0
        self.vao.render(mgl.TRIANGLE_STRIP)
        self.ctx.disable(mgl.BLEND)
        return w, h
