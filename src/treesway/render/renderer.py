"""The tree renderer: GPU resources built once from a model; each frame it
reads a Scene's branch and leaf transforms (never writes them) and draws sky,
ground, bark, leaves and a wind arrow.

    ctx = create_headless_context()
    target = RenderTarget(ctx, (1280, 720))
    r = TreeRenderer(ctx, scene.model)
    r.update(scene)                     # upload this frame's transforms
    target.clear(); r.render(camera, target)
    rgb = target.read()                 # (720, 1280, 3) uint8, top row first

Branch transforms go to a float texture that the skinned bark tubes read.
All leaves are one instanced draw call. By default a vertex shader pass
(transform feedback, once per leaf) computes the flutter and the leaf
transforms that the draw reads (``shaders/flutter.glsl``, see
:mod:`treesway.render.flutter`): per frame only one wind gain per branch and
the noise phase are uploaded besides the branch transforms. With
``cpu_leaves=True`` (or where the GL cannot hold the noise texture) the
simulation's ``scene.leaf_matrices()`` (numba) is uploaded instead, three
instance rows per leaf (1 MB a frame for the 16,380 leaves of ``paper``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources

import numpy as np
from numpy.typing import NDArray

from treesway import geometry

from .camera import Camera, as_uniform
from .flutter import LeafFlutter, supported
from .mesh import BRANCH_VERTEX, arrow_mesh, build_branch_mesh, leaf_instance_data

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


@dataclass(frozen=True)
class Look:
    """Colours (linear light) and light of a frame.

    Attributes:
        light_dir: direction toward the sun, world (normalised on use).
            Default from the upper left, in front of a ``front`` camera.
        sun_color: sun radiance, linear RGB. Default warm white.
        sky_zenith, sky_horizon: sky gradient, linear RGB.
        ground_color: grass albedo, linear RGB.
        bark_color: bark albedo of trees that are not of a species with its own, linear RGB.
        arrow_color: wind arrow, linear RGB.
        fog_start_m, fog_end_m: distance fog to the horizon colour, m.
    """

    light_dir: tuple[float, float, float] = (-0.55, 0.72, 0.42)
    sun_color: tuple[float, float, float] = (2.3, 2.15, 1.9)
    sky_zenith: tuple[float, float, float] = (0.16, 0.34, 0.78)
    sky_horizon: tuple[float, float, float] = (0.62, 0.75, 0.92)
    ground_color: tuple[float, float, float] = (0.085, 0.15, 0.035)
    bark_color: tuple[float, float, float] = (0.16, 0.115, 0.08)
    arrow_color: tuple[float, float, float] = (0.9, 0.22, 0.05)
    fog_start_m: float = 45.0
    fog_end_m: float = 160.0


class RenderTarget:
    """An offscreen colour + depth framebuffer of ``size`` (w, h) pixels, with
    ``samples`` MSAA samples (0 = off; clamped to what the context allows)."""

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

    def clear(self) -> None:
        self.fbo.use()
        self.fbo.clear(0.6, 0.7, 0.85, 1.0, depth=1.0)

    def read(self) -> U8:
        """(h, w, 3) uint8 RGB, top row first."""
        if self.samples:
            self.ctx.copy_framebuffer(self._resolve, self.fbo)
        data = self._resolve.read(components=3, alignment=1)
        w, h = self.size
        return np.frombuffer(data, np.uint8).reshape(h, w, 3)[::-1].copy()

    def release(self) -> None:
        if self.fbo is not self._resolve:
            self.fbo.release()
        self._resolve.release()


class TreeRenderer:
    """Draws one tree. Built once from ``model``; :meth:`update` reads a
    Scene's transforms, :meth:`render` draws a frame.

    Args:
        ctx: a moderngl context (3.3 core).
        model: the :class:`~treesway.model.TreeModel` whose scenes it draws.
        look: colours and light (:class:`Look`). Default ``Look()``.
        seed: seed of the leaf colour variation. Default 0.
        show_leaves: draw leaves (when the scene has them). Default True.
        show_arrow: draw the wind arrow. Default True.
        cpu_leaves: upload the CPU's leaf transforms every frame instead of
            computing the flutter in the vertex shader. Default False (the
            CPU path is still used where the GPU path is unavailable; see
            :attr:`leaf_path`).
    """

    def __init__(self, ctx, model, look: Look | None = None, seed: int = 0,
                 show_leaves: bool = True, show_arrow: bool = True, cpu_leaves: bool = False):
        import moderngl

        self.ctx = ctx
        self.model = model
        self.look = look or Look()
        self.show_leaves = show_leaves
        self.show_arrow = show_arrow
        self._mgl = moderngl
        lo = np.minimum(model.branch_base.min(0), model.branch_tip.min(0))
        hi = np.maximum(model.branch_base.max(0), model.branch_tip.max(0))
        self.height = float(max(hi[1] - min(lo[1], 0.0), 1.0))
        self.crown_center = np.array([(lo[0] + hi[0]) / 2, lo[1] + 0.62 * (hi[1] - lo[1]), (lo[2] + hi[2]) / 2])
        self.crown_half = np.maximum(np.array([(hi[0] - lo[0]) / 2, 0.36 * (hi[1] - lo[1]), (hi[2] - lo[2]) / 2]),
                                     0.2)
        self.leafy = model.n_leaf > 0

        # ---- bark
        verts, idx = build_branch_mesh(model, self.look.bark_color)
        self.p_branch = program(ctx, "branch")
        self.bones = ctx.texture((3, model.n_branch), 4, dtype="f4")
        self.bones.filter = (moderngl.NEAREST, moderngl.NEAREST)
        rest = np.zeros((model.n_branch, 3, 4), np.float32)
        rest[:, :, :3] = model.branch_frame
        rest[:, :, 3] = model.branch_base
        self.bones.write(rest.tobytes())
        self._vbo_branch = ctx.buffer(verts.tobytes())
        self._ibo_branch = ctx.buffer(idx.tobytes())
        self.vao_branch = ctx.vertex_array(
            self.p_branch, [(self._vbo_branch, BRANCH_VERTEX, "in_pos", "in_normal", "in_bark", "in_bone", "in_shade",
                              "in_bark_color")],
            index_buffer=self._ibo_branch, index_element_size=4)

        # ---- leaves: one instanced quad each
        self.p_leaf = program(ctx, "leaf", defines=(f"LEAF_PETIOLE {geometry.LEAF_PETIOLE!r}",))
        self.flutter: LeafFlutter | None = None
        self._max_texture = int(ctx.info.get("GL_MAX_TEXTURE_SIZE", 0))
        self._gpu_now = False
        self._flutter_due = False
        if self.leafy:
            corners = np.array([[-1, 0], [1, 0], [-1, 1], [1, 1]], np.float32)
            self._vbo_corner = ctx.buffer(corners.tobytes())
            self._vbo_leaf_static = ctx.buffer(leaf_instance_data(model, seed).tobytes())
            self._vbo_leaf = ctx.buffer(reserve=model.n_leaf * 64, dynamic=True)
            rest_leaf = self._rest_leaf_matrices()
            self._vbo_leaf.write(rest_leaf.tobytes())
            self.vao_leaf = ctx.vertex_array(self.p_leaf, [
                (self._vbo_corner, "2f", "in_corner"),
                (self._vbo_leaf, "4f 4f 4f 16x/i", "in_row0", "in_row1", "in_row2"),
                (self._vbo_leaf_static, "3f 4f/i", "in_size", "in_tint"),
            ])
            if not cpu_leaves:
                self._init_gpu_leaves()

        # ---- sky, ground, arrow
        self.p_sky = program(ctx, "sky")
        self.vao_sky = ctx.vertex_array(self.p_sky, [])
        self.p_ground = program(ctx, "ground")
        quad = np.array([[-1, -1], [1, -1], [-1, 1], [1, 1]], np.float32)
        self._vbo_ground = ctx.buffer(quad.tobytes())
        self.vao_ground = ctx.vertex_array(self.p_ground, [(self._vbo_ground, "2f", "in_xz")])
        self.p_solid = program(ctx, "solid")
        self._vbo_arrow = ctx.buffer(arrow_mesh().tobytes())
        self.vao_arrow = ctx.vertex_array(self.p_solid, [(self._vbo_arrow, "3f 3f", "in_pos", "in_normal")])
        self.wind = np.zeros(3)
        self._leaf_buf = np.empty((model.n_leaf, 4, 4), np.float32)

    def _init_gpu_leaves(self) -> None:
        try:
            self.flutter = LeafFlutter(self.ctx, self.model)
            self.vao_leaf_gpu = self.ctx.vertex_array(self.p_leaf, [
                (self._vbo_corner, "2f", "in_corner"),
                (self.flutter.matrices, "4f 4f 4f/i", "in_row0", "in_row1", "in_row2"),
                (self._vbo_leaf_static, "3f 4f/i", "in_size", "in_tint"),
            ])
        except self._mgl.Error:  # a GL that cannot compile or bind it: stay on the CPU path
            self.flutter = None

    @property
    def leaf_path(self) -> str:
        """``"gpu"`` when the last :meth:`update` left the flutter to the vertex
        shader, ``"cpu"`` when it uploaded the CPU's leaf transforms."""
        return "gpu" if self._gpu_now else "cpu"

    def _rest_leaf_matrices(self):
        m = self.model
        out = np.zeros((m.n_leaf, 4, 4), np.float32)
        fr = m.branch_frame[m.leaf_branch]
        out[:, :3, :3] = np.einsum("nij,njk->nik", fr, m.leaf_rot)
        out[:, :3, 3] = m.branch_base[m.leaf_branch] + np.einsum("nij,nj->ni", fr, m.leaf_offset)
        out[:, 3, 3] = 1
        return out

    # ------------------------------------------------------------------
    def update(self, scene) -> None:
        """Upload the scene's current branch and leaf transforms and sample the
        wind for the arrow. Reads the scene only."""
        if scene.model.n_branch != self.model.n_branch:
            raise ValueError("scene and renderer have different trees")
        mats = scene.branch_matrices()
        self.bones.write(np.ascontiguousarray(mats[:, :3, :]).tobytes())
        if self.leafy and scene.model.n_leaf == self.model.n_leaf and self.show_leaves:
            lm = scene.leaves
            if self.flutter is not None and supported(self._max_texture, lm, self.model.n_branch):
                self.flutter.update(lm, scene.time, scene.state.wind_at)
                self._gpu_now = True
                self._flutter_due = True
            else:
                self._vbo_leaf.write(scene.leaf_matrices(out=self._leaf_buf).tobytes())
                self._gpu_now = False
        self._has_leaves_now = scene.model.n_leaf > 0
        self.wind = scene.wind.sample(self.crown_center[None, :], scene.time)[0]

    def _common(self, prog, camera: Camera, vp_bytes: bytes) -> None:
        lk = self.look
        ld = np.asarray(lk.light_dir, np.float64)
        ld = ld / np.linalg.norm(ld)
        vals = {
            "u_view_proj": vp_bytes, "u_light_dir": tuple(ld), "u_sun_color": lk.sun_color,
            "u_sky_zenith": lk.sky_zenith, "u_sky_horizon": lk.sky_horizon, "u_ground_color": lk.ground_color,
            "u_eye": tuple(camera.eye), "u_fog_start": lk.fog_start_m, "u_fog_end": lk.fog_end_m,
        }
        for k, v in vals.items():
            if k in prog:
                if isinstance(v, bytes):
                    prog[k].write(v)
                else:
                    prog[k].value = v

    def render(self, camera: Camera, target: RenderTarget, viewport: tuple[int, int, int, int] | None = None) -> None:
        """Draw a frame into ``target`` (already cleared) within ``viewport``
        (x, y, w, h pixels from the bottom left; default the whole target)."""
        mgl = self._mgl
        ctx = self.ctx
        target.use()
        vp = viewport or (0, 0, *target.size)
        ctx.viewport = vp
        aspect = vp[2] / max(vp[3], 1)
        view_proj = camera.view_proj(aspect)
        vpb = as_uniform(view_proj)
        ctx.disable(mgl.CULL_FACE | mgl.BLEND)
        # sky
        ctx.disable(mgl.DEPTH_TEST)
        self._common(self.p_sky, camera, vpb)
        self.p_sky["u_inv_view_proj"].write(as_uniform(np.linalg.inv(view_proj)))
        self.vao_sky.render(mgl.TRIANGLES, vertices=3)
        ctx.enable(mgl.DEPTH_TEST)
        # ground
        pg = self.p_ground
        self._common(pg, camera, vpb)
        pg["u_radius"].value = 200.0
        pg["u_crown_center"].value = tuple(self.crown_center)
        pg["u_crown_radius"].value = tuple(self.crown_half if self.leafy and self._leaves_drawn()
                                          else self.crown_half * 0.7)
        pg["u_shadow_strength"].value = 0.62 if (self.leafy and self._leaves_drawn()) else 0.18
        pg["u_trunk_xz"].value = (float(self.model.branch_base[0, 0]), float(self.model.branch_base[0, 2]))
        pg["u_trunk_radius"].value = float(self.model.branch_radius.max())
        self.vao_ground.render(mgl.TRIANGLE_STRIP)
        # bark
        self._common(self.p_branch, camera, vpb)
        self.bones.use(0)
        self.p_branch["u_bones"].value = 0
        self.vao_branch.render(mgl.TRIANGLES)
        # leaves
        if self._leaves_drawn():
            self._common(self.p_leaf, camera, vpb)
            if self._gpu_now and self.flutter is not None:
                if self._flutter_due:  # once per update, however many views draw it
                    self.flutter.compute(self.bones)
                    self._flutter_due = False
                self.vao_leaf_gpu.render(mgl.TRIANGLE_STRIP, instances=self.model.n_leaf)
            else:
                self.vao_leaf.render(mgl.TRIANGLE_STRIP, instances=self.model.n_leaf)
        if self.show_arrow:
            self._draw_arrow(camera, vpb, aspect)

    def _leaves_drawn(self) -> bool:
        return self.leafy and self.show_leaves and getattr(self, "_has_leaves_now", True)

    def arrow_matrix(self, camera: Camera, aspect: float = 16 / 9) -> np.ndarray:
        """World matrix of the wind arrow: in the upper right of the view
        beside the crown, pointing along the wind sampled at the crown, length growing with speed."""
        w = np.asarray(self.wind, np.float64)
        speed = float(np.linalg.norm(w))
        d = w / speed if speed > 1e-6 else np.array([1.0, 0.0, 0.0])
        length = float(np.clip(0.06 * self.height * speed, 0.25, 0.5 * self.height))
        thick = 0.15 * self.height
        # centre of the arrow: upper right of the view, at the depth of the tree
        inv = np.linalg.inv(camera.view_proj(aspect))
        depth_ndc = camera.view_proj(aspect) @ np.append(np.asarray(camera.target, np.float64), 1.0)
        z = depth_ndc[2] / depth_ndc[3]
        q = inv @ np.array([0.62, 0.72, z, 1.0])
        anchor = q[:3] / q[3]
        up = np.array([0.0, 1.0, 0.0]) if abs(d[1]) < 0.95 else np.array([1.0, 0.0, 0.0])
        side = np.cross(d, up)
        side /= np.linalg.norm(side)
        up2 = np.cross(side, d)
        m = np.eye(4)
        m[:3, 0] = d * length
        m[:3, 1] = up2 * thick
        m[:3, 2] = side * thick
        m[:3, 3] = anchor - 0.5 * length * d
        return m

    def _draw_arrow(self, camera: Camera, vpb: bytes, aspect: float) -> None:
        ps = self.p_solid
        self._common(ps, camera, vpb)
        ps["u_model"].write(as_uniform(self.arrow_matrix(camera, aspect)))
        ps["u_color"].value = self.look.arrow_color
        self.vao_arrow.render(self._mgl.TRIANGLES)


