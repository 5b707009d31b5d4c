"""Leaf flutter in the vertex shader (``shaders/flutter.glsl``).

The CPU path uploads every leaf's 4x4 transform each frame
(``scene.leaf_matrices()``, 16,380 leaves = 1 MB for the ``paper`` tree). The
GPU path uploads per frame only what changes:

- the branch transforms (already there for the bark),
- one wind gain per branch, ``min(|wind_at| / reference_speed, max_gain)``,
  and the branch's wind in its own frame over the tilt speed (the blades'
  turn from the wind, :attr:`~treesway.leaves.LeafParams.tilt_deg`),
- the noise phase ``t * rate`` reduced modulo the table length, computed in
  float64 and passed as an integer sample and a fraction,

and once per :class:`~treesway.leaves.LeafMotion` the noise tables (an R32F
texture, ``length x n_tables``), each leaf's terminal branch, rest rotation and
offset, and its three table indices and start offsets (integer + fraction).
The shader reads the tables with ``texelFetch`` and interpolates linearly with
wrap-around itself, exactly like :func:`treesway.leaves.leaf_frame`.

:func:`capture_leaf_matrices` runs the same GLSL through transform feedback,
so tests compare what is drawn with the CPU reference.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .gl import BRANCHES_PER_ROW, BranchTexture, program

F32 = NDArray[np.float32]

FLUTTER_INSTANCE = "1i 3f 3f 3f 3f 3i 3i 3f"
"""Per-leaf static layout: branch, rest rotation rows (3 x 3f), offset (m),
table indices, start offset integer parts, start offset fractions."""
FLUTTER_ATTRIBUTES = ("in_leaf_branch", "in_leaf_rot0", "in_leaf_rot1", "in_leaf_rot2", "in_leaf_offset",
                      "in_noise_index", "in_noise_offset_i", "in_noise_offset_f")

_DTYPE = np.dtype([("branch", "<i4"), ("rot", "<f4", (3, 3)), ("offset", "<f4", 3), ("index", "<i4", 3),
                   ("off_i", "<i4", 3), ("off_f", "<f4", 3)])


def flutter_instance_data(leaves) -> NDArray:
    """(n_leaf,) structured array in the :data:`FLUTTER_INSTANCE` layout, from a
    :class:`~treesway.leaves.LeafMotion` and its model."""
    model = leaves.model
    nb = leaves.noise
    out = np.zeros(model.n_leaf, _DTYPE)
    out["branch"] = model.leaf_branch
    out["rot"] = model.leaf_rot
    out["offset"] = model.leaf_offset
    out["index"] = nb.index
    n_len = nb.tables.shape[1]
    whole = np.floor(nb.offset)
    out["off_i"] = np.mod(whole, n_len).astype(np.int32)
    out["off_f"] = nb.offset - whole
    return out


def branch_gain(leaves, wind_at, n_branch: int, rot=None) -> F32:
    """(n_branch, 4) float32 per branch: the wind gain of its leaves (1
    without wind), then its wind in its own frame over the tilt speed (what
    the blades' turn from the wind reads; 0 without wind or tilt, and then
    ``rot``, the branches' rotations, is not needed)."""
    out = np.zeros((n_branch, 4), np.float32)
    if wind_at is None:
        out[:, 0] = 1.0
        return out
    p = leaves.params
    speed = np.sqrt(np.einsum("ij,ij->i", wind_at, wind_at))
    out[:, 0] = np.minimum(speed / p.reference_speed, p.max_gain)
    if leaves.tilt > 0.0:
        if rot is None:
            raise ValueError("rot: the branches' rotations are needed when the leaves turn from the wind")
        out[:, 1:] = np.einsum("bij,bi->bj", rot, wind_at) / p.tilt_speed
    return out


def phase(leaves, t: float) -> tuple[int, float]:
    """``t * rate`` in table samples as (integer part mod length, fraction), float64."""
    n_len = leaves.noise.tables.shape[1]
    x = float(t) * leaves.noise.rate_hz
    whole = np.floor(x)
    return int(whole) % n_len, float(x - whole)


def supported(max_texture_size: int, leaves, n_branch: int) -> bool:
    """Whether a GL with ``GL_MAX_TEXTURE_SIZE`` = ``max_texture_size`` can hold
    the noise texture and the per-branch textures (:class:`~treesway.render.gl.BranchTexture`)."""
    size = int(max_texture_size)
    n_tab, n_len = leaves.noise.tables.shape
    rows = -(-max(n_branch, 1) // BRANCHES_PER_ROW)
    return size >= max(n_len, n_tab, 3 * min(n_branch, BRANCHES_PER_ROW), rows)


class LeafFlutter:
    """GPU resources of the flutter of one tree: the static per-leaf buffer
    and the noise texture (rebuilt when the scene's :class:`LeafMotion`
    changes), the per-branch gain texture, and the per-frame uniforms."""

    def __init__(self, ctx, model) -> None:
        import moderngl

        self.ctx = ctx
        self.model = model
        self._mgl = moderngl
        self.instances = ctx.buffer(reserve=max(model.n_leaf, 1) * _DTYPE.itemsize)
        self.matrices = ctx.buffer(reserve=max(model.n_leaf, 1) * 48)
        """(n_leaf, 3, 4) float32 rows of the leaf transforms, written by :meth:`compute`."""
        self.prog = program(ctx, "leaf_capture", varyings=("out_row0", "out_row1", "out_row2"))
        self.vao = ctx.vertex_array(self.prog, [(self.instances, FLUTTER_INSTANCE, *FLUTTER_ATTRIBUTES)])
        self.gain = BranchTexture(ctx, model.n_branch, 1, 4)
        self.gain.write(branch_gain(None, None, model.n_branch))
        self.noise: Any = None
        self._source: Any = None
        self.uniforms: dict[str, object] = {"u_phase_i": 0, "u_phase_f": 0.0, "u_amplitude": (0.0, 0.0, 0.0),
                                            "u_spiral": 0.0, "u_tilt": 0.0}

    def set_leaves(self, leaves) -> None:
        """Upload the noise tables and static per-leaf data of ``leaves`` (once per LeafMotion)."""
        if leaves is self._source:
            return
        tables = np.ascontiguousarray(leaves.noise.tables, np.float32)
        n_tab, n_len = tables.shape
        if self.noise is None or self.noise.size != (n_len, n_tab):
            if self.noise is not None:
                self.noise.release()
            self.noise = self.ctx.texture((n_len, n_tab), 1, dtype="f4")
            self.noise.filter = (self._mgl.NEAREST, self._mgl.NEAREST)
            self.noise.repeat_x = self.noise.repeat_y = False
        self.noise.write(tables.tobytes())
        self.instances.write(flutter_instance_data(leaves).tobytes())
        self.uniforms["u_amplitude"] = tuple(float(a) for a in leaves.amplitude)
        self.uniforms["u_spiral"] = float(leaves.params.spiral)
        self.uniforms["u_tilt"] = float(leaves.tilt)
        self._source = leaves

    def update(self, leaves, t: float, wind_at, rot=None) -> None:
        """This frame's gains and noise phase (16 bytes a branch); ``rot``,
        the branches' rotations, when the leaves turn from the wind."""
        self.set_leaves(leaves)
        self.gain.write(branch_gain(leaves, wind_at, self.model.n_branch, rot))
        self.uniforms["u_phase_i"], self.uniforms["u_phase_f"] = phase(leaves, t)

    def compute(self, bones, first: int = 0, count: int | None = None) -> None:
        """Run the flutter shader once per leaf (transform feedback) of the
        leaves ``first .. first + count`` (default all) into their rows of
        :attr:`matrices`. ``bones`` is the branch transforms'
        :class:`~treesway.render.gl.BranchTexture`. Needs a complete
        framebuffer bound (nothing is drawn)."""
        n = self.model.n_leaf - first if count is None else int(count)
        if n <= 0:
            return
        self.bind(self.prog, bones)
        self.vao.transform(self.matrices, mode=self._mgl.POINTS, vertices=n, first=int(first),
                           buffer_offset=48 * int(first))

    def bind(self, prog, bones, first_unit: int = 0) -> None:
        """Textures on units ``first_unit``.. (bones, noise, gain) and the uniforms of ``prog``."""
        assert self.noise is not None, "LeafFlutter.update() before drawing"
        for k, (name, tex) in enumerate((("u_bones", bones), ("u_noise", self.noise), ("u_gain", self.gain))):
            tex.use(first_unit + k)
            if name in prog:
                prog[name].value = first_unit + k
        for name, v in self.uniforms.items():
            if name in prog:
                prog[name].value = v

    def release(self) -> None:
        self.vao.release()
        self.matrices.release()
        self.instances.release()
        self.gain.release()
        if self.noise is not None:
            self.noise.release()


def capture_leaf_matrices(ctx, scene, leaf_ids=None) -> F32:
    """(n, 4, 4) float32 leaf transforms computed by ``flutter.glsl`` on the GPU
    (the renderer's own transform feedback pass, :meth:`LeafFlutter.compute`)
    for the scene's current state, for the leaves ``leaf_ids`` (default all).
    Compare with ``scene.leaf_matrices()``."""
    model = scene.model
    flutter = LeafFlutter(ctx, model)
    flutter.update(scene.leaves, scene.time, scene.state.wind_at, scene.state.rot)
    bones = BranchTexture(ctx, model.n_branch, 3, 4)
    bones.write(scene.branch_matrices()[:, :3, :])
    # a complete framebuffer must be bound even with rasterising off (EGL
    # contexts without a default framebuffer fail the draw otherwise)
    fbo = ctx.simple_framebuffer((1, 1))
    prev = ctx.fbo
    try:
        fbo.use()
        flutter.compute(bones)
        rows = np.frombuffer(flutter.matrices.read(), np.float32).reshape(-1, 3, 4)[: model.n_leaf]
    finally:
        if prev is not None and type(prev.mglo).__name__ != "InvalidObject":
            prev.use()
        bones.release()
        fbo.release()
        flutter.release()
    if leaf_ids is not None:
        rows = rows[np.asarray(leaf_ids, np.int64)]
    mats = np.zeros((len(rows), 4, 4), np.float32)
    mats[:, :3, :] = rows
    mats[:, 3, 3] = 1.0
    return mats
