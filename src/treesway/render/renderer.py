"""The tree renderer: GPU resources built once from a model (one tree or a
forest); each frame it reads a Scene's branch transforms and wind (never
writes them) and draws sky, ground, bark, leaves and a wind arrow.

    ctx = create_headless_context()
    target = RenderTarget(ctx, (1280, 720))     # from .gl
    r = TreeRenderer(ctx, scene.model)
    r.update(scene)                     # upload this frame's transforms
    target.clear(); r.render(camera, target)
    rgb = target.read()                 # (720, 1280, 3) uint8, top row first

A frame:

1. **Upload** (:meth:`TreeRenderer.update`): every branch's transform into a
   float texture (:class:`~treesway.render.gl.BranchTexture`), which the
   skinned bark, the leaf flutter and the leaf cards read; one wind gain per
   branch and the noise phase for the flutter; the wind sheen per terminal
   branch (:mod:`treesway.render.sheen`), which the leaves and cards read.
2. **Level of detail** (:mod:`treesway.render.lod`): each tree's distance from
   the camera gives its fade, 0 (detailed) .. 1 (coarse); trees outside the
   view (and outside the sun's box) are skipped.
3. **Leaf flutter** for the trees drawn detailed: a vertex shader pass
   (transform feedback, once per leaf, :mod:`treesway.render.flutter`) writes
   their leaf transforms, tree by tree, into one buffer the leaf draws read.
   With ``cpu_leaves=True`` (or where the GL cannot run the pass) the
   simulation's ``scene.leaf_matrices()`` is uploaded instead (64 bytes a leaf).
4. **Shadow map** (:mod:`treesway.render.shadow`): bark, leaves and cards
   drawn as depth seen from the sun.
5. **Frame**: sky, ground, then tree by tree, nearest first: the detailed bark
   (all tube sides) and leaves (one instanced quad each), or the coarse bark
   (thick branches, fewer sides) and leaf-cluster cards (one point sprite per
   terminal branch), or both, dithered, in the band between.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from treesway import geometry

from . import lod
from .camera import Camera, as_uniform
from .flutter import LeafFlutter, supported
from .gl import BranchTexture, RenderTarget, on_context, on_context_init, program
from .mesh import (
    LEAF_SHAPE_CODE,
    BarkBuffers,
    arrow_mesh,
    branch_occlusion,
    build_branch_mesh,
    leaf_instance_data,
    tree_looks,
)
from .shadow import SHADOW_SIZE, ShadowMap, fit, size_for
from .sheen import SheenReference

__all__ = ["Look", "RenderTarget", "TreeRenderer"]

BRANCH_ATTRIBUTES = ("in_pos", "in_normal", "in_bark", "in_bone", "in_shade", "in_bark_color")
def _runs(mask) -> list[tuple[int, int]]:
    """``[start, stop)`` of each run of consecutive True in a bool array."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]


def _draw_range(vao, mode, start, stop) -> None:
    """Draw elements (or vertices) ``start .. stop`` of ``vao``, if any."""
    if stop > start:
        vao.render(mode, vertices=int(stop - start), first=int(start))


# texture units
_BONES, _SHADOW, _GROUND_AO, _CLUSTER, _SHEEN = 0, 1, 2, 3, 4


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
        fog_start_m, fog_end_m: distance fog to the horizon colour, m: where it
            starts and where it is complete, at least. Both grow with the
            scene: the fog starts at the nearest tree and is complete at 2.5
            times the depth of the scene beyond it. Defaults 45 and 160 (one tree).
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