class Overlay:
    """Text drawn with Pillow into a texture and blended over a frame
    (captions, readouts). ``set_text`` re-renders only when the text changes."""

    def __init__(self, ctx, font_px: int = 22):
        import moderngl

        self.ctx = ctx
        self._mgl = moderngl
        self.prog = program(ctx, "overlay")
        quad = np.array([[0, 0], [1, 0], [0, 1], [1, 1]], np.float32)
        self._vbo = ctx.buffer(quad.tobytes())
        self.vao = ctx.vertex_array(self.prog, [(self._vbo, "2f", "in_corner")])
        self.font_px = font_px
        self._cache: dict[str, tuple] = {}

    def _texture(self, text: str):
        if text in self._cache:
            return self._cache[text]
        from PIL import Image, ImageDraw, ImageFont

        font = ImageFont.load_default(size=self.font_px)
        lines = text.split("\n")
        probe = ImageDraw.Draw(Image.new("RGBA", (1, 1)))
        boxes = [probe.textbbox((0, 0), ln or " ", font=font) for ln in lines]
        line_h = int(self.font_px * 1.25)
        pad = max(4, self.font_px // 3)
        w = int(max(b[2] for b in boxes)) + 2 * pad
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
        self._cache[text] = (tex, w, h)
        return self._cache[text]

    def draw(self, text: str, target_size: tuple[int, int], x: int, y: int, anchor: str = "tl") -> None:
        """Draw ``text`` with its ``anchor`` corner (t/b + l/r/c) at pixel (x, y)
        from the top left of the current framebuffer of ``target_size``."""
        mgl = self._mgl
        tex, w, h = self._texture(text)
        W, H = target_size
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


def fov_for(camera: Camera) -> float:
    return math.radians(camera.fov_deg)