class TreeRenderer:
    """Draws one tree or a forest. Built once from ``model``; :meth:`update`
    reads a Scene's transforms, :meth:`render` draws a frame.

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
        shadows: cast the sun's shadows with a shadow map (leaves, bark and
            cards onto the ground, the bark and each other). Default True.
        lod_distance: distance from the camera to a tree's centre beyond which
            the tree is drawn coarse (:mod:`treesway.render.lod`), m; None
            draws every tree in full. Default 40.
        shadow_size: shadow map side, texels. Default 2048.
        wind_sheen: lighten the foliage toward its paler underside where the
            wind at its branch is faster than the stand's mean at that height
            this frame (:mod:`treesway.render.sheen`), so the gusts show as
            patches. Default True.
    """

    @on_context_init
    def __init__(self, ctx, model, look: Look | None = None, seed: int = 0, show_leaves: bool = True,
                 show_arrow: bool = True, cpu_leaves: bool = False, shadows: bool = True,
                 lod_distance: float | None = lod.LOD_DISTANCE_M, shadow_size: int = SHADOW_SIZE,
                 wind_sheen: bool = True):
        import moderngl

        self.ctx = ctx
        self.model = model
        self.look = look or Look()
        self.show_leaves = show_leaves
        self.show_arrow = show_arrow
        self.show_bark = True
        self.shadows = bool(shadows)
        self.wind_sheen = bool(wind_sheen)
        self.lod_distance = None if lod_distance is None else float(lod_distance)
        far = None if self.lod_distance is None else lod.FAR_CARDS * self.lod_distance
        self.lod = lod.LodFade(model.n_tree, self.lod_distance, lod.LOD_HYSTERESIS, lod.LOD_FADE_FRAMES)
        """The trees' level of detail (:class:`~treesway.render.lod.LodFade`), stepped once a frame."""
        self.lod_far_cards = lod.LodFade(model.n_tree, far, lod.LOD_HYSTERESIS, lod.LOD_FADE_FRAMES)
        self._mgl = moderngl
        self.bounds = lod.tree_bounds(model)
        lo = np.minimum(model.branch_base.min(0), model.branch_tip.min(0))
        hi = np.maximum(model.branch_base.max(0), model.branch_tip.max(0))
        self.height = float(max(hi[1] - min(lo[1], 0.0), 1.0))
        self.crown_center = np.array([(lo[0] + hi[0]) / 2, lo[1] + 0.62 * (hi[1] - lo[1]), (lo[2] + hi[2]) / 2])
        self.leafy = model.n_leaf > 0
        self.n_tree = model.n_tree

        # ---- bark: detailed and (with level of detail) coarse, each a range of triangles per tree
        self.bones = BranchTexture(ctx, model.n_branch, 3, 4)
        self.bones.write_transforms(model.branch_frame, model.branch_base)
        self.p_branch = program(ctx, "branch")
        occl = branch_occlusion(model)
        self.bark_near = self._bark_vao(build_branch_mesh(model, self.look.bark_color, occlusion=occl))
        self.bark_far = None
        if self.lod_distance is not None:
            self.bark_far = self._bark_vao(build_branch_mesh(
                model, self.look.bark_color, trunk_sides=lod.FAR_TRUNK_SIDES, keep=lod.far_branches(model),
                min_sides=lod.FAR_MIN_SIDES, occlusion=occl))

        # ---- leaves: one instanced quad each, drawn tree by tree
        # without the sheen the leaves and cards are compiled without its code: the frames before it, to the bit
        sheen_def = ("WIND_SHEEN",) if self.wind_sheen else ()
        self.p_leaf = program(ctx, "leaf", defines=(f"LEAF_PETIOLE {geometry.LEAF_PETIOLE!r}", *sheen_def))
        self.flutter: LeafFlutter | None = None
        self._max_texture = int(ctx.info.get("GL_MAX_TEXTURE_SIZE", 0))
        self._gpu_now = False
        self._has_leaves_now = self.leafy
        self._leaf_vaos: dict[tuple[int, str], object] = {}
        self._computed = np.zeros(self.n_tree, bool)
        self._vbo_leaf: Any = None
        self._leaf_buf: Any = None
        self.sheen = np.zeros(model.n_branch, np.float32)
        """(n_branch,) float32 the wind sheen of each branch uploaded by the last :meth:`update`, 0 .. 1
        (0 where the sheen is off and on the branches that carry no leaves)."""
        self.sheen_reference: SheenReference | None = None
        """The static part of the sheen (:class:`~treesway.render.sheen.SheenReference`); None where it is off
        or the model has no leaves."""
        self.sheen_tex: BranchTexture | None = None
        """The sheen as the shaders read it (one R32F texel a branch); None where it is off."""
        self.sheen_shown = self.wind_sheen
        """Whether :meth:`update` shows the sheen (a renderer made with ``wind_sheen`` can hide it and show
        it again: hidden, every branch's sheen is 0 and the frame is the one without it; made without,
        there is nothing to show)."""
        if self.wind_sheen:
            self.sheen_tex = BranchTexture(ctx, model.n_branch, 1, 1)
            self.sheen_tex.write(self.sheen)
        self.p_card = program(ctx, "card", defines=sheen_def)
        self._card_vaos: list = []
        self.card_starts: list = []
        """Per card level (nearer, farther), the (n_tree + 1,) start of each tree's cards."""
        if self.leafy:
            corners = np.array([[-1, 0], [1, 0], [-1, 1], [1, 1]], np.float32)
            self._vbo_corner = ctx.buffer(corners.tobytes())
            self._vbo_leaf_static = ctx.buffer(leaf_instance_data(model, seed).tobytes())
            if self.wind_sheen:  # each leaf's branch, for its sheen (4 bytes a leaf; not made without it)
                self._vbo_leaf_branch = ctx.buffer(np.ascontiguousarray(model.leaf_branch, np.int32).tobytes())
                self.sheen_reference = SheenReference(model)
            if not cpu_leaves:
                self._init_gpu_leaves()
            if self.lod_distance is not None:
                codes = [LEAF_SHAPE_CODE.get(lk.leaf_shape, 0.0) for lk in tree_looks(model)]
                for cell in lod.CARD_CELLS:
                    cards, start = lod.leaf_cards(model, seed, np.array(codes), cell, self.look.light_dir)
                    vbo = ctx.buffer(cards.tobytes())
                    self._card_vaos.append(ctx.vertex_array(self.p_card, [(vbo, lod.CARD_VERTEX,
                                                                            *lod.CARD_ATTRIBUTES)]))
                    self.card_starts.append(start)
                # one atlas of the cluster images side by side, each level's coverage kept
                levels = lod.cluster_atlas(share=False)  # each texel's covered share: card.glsl's hashed test
                self.cluster = ctx.texture(levels[0].shape[1::-1], 4, levels[0].tobytes())
                self.cluster.build_mipmaps()
                for k, lev in enumerate(levels[1:], 1):
                    self.cluster.write(lev.tobytes(), level=k)
                self.cluster.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
                self.cluster.repeat_x = self.cluster.repeat_y = False

        # ---- sky, ground, arrow, shadow map
        self.p_sky = program(ctx, "sky")
        self.vao_sky = ctx.vertex_array(self.p_sky, [])
        self.p_ground = program(ctx, "ground")
        quad = np.array([[0, 0], [1, 0], [0, 1], [1, 1]], np.float32)
        self._vbo_ground = ctx.buffer(quad.tobytes())
        self.vao_ground = ctx.vertex_array(self.p_ground, [(self._vbo_ground, "2f", "in_xz")])
        ao, self.ao_rect = lod.ground_occlusion(self.bounds)
        self.ground_ao = ctx.texture((ao.shape[1], ao.shape[0]), 1, ao.tobytes(), dtype="f4")
        self.ground_ao.filter = (moderngl.LINEAR, moderngl.LINEAR)
        self.ground_ao.repeat_x = self.ground_ao.repeat_y = False
        self.p_solid = program(ctx, "solid")
        self._vbo_arrow = ctx.buffer(arrow_mesh().tobytes())
        self.vao_arrow = ctx.vertex_array(self.p_solid, [(self._vbo_arrow, "3f 3f", "in_pos", "in_normal")])
        self.shadow_map = ShadowMap(ctx, shadow_size) if self.shadows else None
        self._no_shadow = ctx.depth_texture((1, 1))  # bound where no map is sampled
        self._no_shadow.compare_func = "<="
        self.light_view_proj = np.eye(4)
        self.shadow_texel_m = 0.0
        self.wind = np.zeros(3)
        self.last_fade = np.zeros(self.n_tree)
        """Each tree's level of detail in the last frame drawn, 0 (detailed) .. 1 (coarse)."""
        self.last_fade2 = np.zeros(self.n_tree)
        """Each tree's choice between the nearer (0) and the farther (1) cards in the last frame."""

    def _bark_vao(self, bark: BarkBuffers):
        vbo = self.ctx.buffer(bark.vertices.tobytes())
        ibo = self.ctx.buffer(bark.indices.tobytes())
        vao = self.ctx.vertex_array(self.p_branch, [(vbo, "3f 3f 2f 1f 1f 3f", *BRANCH_ATTRIBUTES)],
                                    index_buffer=ibo, index_element_size=4)
        return vao, bark.tree_range, (vbo, ibo)

    def _init_gpu_leaves(self) -> None:
        try:
            self.flutter = LeafFlutter(self.ctx, self.model)
        except self._mgl.Error:  # a GL that cannot compile or bind it: stay on the CPU path
            self.flutter = None

    @property
    def leaf_path(self) -> str:
        """``"gpu"`` when the last :meth:`update` left the flutter to the vertex
        shader, ``"cpu"`` when it uploaded the CPU's leaf transforms."""
        return "gpu" if self._gpu_now else "cpu"

    # ------------------------------------------------------------------
    @on_context
    def update(self, scene) -> None:
        """Upload the scene's current branch transforms (and the flutter's
        inputs, or on the CPU path its leaf transforms) and sample the wind
        for the arrow. Reads the scene only."""
        if scene.model.n_branch != self.model.n_branch:
            raise ValueError("scene and renderer have different trees")
        st = scene.state
        self.bones.write_transforms(st.rot, st.pos)
        self._has_leaves_now = scene.model.n_leaf > 0
        if self.leafy and scene.model.n_leaf == self.model.n_leaf and self.show_leaves:
            lm = scene.leaves
            if self.flutter is not None and supported(self._max_texture, lm, self.model.n_branch):
                self.flutter.update(lm, scene.time, st.wind_at, st.rot)
                self._gpu_now = True
                self._computed[:] = False
            else:
                if self._vbo_leaf is None:
                    self._vbo_leaf = self.ctx.buffer(reserve=self.model.n_leaf * 64, dynamic=True)
                    self._leaf_buf = np.empty((self.model.n_leaf, 4, 4), np.float32)
                self._vbo_leaf.write(scene.leaf_matrices(out=self._leaf_buf).tobytes())
                self._gpu_now = False
            if self.sheen_reference is not None and self.sheen_tex is not None:
                if self.sheen_shown:
                    self.sheen_reference.sheen(st.wind_at, out=self.sheen)
                else:  # hidden (the viewer's W): every branch's 0, which the shaders skip
                    self.sheen[:] = 0.0
                self.sheen_tex.write(self.sheen)
        self.wind = scene.wind.sample(self.crown_center[None, :], scene.time)[0]

    def _leaves_drawn(self) -> bool:
        return self.leafy and self.show_leaves and self._has_leaves_now

    # ------------------------------------------------------------------
    def _fog(self, eye) -> tuple[float, float]:
        lo, hi = self.bounds.lo, self.bounds.hi
        d_near = float(np.linalg.norm(eye - np.clip(eye, lo, hi)))
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        d_far = float(np.sqrt(((corners - eye) ** 2).sum(1)).max())
        start = max(self.look.fog_start_m, d_near)
        return start, max(self.look.fog_end_m, start + 2.5 * (d_far - d_near))

    def _common(self, prog, eye, vp_bytes: bytes, fog: tuple[float, float], shadow_pass: bool = False) -> None:
        lk = self.look
        ld = np.asarray(lk.light_dir, np.float64)
        ld = ld / np.linalg.norm(ld)
        sampled = self.shadow_map is not None and not shadow_pass
        vals = {
            "u_view_proj": vp_bytes, "u_light_dir": tuple(ld), "u_sun_color": lk.sun_color,
            "u_sky_zenith": lk.sky_zenith, "u_sky_horizon": lk.sky_horizon, "u_ground_color": lk.ground_color,
            "u_eye": tuple(eye), "u_fog_start": fog[0], "u_fog_end": fog[1],
            "u_light_view_proj": as_uniform(self.light_view_proj), "u_shadows": int(sampled),
            "u_shadow_texel_m": float(self.shadow_texel_m), "u_shadow_pass": int(shadow_pass),
            "u_shadow_step": (0.6 / self.shadow_map.size if self.shadow_map is not None else 0.0,) * 2,
            "u_shadow_map": _SHADOW, "u_bones": _BONES, "u_sheen": _SHEEN, "u_fade": 0.0, "u_coarse": 0,
        }
        for k, v in vals.items():
            if k in prog:
                if isinstance(v, bytes):
                    prog[k].write(v)
                else:
                    prog[k].value = v

    def set_lod_distance(self, distance: float) -> None:
        """Move the level-of-detail switch of a renderer made with one to
        ``distance`` (m; the far cards' switch moves with it): the viewer's
        window resized, whose camera steps back in a narrower window
        (:func:`~treesway.render.camera.fit_aspect`)."""
        if self.lod_distance is None:
            raise ValueError("set_lod_distance: this renderer was made without level of detail (lod_distance=None)")
        self.lod_distance = float(distance)
        self.lod.distance = self.lod_distance
        self.lod_far_cards.distance = lod.FAR_CARDS * self.lod_distance

    @on_context
    def render(self, camera: Camera, target: RenderTarget, viewport: tuple[int, int, int, int] | None = None) -> None:
        """Draw a frame with ``camera`` into ``target`` (a :class:`RenderTarget`
        or anything with ``use()`` and ``size``) within ``viewport`` (x, y, w, h
        from the bottom left; default the whole target)."""
        mgl = self._mgl
        ctx = self.ctx
        vp = viewport or (0, 0, *target.size)
        aspect = vp[2] / max(vp[3], 1)
        view_proj = camera.view_proj(aspect)
        eye = camera.eye
        b = self.bounds
        dist = np.sqrt(((b.centre - eye) ** 2).sum(1))
        fade = self.lod.update(dist).copy()
        fade2 = self.lod_far_cards.update(dist).copy()
        self.last_fade = fade
        self.last_fade2 = fade2
        seen = lod.spheres_visible(lod.frustum_planes(view_proj), b.centre, b.radius)
        order = np.argsort(dist)
        fog = self._fog(eye)
        leaves = self._leaves_drawn()
        casters = np.zeros(self.n_tree, bool)
        if self.shadow_map is not None:
            sm = self.shadow_map
            # texels about as fine as a pixel of the view at the nearest tree it sees
            near = float(np.min(np.maximum(dist - b.radius, camera.near_m), where=seen, initial=np.inf))
            near = min(near, float(np.linalg.norm(eye - camera.target)))
            pixel = 2.0 * near * np.tan(np.radians(camera.fov_deg) / 2.0) / max(vp[3], 1)
            _, _, texel = fit(self.look.light_dir, b.lo, b.hi, camera, aspect, sm.max_size)
            sm.select(size_for(texel * sm.max_size, pixel, sm.max_size))
            self.light_view_proj, basis, self.shadow_texel_m = fit(self.look.light_dir, b.lo, b.hi, camera, aspect,
                                                                   sm.size)
            casters = lod.spheres_visible(lod.frustum_planes(self.light_view_proj), b.centre, b.radius)
        if leaves and self._gpu_now and self.flutter is not None:
            self._compute_flutter(((seen | casters) & (fade < 1.0)) & ~self._computed)
        ctx.disable(mgl.CULL_FACE | mgl.BLEND)
        ctx.enable(mgl.PROGRAM_POINT_SIZE)
        self.bones.use(_BONES)
        if self.sheen_tex is not None:
            self.sheen_tex.use(_SHEEN)
        if self.shadow_map is not None:
            self._no_shadow.use(_SHADOW)
            sm = self.shadow_map
            sm.fbo.use()
            ctx.viewport = (0, 0, sm.size, sm.size)
            sm.fbo.clear(depth=1.0)
            ctx.enable(mgl.DEPTH_TEST)
            ctx.polygon_offset = 1.5, 3.0
            lvp = as_uniform(self.light_view_proj)
            self._draw_trees(np.flatnonzero(casters), fade, fade2, eye, lvp, fog, leaves, shadow=True,
                             right=basis[0], up=basis[1], point_scale=sm.size * 0.5 * self.light_view_proj[1, 1])
            ctx.polygon_offset = 0.0, 0.0
            sm.texture.use(_SHADOW)
        else:
            self._no_shadow.use(_SHADOW)
        target.use()
        ctx.viewport = vp
        vpb = as_uniform(view_proj)
        ctx.enable(mgl.DEPTH_TEST)
        # trees, nearest first; then the ground and the sky where they are not hidden
        view = camera.view()
        self._draw_trees(order[seen[order]], fade, fade2, eye, vpb, fog, leaves, shadow=False, right=view[0, :3],
                         up=view[1, :3], point_scale=0.5 * vp[3] * camera.projection(aspect)[1, 1])
        pg = self.p_ground
        self._common(pg, eye, vpb, fog)
        half = max(200.0, float(camera.far_m), float(np.max(b.hi - b.lo)))
        cx, cz = 0.5 * (b.lo[0] + b.hi[0]), 0.5 * (b.lo[2] + b.hi[2])
        pg["u_extent"].value = (cx - half, cz - half, cx + half, cz + half)
        pg["u_ao_rect"].value = tuple(float(x) for x in self.ao_rect)
        self.ground_ao.use(_GROUND_AO)
        pg["u_ground_ao"].value = _GROUND_AO
        self.vao_ground.render(mgl.TRIANGLE_STRIP)
        ctx.depth_func = "<="  # the sky sits at the far plane: only where nothing was drawn
        self._common(self.p_sky, eye, vpb, fog)
        self.p_sky["u_inv_view_proj"].write(as_uniform(np.linalg.inv(view_proj)))
        self.vao_sky.render(mgl.TRIANGLES, vertices=3)
        ctx.depth_func = "<"
        if self.show_arrow:
            self._draw_arrow(camera, vpb, aspect, fog)

    def _compute_flutter(self, need) -> None:
        """Run the flutter pass for the trees ``need`` (bool per tree), one
        call per run of consecutive trees."""
        assert self.flutter is not None
        idx = np.flatnonzero(need)
        if idx.size == 0:
            return
        starts = self.model.tree_leaf_start
        breaks = np.flatnonzero(np.diff(idx) != 1) + 1
        for run in np.split(idx, breaks):
            first, stop = int(starts[run[0]]), int(starts[run[-1] + 1])
            self.flutter.compute(self.bones, first, stop - first)
        self._computed[idx] = True
        self.bones.use(_BONES)

    def _draw_trees(self, trees, fade, fade2, eye, vpb: bytes, fog, leaves: bool, shadow: bool, right, up,
                    point_scale: float) -> None:
        """Draw the trees ``trees`` (indices, nearest first): those in full detail
        (fade 0) and in a band tree by tree, runs of consecutive coarse trees
        (fade 1) in one draw call each; the coarse ones with the nearer cards
        (fade2 0), the farther cards (fade2 1) or both (in their band)."""
        mgl = self._mgl
        fade = np.asarray(fade)
        trees = np.asarray(trees, np.int64)
        band = [int(t) for t in trees if 0.0 < fade[t] < 1.0]
        detailed = np.zeros(self.n_tree, bool)
        detailed[trees[fade[trees] <= 0.0]] = True
        coarse = np.zeros(self.n_tree, bool)
        coarse[trees[fade[trees] >= 1.0]] = True
        if self.show_bark:
            pb = self.p_branch
            self._common(pb, eye, vpb, fog, shadow)
            near_vao, near_range, _ = self.bark_near
            for a, z in _runs(detailed):
                self._tree_uniforms(pb, 0.0, 0)
                _draw_range(near_vao, mgl.TRIANGLES, near_range[a][0], near_range[z - 1][1])
            for t in band:
                self._tree_uniforms(pb, float(fade[t]), 0)
                _draw_range(near_vao, mgl.TRIANGLES, *near_range[t])
            if self.bark_far is not None:
                far_vao, far_range, _ = self.bark_far
                for t in band:
                    self._tree_uniforms(pb, float(fade[t]), 1)
                    _draw_range(far_vao, mgl.TRIANGLES, *far_range[t])
                for a, z in _runs(coarse):
                    self._tree_uniforms(pb, 1.0, 1)
                    _draw_range(far_vao, mgl.TRIANGLES, far_range[a][0], far_range[z - 1][1])
        if not leaves:
            return
        pl = self.p_leaf
        self._common(pl, eye, vpb, fog, shadow)
        path = "gpu" if (self._gpu_now and self.flutter is not None) else "cpu"
        starts = self.model.tree_leaf_start
        for t in trees:
            n = int(starts[t + 1] - starts[t])
            if fade[t] < 1.0 and n:
                self._tree_uniforms(pl, float(fade[t]), 0)
                self._leaf_vao(int(t), path).render(mgl.TRIANGLE_STRIP, vertices=4, instances=n)
        if not self._card_vaos:
            return
        pc = self.p_card
        self._common(pc, eye, vpb, fog, shadow)
        self.cluster.use(_CLUSTER)
        for k, v in (("u_cluster", _CLUSTER), ("u_cam_right", tuple(right)), ("u_cam_up", tuple(up)),
                     ("u_point_scale", float(point_scale))):
            if k in pc:
                pc[k].value = v
        (near_vao, farther_vao), (cs, cs2) = self._card_vaos, self.card_starts
        fade2 = np.asarray(fade2)
        # the nearer cards: in the detailed/coarse band, in the nearer/farther band, and whole
        pc["u_atlas_row"].value = 0
        for t in band:
            self._tree_uniforms(pc, float(fade[t]), 1)
            _draw_range(near_vao, mgl.POINTS, cs[t], cs[t + 1])
        between = [int(t) for t in trees if coarse[t] and 0.0 < fade2[t] < 1.0]
        for t in between:
            self._tree_uniforms(pc, float(fade2[t]), 0)
            _draw_range(near_vao, mgl.POINTS, cs[t], cs[t + 1])
        for a, z in _runs(coarse & (fade2 <= 0.0)):
            self._tree_uniforms(pc, 1.0, 1)
            _draw_range(near_vao, mgl.POINTS, cs[a], cs[z])
        pc["u_atlas_row"].value = 1
        for t in between:
            self._tree_uniforms(pc, float(fade2[t]), 1)
            _draw_range(farther_vao, mgl.POINTS, cs2[t], cs2[t + 1])
        for a, z in _runs(coarse & (fade2 >= 1.0)):
            self._tree_uniforms(pc, 1.0, 1)
            _draw_range(farther_vao, mgl.POINTS, cs2[a], cs2[z])

    @staticmethod
    def _tree_uniforms(prog, fade: float, coarse: int) -> None:
        if "u_fade" in prog:
            prog["u_fade"].value = fade
        if "u_coarse" in prog:
            prog["u_coarse"].value = coarse

    def _leaf_vao(self, t: int, path: str):
        """The instanced leaf draw of tree ``t``: its corner quad, its rows of the
        leaf transforms (the flutter pass's, 48 bytes a leaf, or the CPU's, 64)
        and its static leaf data and branches, bound at the tree's first leaf."""
        key = (t, path)
        vao = self._leaf_vaos.get(key)
        if vao is None:
            p = self.p_leaf
            first = int(self.model.tree_leaf_start[t])
            vao = self.ctx.vertex_array(p, [(self._vbo_corner, "2f", "in_corner")])
            if path == "gpu":
                assert self.flutter is not None
                rows, stride = self.flutter.matrices, 48
            else:
                rows, stride = self._vbo_leaf, 64
            for k in range(3):
                vao.bind(p[f"in_row{k}"].location, "f", rows, "4f", offset=first * stride + 16 * k, stride=stride,
                         divisor=1)
            vao.bind(p["in_size"].location, "f", self._vbo_leaf_static, "3f", offset=first * 28, stride=28,
                     divisor=1)
            vao.bind(p["in_tint"].location, "f", self._vbo_leaf_static, "4f", offset=first * 28 + 12, stride=28,
                     divisor=1)
            if "in_branch" in p:  # (the wind sheen's)
                vao.bind(p["in_branch"].location, "i", self._vbo_leaf_branch, "1i", offset=first * 4, stride=4,
                         divisor=1)
            self._leaf_vaos[key] = vao
        return vao

    # ------------------------------------------------------------------
    def arrow_matrix(self, camera: Camera, aspect: float = 16 / 9) -> np.ndarray:
        """World matrix of the wind arrow: in the upper right of the view
        beside the crown, pointing along the wind sampled at the crown, length
        growing with speed, sized for a tree's height or (seen from farther
        away, as a forest) for the camera's distance."""
        w = np.asarray(self.wind, np.float64)
        speed = float(np.linalg.norm(w))
        d = w / speed if speed > 1e-6 else np.array([1.0, 0.0, 0.0])
        # sized for the view: a tree's height, or what a camera this far back would frame as one; and at
        # most 0.6 times the camera's distance (the front, side and top presets frame 0.53-0.57), so that a
        # camera in or near the crown sees a small mark, not a band across the frame
        dist = float(camera.distance_m)
        size = min(max(self.height, dist / 3.0), 0.6 * dist)
        # at least 0.15 of the size long and at most a third of its length thick, so that a light
        # wind's arrow still reads as an arrow (0.25 m long and 0.15 of the size thick made a disc or a
        # mushroom under 2.5 m/s); as long as that from 0 to 2.5 m/s, then growing with the speed
        length = float(np.clip(0.06 * size * speed, 0.15 * size, 0.5 * size))
        thick = min(0.15 * size, length / 3.0)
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

    def _draw_arrow(self, camera: Camera, vpb: bytes, aspect: float, fog) -> None:
        ps = self.p_solid
        self._common(ps, camera.eye, vpb, fog)
        ps["u_model"].write(as_uniform(self.arrow_matrix(camera, aspect)))
        ps["u_color"].value = self.look.arrow_color
        self.vao_arrow.render(self._mgl.TRIANGLES)
