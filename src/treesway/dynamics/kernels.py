"""Compiled (numba) kernels of the branch dynamics: the hot path.

Every kernel takes a few named groups of arrays instead of long positional
lists (numba passes module-level NamedTuples of arrays as cheaply as the
arrays themselves):

- :class:`Branches`  static per-branch arrays (topology, rest pose, drag);
- :class:`Planes`    the leaf-cluster planes, sorted by branch;
- :class:`Wind`      the wind textures and the directional wind of the frame;
- :class:`Params`    scalar parameters and the coefficient tables;
- :class:`Plan`      how a frame is divided: each tree's sub-steps and each
                     branch's oscillator propagator for its tree's sub-step;
- :class:`Arrays`    the mutable state arrays (the fields of ``dynamics.State``);
- :class:`Scratch`   per-frame work arrays.

The Simulator builds the static groups once (``dynamics.pack``); tests and
tools get them from ``Simulator.packed``.

**Trees in parallel.** A model stores its trees one after another, each
tree's branches contiguous and in topological order (``parent[i] < i``). Trees
do not interact (the wind is a function of position and time), so
:func:`aero_frame` runs a whole frame of one tree -- all its sub-steps -- in
one iteration of a ``prange`` over trees: no synchronisation inside a frame,
each tree's working set stays in the core's cache across its sub-steps, and
each tree is computed by one thread with the same arithmetic whatever the
thread count, so the results are bit-identical for any number of threads.
A single tree runs on one thread.

One aero sub-step of a tree (paper §3.1, Fig. 9)::

    forces      wind at each tip; bare-wood drag; Eqs. 11-15 on every plane,
                and how they change with the branch's own velocity
    propagate   carried[parent] += carried[child], tips -> trunk  (Eq. 19)
    integrate   m u'' + c u' + k u = f per branch, exactly over the sub-step
    kinematics  swing from u (Eq. 6), accumulated trunk -> tips   (Fig. 5)

fused into one trunk -> tips pass (integrate, pose, forces of each branch)
and one tips -> trunk pass per sub-step. The pieces that several kernels
share are inline helpers; numba makes inline helpers that take many arrays
*and branch* several times slower, so helpers are straight-line and the
branching stays in the kernels. ``dynamics/reference.py`` holds plain
branch-by-branch versions that the tests compare against.

Conventions: a branch's state is its tip displacement ``u = (u_x, u_z)`` in the
*pre-swing* frame (its parent's animated frame times its rest rotation),
perpendicular to the axis, so the branch bends and does not stretch. The swing
rotation takes local +Y to ``normalize(u_x, L, u_z)``: the swing angles are
``atan(u / L)`` (Eq. 6).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit, prange

# All compiled code of the branch dynamics lives in this one file: numba's
# on-disk cache does not notice edits to jitted helpers in *other* files. (The
# leaf and noise-bank kernels are self-contained in leaves.py and noise.py.)

# Fast math without "no NaNs / no infinities": a state that goes non-finite
# must stay detectable. error_model="numpy": a division by zero gives inf, not
# an exception from inside the kernel. Without "reassoc": with it, LLVM may
# reorder sums differently in a kernel compiled in this process and in one
# loaded from numba's cache (the callees it can inline differ), and a forest
# baked on Dask workers then differed from the same bake in one process by an
# ulp (about 5 % slower on a 100-tree forest without it; bit-identical runs
# are worth more).
FASTMATH = {"nsz", "arcp", "contract", "afn"}
JIT: Any = dict(cache=True, fastmath=FASTMATH, error_model="numpy")
PARALLEL: Any = dict(JIT, parallel=True)
INLINE: Any = dict(JIT, inline="always")

U_LIMIT = 1e6
"""A tip displacement beyond this (m), or a non-finite state, stops the run."""

BEND_LINEAR_S = 0.02
"""The full model's stiffening acts on a bend ``(|u| / L)^2`` above this
(8.1 degrees, where ``g - 1`` is 1.1e-6): below it the joint is exactly the
linear spring."""

N_COEF = 6
"""Propagator coefficients per branch: ``a - 1, b, c, d, B_u, B_v`` (see :class:`Plan`)."""

RT = 257
RT_DV = 0.25
"""The ``full`` model's table of the crown reconfiguration ``R(V)``: ``RT``
samples ``RT_DV`` m/s apart (0-64 m/s, linear between: within 0.14 % of the law;
beyond 64 m/s the law itself)."""


class Branches(NamedTuple):
    """Static per-branch arrays (``n`` = n_branch, topological order, trees contiguous)."""

    parent: np.ndarray  # (n,) int32, parent index, -1 for a root; parent[i] < i
    rel_rot: np.ndarray  # (n, 3, 3) rest rotation in the parent's frame (in the world for a root)
    attach: np.ndarray  # (n, 3) base in the parent's local frame, m (in the world for a root)
    length: np.ndarray  # (n,) m
    stiffness: np.ndarray  # (n,) k, N/m
    wood_coef: np.ndarray  # (n,) bare-wood drag 1/2 rho C_D (2 r) L, kg/m
    swing_limit: np.ndarray  # (n,) largest |u| of a free root, m (the ground rule); unused elsewhere
    plane_start: np.ndarray  # (n + 1,) int32, branch i's planes are plane_start[i]:plane_start[i + 1]
    tree_start: np.ndarray  # (n_tree + 1,) int32, tree t's branches are tree_start[t]:tree_start[t + 1]
    held: np.ndarray  # (n,) bool, what a held trunk holds: each root and its split trunk's links (model.stem_links)


class Planes(NamedTuple):
    """Leaf-cluster planes (``m`` of them), sorted by branch."""

    area: np.ndarray  # (m,) S, m^2
    normal: np.ndarray  # (m, 3) unit normal in the branch's local frame


class Wind(NamedTuple):
    """The wind field of one frame (Eq. 21)."""

    tex: np.ndarray  # (3, N, N) textures A, B, C, m/s
    shift: np.ndarray  # (4,) texture shift velocities, m/s (A along x, B along z, C along z, C along x)
    texel: float  # texel size, m
    mean0: np.ndarray  # (3,) directional wind W1 at the start of the frame, m/s
    mean1: np.ndarray  # (3,) W1 at the end of the frame, m/s
    model: int = 0  # 0: the paper's (the fields above), 1: atmospheric (the fields below)
    box: np.ndarray = np.zeros((1, 1, 1, 3), np.float32)  # (n1, n2, n3, 3) Mann box, m/s (along, across, up)
    offsets: np.ndarray = np.zeros((1, 3))  # (K, 3) cross-fade offsets into the box, cells
    gust: np.ndarray = np.zeros((2, 2))  # (2, n) gust series (speed, direction)
    atm: np.ndarray = np.zeros(24)  # the atmospheric lookup's scalars (treesway.wind.WindField.atm)


class Params(NamedTuple):
    """Scalar parameters and coefficient tables (sampled uniformly in
    ``s = sin(alpha)`` over [-1, 1])."""

    rho: float  # air density, kg/m^3
    lift: bool  # apply lift
    reconfig_speed: float  # foliage reconfiguration onset, m/s
    vogel: float  # Vogel exponent b: q *= (V / reconfig_speed)^b above it
    fixed_roots: bool  # hold each trunk still (the branches of Branches.held)
    cd: np.ndarray  # (T,) C_D(s)
    cl_cos: np.ndarray  # (T,) C_L(s) / cos(alpha): the lift is q S cl_cos(s) (N - s W_hat)
    # the full model's large-deflection stiffening (:func:`bend_stiffening`); bend_c 0: a linear spring
    bend_c: float = 0.0  # c of g(s) = 1 + c s^3 / (1 - s / s_b), rad^-6
    bend_isb: float = 0.0  # 1 / s_b = 1 / theta_b^2, rad^-2
    bend_s_max: float = math.inf  # the largest s = (|u| / L)^2 a joint is let reach (just under s_b), rad^2


class Plan(NamedTuple):
    """How a frame is divided, tree by tree.

    Each branch's tip obeys ``m u'' + c u' + k u = f`` in each bending
    direction; over a sub-step ``h`` with ``f`` held, the exact solution is
    ``u1 = a u0 + b v0 + B_u f``, ``v1 = c u0 + d v0 + B_v f`` (the
    propagator, ``dynamics.integrator.propagator``)."""

    n_sub: np.ndarray  # (n_tree,) int32, sub-steps of each tree in this frame
    h: np.ndarray  # (n_tree,) sub-step of each tree, s
    coef: np.ndarray  # (n, 6) per branch for its tree's h: a - 1, b, c, d, B_u, B_v


class Arrays(NamedTuple):
    """The mutable state arrays (see ``dynamics.State``; ``n`` rows each)."""

    u: np.ndarray  # (n, 2) tip displacement in the pre-swing bending axes, m
    v: np.ndarray  # (n, 2) its rate, m/s
    rot: np.ndarray  # (n, 3, 3) world rotation
    pos: np.ndarray  # (n, 3) world base, m
    tip: np.ndarray  # (n, 3) world tip, m
    ex: np.ndarray  # (n, 3) pre-swing bending axis x in the world
    ez: np.ndarray  # (n, 3) pre-swing bending axis z in the world
    wind_at: np.ndarray  # (n, 3) wind at each tip, m/s
    wood: np.ndarray  # (n, 3) bare-wood drag, N
    load: np.ndarray  # (n, 3) external load (own wood + planes + force_ext), N
    force_ext: np.ndarray  # (n, 3) extra world force at each tip, N


class Scratch(NamedTuple):
    """The wind samples of a frame (``n`` rows; each tree uses its own rows;
    kept between frames: the end of one is the start of the next). The other
    work arrays live per tree, on its thread (in cache, never written back)."""

    wind0: np.ndarray  # (n, 3) wind at the tips at the start of the frame, m/s
    wind1: np.ndarray  # (n, 3) at the end of the frame (sampled at the start's tips), m/s


# ---------------------------------------------------------------------------
# wind
# ---------------------------------------------------------------------------


@njit(**INLINE)
def _bilinear(tex, u: float, v: float) -> float:
    """Periodic bilinear lookup, ``u`` along axis 0 and ``v`` along axis 1, in
    texels. A power-of-two size (the default, 256) wraps the texel indices
    with a mask (any index, even from a non-finite coordinate, lands inside
    the texture); other sizes wrap the coordinates in floating point (an
    integer modulo by the texture size costs more than the whole lookup)."""
    n = tex.shape[0]
    if n & (n - 1) == 0:
        fu = math.floor(u)
        fv = math.floor(v)
        wu = u - fu
        wv = v - fv
        iu = int(fu)
        jv = int(fv)
        mask = n - 1
        i0 = iu & mask
        j0 = jv & mask
        i1 = (iu + 1) & mask
        j1 = (jv + 1) & mask
    else:
        fn = float(n)
        inv_n = 1.0 / fn
        u = u - fn * math.floor(u * inv_n)  # [0, n)
        v = v - fn * math.floor(v * inv_n)
        fu = math.floor(u)
        fv = math.floor(v)
        wu = u - fu
        wv = v - fv
        i0 = min(int(fu), n - 1)
        j0 = min(int(fv), n - 1)
        i1 = i0 + 1 if i0 < n - 1 else 0
        j1 = j0 + 1 if j0 < n - 1 else 0
    a = tex[i0, j0]
    ab = a + (tex[i0, j1] - a) * wv
    c = tex[i1, j0]
    return ab + ((c + (tex[i1, j1] - c) * wv) - ab) * wu


@njit(**INLINE)
def sample_wind(tex, mean, shift, texel: float, t: float,
                x: float, y: float, z: float) -> tuple[float, float, float]:
    """Eq. 21 at one point: (A(x, y), B(y, z), C(z, x)) + W1, textures shifted by ``shift * t``."""
    inv = 1.0 / texel
    yy = y * inv
    wx = mean[0] + _bilinear(tex[0], (x - shift[0] * t) * inv, yy)
    wy = mean[1] + _bilinear(tex[1], yy, (z - shift[1] * t) * inv)
    wz = mean[2] + _bilinear(tex[2], (z - shift[2] * t) * inv, (x - shift[3] * t) * inv)
    return wx, wy, wz


@njit(**JIT)
def sample_wind_many(tex, mean, shift, texel: float, t: float,
                     pts, out) -> None:
    for i in range(pts.shape[0]):
        wx, wy, wz = sample_wind(tex, mean, shift, texel, t, pts[i, 0], pts[i, 1], pts[i, 2])
        out[i, 0] = wx
        out[i, 1] = wy
        out[i, 2] = wz


# The atmospheric model's lookup: treesway/wind.py keeps the same text
# (tests/test_jit_rule.py pins the copies).


@njit(**INLINE)
def _trilinear3(box, u: float, v: float, w: float) -> tuple[float, float, float]:
    """Periodic trilinear lookup of the three components of ``box`` (nu, nv,
    nw, 3: a cell's three components side by side, so that a lookup reads 4
    cache lines, not 12), every size a power of two (the indices wrap with a
    mask), at ``(u, v, w)`` in cells."""
    fu = math.floor(u)
    fv = math.floor(v)
    fw = math.floor(w)
    au = u - fu
    av = v - fv
    aw = w - fw
    mu = box.shape[0] - 1
    mv = box.shape[1] - 1
    mw = box.shape[2] - 1
    i0 = int(fu) & mu
    j0 = int(fv) & mv
    k0 = int(fw) & mw
    i1 = (i0 + 1) & mu
    j1 = (j0 + 1) & mv
    k1 = (k0 + 1) & mw
    r0 = 0.0
    r1 = 0.0
    r2 = 0.0
    for c in range(3):
        x00 = box[i0, j0, k0, c] + (box[i0, j0, k1, c] - box[i0, j0, k0, c]) * aw
        x01 = box[i0, j1, k0, c] + (box[i0, j1, k1, c] - box[i0, j1, k0, c]) * aw
        x10 = box[i1, j0, k0, c] + (box[i1, j0, k1, c] - box[i1, j0, k0, c]) * aw
        x11 = box[i1, j1, k0, c] + (box[i1, j1, k1, c] - box[i1, j1, k0, c]) * aw
        x0 = x00 + (x01 - x00) * av
        x1 = x10 + (x11 - x10) * av
        r = x0 + (x1 - x0) * au
        if c == 0:
            r0 = r
        elif c == 1:
            r1 = r
        else:
            r2 = r
    return r0, r1, r2


@njit(**INLINE)
def atmos_time(offsets, atm, t: float) -> tuple[float, float, int, int]:
    """What the atmospheric wind (:func:`sample_atmos`) owes to the time
    alone, made once for every point sampled at ``t``: the cross-fade's two
    weights (energy-preserving, smoothstep in phase) and the two offsets'
    rows (segment k and k + 1 of ``tau`` seconds)."""
    s = t * atm[6]
    fk = math.floor(s)
    f = s - fk
    g = f * f * (3.0 - 2.0 * f)
    wa = math.cos(0.5 * math.pi * g)
    wb = math.sin(0.5 * math.pi * g)
    mo = offsets.shape[0] - 1
    k0 = int(fk) & mo
    k1 = (k0 + 1) & mo
    return wa, wb, k0, k1


@njit(**INLINE)
def sample_atmos_at(box, offsets, gust, atm, t: float, timed, x: float, y: float,
                    z: float) -> tuple[float, float, float]:
    """:func:`sample_atmos` at one point, the time's part ``timed`` made
    (:func:`atmos_time` of the same ``t``)."""
    dx = atm[0]
    dz = atm[1]
    along = x * dx + z * dz
    cross = z * dx - x * dz
    # the directional wind where the gust envelope is now: it travels at U_c
    tg = t - along * atm[19]
    mg = gust.shape[1] - 1  # the series' length, a power of two: the index wraps with a mask
    gx = tg * atm[18]
    fg = math.floor(gx)
    wg = gx - fg
    i0 = int(fg) & mg
    i1 = (i0 + 1) & mg
    g0 = gust[0, i0] + (gust[0, i1] - gust[0, i0]) * wg
    g1 = gust[1, i0] + (gust[1, i1] - gust[1, i0]) * wg
    speed = max(atm[12] * (1.0 + atm[13] * g0), 0.0)
    if tg >= atm[17]:
        speed += atm[16]
    if atm[14] == 0.0:  # a steady direction: its cosine and sine, made once (math.cos, math.sin: the same bits)
        ca = atm[21]
        sa = atm[23]
    else:
        ang = atm[15] + atm[14] * g1
        ca = math.cos(ang)
        sa = math.sin(ang)
    # the height profile: exponential in the canopy, log law above
    h = atm[7]
    zz = max(y, 0.0)
    if zz >= h:
        prof = math.log((zz - atm[9]) / atm[10]) * atm[11]
        turb = 1.0
    else:
        e = zz / h - 1.0
        prof = atm[22] * math.exp(atm[8] * e)
        turb = math.exp(atm[20] * e)
    # turbulence: the box moves with U_c; cross-faded between the offsets of segments k and k + 1
    wa, wb, k0, k1 = timed
    u = (along - atm[5] * t) * atm[2]
    v = cross * atm[3]
    w = y * atm[4]
    a0, a1, a2 = _trilinear3(box, u + offsets[k0, 0], v + offsets[k0, 1], w + offsets[k0, 2])
    b0, b1, b2 = _trilinear3(box, u + offsets[k1, 0], v + offsets[k1, 1], w + offsets[k1, 2])
    tu = (wa * a0 + wb * b0) * turb
    tv = (wa * a1 + wb * b1) * turb
    tw = (wa * a2 + wb * b2) * turb
    m = prof * speed
    return (m * ca + tu * dx - tv * dz, tw, m * sa + tu * dz + tv * dx)


@njit(**INLINE)
def sample_atmos(box, offsets, gust, atm, t: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """The atmospheric wind at one point (docs/physics.md, "The atmospheric
    wind"): the travelling directional wind ``W1(t - x.d / U_c)`` times the
    height profile, plus the turbulence of a periodic 3-D box (components
    along the wind, across it and up) frozen into the flow at ``U_c`` and
    cross-faded between two random offsets every ``tau`` seconds. ``atm``
    holds the scalars (see ``wind.ATM_*``). Many points at one time:
    :func:`atmos_time` once, then :func:`sample_atmos_at` (the same bits)."""
    return sample_atmos_at(box, offsets, gust, atm, t, atmos_time(offsets, atm, t), x, y, z)


@njit(**JIT)
def sample_atmos_many(box, offsets, gust, atm, t: float, pts, out) -> None:
    tw = atmos_time(offsets, atm, t)
    for i in range(pts.shape[0]):
        wx, wy, wz = sample_atmos_at(box, offsets, gust, atm, t, tw, pts[i, 0], pts[i, 1], pts[i, 2])
        out[i, 0] = wx
        out[i, 1] = wy
        out[i, 2] = wz


@njit(**INLINE)
def _sample_tips(wind, t, mean, tip, s, e, out):
    """``out[i]`` = the wind at ``tip[i]`` at time ``t`` for branches ``s:e``."""
    for i in range(s, e):
        a, b, c = sample_wind(wind.tex, mean, wind.shift, wind.texel, t, tip[i, 0], tip[i, 1], tip[i, 2])
        out[i, 0] = a
        out[i, 1] = b
        out[i, 2] = c


@njit(**INLINE)
def _sample_tips_atmos(wind, t, tip, s, e, out):
    """:func:`_sample_tips` of the atmospheric model."""
    tw = atmos_time(wind.offsets, wind.atm, t)
    for i in range(s, e):
        a, b, c = sample_atmos_at(wind.box, wind.offsets, wind.gust, wind.atm, t, tw, tip[i, 0], tip[i, 1],
                                  tip[i, 2])
        out[i, 0] = a
        out[i, 1] = b
        out[i, 2] = c


# ---------------------------------------------------------------------------
# pose (Fig. 5): straight-line helpers shared by every kernel
# ---------------------------------------------------------------------------


@njit(**INLINE)
def _pre_root(br, st, i):
    """A root's base (written to ``pos[i]``) and pre-swing frame (returned,
    9 numbers row-major): its rest placement in the world."""
    for a in range(3):
        st.pos[i, a] = br.attach[i, a]
    rr = br.rel_rot
    return (rr[i, 0, 0], rr[i, 0, 1], rr[i, 0, 2], rr[i, 1, 0], rr[i, 1, 1], rr[i, 1, 2],
            rr[i, 2, 0], rr[i, 2, 1], rr[i, 2, 2])


@njit(**INLINE)
def _pre_child(br, st, p, i):
    """Branch ``i``'s base (written to ``pos[i]``) and pre-swing frame
    (returned, 9 numbers row-major): its parent ``p``'s animated frame times
    its rest rotation; the parent is posed. (Scalars, not a scratch array: the
    compiler keeps them in registers.)"""
    r = st.rot
    q = br.rel_rot
    p00, p01, p02 = r[p, 0, 0], r[p, 0, 1], r[p, 0, 2]
    p10, p11, p12 = r[p, 1, 0], r[p, 1, 1], r[p, 1, 2]
    p20, p21, p22 = r[p, 2, 0], r[p, 2, 1], r[p, 2, 2]
    q00, q01, q02 = q[i, 0, 0], q[i, 0, 1], q[i, 0, 2]
    q10, q11, q12 = q[i, 1, 0], q[i, 1, 1], q[i, 1, 2]
    q20, q21, q22 = q[i, 2, 0], q[i, 2, 1], q[i, 2, 2]
    ax, ay, az = br.attach[i, 0], br.attach[i, 1], br.attach[i, 2]
    bx, by, bz = st.pos[p, 0], st.pos[p, 1], st.pos[p, 2]
    st.pos[i, 0] = bx + p00 * ax + p01 * ay + p02 * az
    st.pos[i, 1] = by + p10 * ax + p11 * ay + p12 * az
    st.pos[i, 2] = bz + p20 * ax + p21 * ay + p22 * az
    return (p00 * q00 + p01 * q10 + p02 * q20, p00 * q01 + p01 * q11 + p02 * q21, p00 * q02 + p01 * q12 + p02 * q22,
            p10 * q00 + p11 * q10 + p12 * q20, p10 * q01 + p11 * q11 + p12 * q21, p10 * q02 + p11 * q12 + p12 * q22,
            p20 * q00 + p21 * q10 + p22 * q20, p20 * q01 + p21 * q11 + p22 * q21, p20 * q02 + p21 * q12 + p22 * q22)


@njit(**INLINE)
def _swing_pose(br, st, i, pre):
    """Pre-swing axes, world rotation (the pre-swing frame ``pre``, 9 numbers
    row-major, times the swing of ``u[i]``, Eq. 6) and tip of branch ``i``.

    The swing takes +Y to ``t = normalize(u_x, L, u_z)`` (minimal rotation,
    Rodrigues without trigonometry): ``S = I + [v]x + [v]x^2 / (1 + t_y)``,
    ``v = Y x t``, i.e. rows ``(1 - k tx^2, tx, -k tx tz)``, ``(-tx, ty, -tz)``,
    ``(-k tx tz, tz, 1 - k tz^2)`` with ``k = 1 / (1 + t_y)``."""
    length = br.length[i]
    ux = st.u[i, 0]
    uz = st.u[i, 1]
    inv = 1.0 / math.sqrt(ux * ux + length * length + uz * uz)
    tx = ux * inv
    ty = length * inv
    tz = uz * inv
    k = 1.0 / (1.0 + ty)
    s00 = 1.0 - k * tx * tx
    s02 = -k * tx * tz
    s22 = 1.0 - k * tz * tz
    for a in range(3):
        c0 = pre[3 * a]
        c1 = pre[3 * a + 1]
        c2 = pre[3 * a + 2]
        st.ex[i, a] = c0
        st.ez[i, a] = c2
        st.rot[i, a, 0] = c0 * s00 - c1 * tx + c2 * s02
        y = c0 * tx + c1 * ty + c2 * tz
        st.rot[i, a, 1] = y
        st.rot[i, a, 2] = c0 * s02 - c1 * tz + c2 * s22
        st.tip[i, a] = st.pos[i, a] + length * y


@njit(**JIT)
def kinematics(br, st):
    """Trunk -> tips: world rotation ``rot``, base ``pos``, ``tip`` and the
    pre-swing bending axes ``ex``, ``ez`` of every branch from ``u`` (one
    thread: it poses a state at rest once; the frames pose as they step)."""
    for i in range(br.parent.shape[0]):
        p = br.parent[i]
        if p < 0:
            pre = _pre_root(br, st, i)
        else:
            pre = _pre_child(br, st, p, i)
        _swing_pose(br, st, i, pre)


@njit(**PARALLEL)
def expand_pose(br, st, red, index, owner):
    """Motion LOD (:mod:`treesway.trees.lod`): the full tree's state from its
    reduced skeleton's, tree by tree in parallel. A kept branch (``index[i]``
    its reduced row, >= 0) copies that row's swing, pose, wind and loads; a
    pruned one stays at rest on the branch it grows on (posed from its
    parent; its ``u``, ``v``, load and wood drag 0 from
    :meth:`~treesway.dynamics.lod.Expander.rest_pruned` on: the kept branch
    carries them), in the wind of the kept branch it rides on (``owner[i]``)."""
    for t in prange(br.tree_start.shape[0] - 1):
        _expand_tree(br, st, red, index, owner, t)


@njit(**PARALLEL)
def ride_tips(own, kept, c, pos, rot, tip, out):
    """Motion LOD: tips of full-model branches from the reduced pose
    (:meth:`~treesway.dynamics.lod.Expander.tips`): row ``r`` is the tip of
    reduced branch ``own[r]`` where ``kept[r]``, else that branch's base plus
    its rotation times the rest offset ``c[r]`` (a pruned twig at rest on it)."""
    for r in prange(own.shape[0]):
        o = own[r]
        if kept[r]:
            for a in range(3):
                out[r, a] = tip[o, a]
        else:
            for a in range(3):
                out[r, a] = pos[o, a] + rot[o, a, 0] * c[r, 0] + rot[o, a, 1] * c[r, 1] + rot[o, a, 2] * c[r, 2]


@njit(**JIT)
def _expand_tree(br, st, red, index, owner, t):
    """:func:`expand_pose` for tree ``t``, on the calling thread. (Its loop
    inside ``prange`` itself wrote nothing in numba 0.68: the pattern of
    :func:`full_frame`, a kernel per tree, does.)"""
    for i in range(br.tree_start[t], br.tree_start[t + 1]):
        r = index[i]
        if r >= 0:
            for a in range(2):
                st.u[i, a] = red.u[r, a]
                st.v[i, a] = red.v[r, a]
            for a in range(3):
                st.pos[i, a] = red.pos[r, a]
                st.tip[i, a] = red.tip[r, a]
                st.ex[i, a] = red.ex[r, a]
                st.ez[i, a] = red.ez[r, a]
                st.wind_at[i, a] = red.wind_at[r, a]
                st.load[i, a] = red.load[r, a]
                st.wood[i, a] = red.wood[r, a]
                for b in range(3):
                    st.rot[i, a, b] = red.rot[r, a, b]
        else:  # (its u, v, load and wood stay 0: Expander.rest_pruned set them)
            pre = _pre_child(br, st, br.parent[i], i)
            _swing_pose(br, st, i, pre)
            o = owner[i]
            for a in range(3):
                st.wind_at[i, a] = red.wind_at[o, a]


@njit(**INLINE)
def _propagate(parent, load, s, e):
    """Eq. 19, tips -> trunk over branches ``s:e`` (whole trees)."""
    for i in range(e - 1, s - 1, -1):
        p = parent[i]
        if p >= 0:
            load[p, 0] += load[i, 0]
            load[p, 1] += load[i, 1]
            load[p, 2] += load[i, 2]


@njit(**JIT)
def propagate(parent, load):
    """Eq. 19, tips -> trunk: each branch passes to its parent's tip the load
    it carries (the sum of the external forces on its whole subtree)."""
    _propagate(parent, load, 0, parent.shape[0])


# ---------------------------------------------------------------------------
# the aero method
# ---------------------------------------------------------------------------


@njit(**INLINE)
def _lookup(tab, s: float) -> float:
    """A table sampled uniformly in ``s`` over [-1, 1], linear between samples
    (indexing by ``s = sin(alpha)`` saves an ``asin``)."""
    m = tab.shape[0] - 1
    x = min(max((s + 1.0) * 0.5 * m, 0.0), m - 1e-9)
    j = int(x)
    w = x - j
    return tab[j] * (1.0 - w) + tab[j + 1] * w


@njit(**JIT)
def propagator(k, m, c, h, out):
    """``out[i]`` = the exact sub-step of ``m u'' + c u' + k u = f`` over
    ``h[i]`` with ``f`` held: ``a - 1, b, c, d, B_u, B_v`` of
    ``u1 = a u0 + b v0 + B_u f``, ``v1 = c u0 + d v0 + B_v f`` (under-,
    critically and over-damped; ``dynamics.integrator.propagator``)."""
    for i in range(k.shape[0]):
        hh = h[i]
        w2 = k[i] / m[i]
        g = c[i] / (2.0 * m[i])  # decay rate
        q = w2 - g * g
        wd = math.sqrt(abs(q))
        x = wd * hh
        e = math.exp(-g * hh)
        if q > 0.0:  # under-damped
            ec = e * math.cos(x)
            es = e * math.sin(x) / wd if x > 1e-8 else e * hh
        else:  # over-damped, written so that nothing overflows; critical: S = h
            ep = math.exp((wd - g) * hh)
            em = math.exp(-(wd + g) * hh)
            ec = 0.5 * (ep + em)
            es = (ep - em) / (2.0 * wd) if x > 1e-8 else e * hh
        a = ec + g * es
        out[i, 0] = a - 1.0
        out[i, 1] = es
        out[i, 2] = -w2 * es
        out[i, 3] = ec - g * es
        out[i, 4] = (1.0 - a) / k[i]
        out[i, 5] = es / m[i]


@njit(**INLINE)
def _advance(ux, uz, vx, vz, fx, fz, j00, j01, j10, j11, am1, b, c, d, bu, bv, inv_h):
    """One sub-step of a branch's tip in its two bending directions.

    ``m u'' + c u' + k u = f(u')`` with ``f`` held over the step at its value
    at the start, except for its dependence on the branch's own velocity: the
    branch's own aerodynamic force (planes and wood) is a linear map of the
    air velocity relative to it, frozen at its present value (``F ~ M r``,
    ``M r0 = F(r0)``), so ``f = f_w + J u'`` with ``J = -E^T M E`` and
    ``f_w = f0 - J v0`` the force the same map gives the branch at rest; the
    velocity is taken as the step's mean, ``(u1 - u0) / h`` (implicit). The
    structural oscillator is advanced exactly (propagator ``a - 1, b, c, d,
    B_u, B_v``). So neither the stiffness nor the aerodynamic damping bounds
    the step: over a step the energy ``m v^2 / 2 + k u^2 / 2`` changes by the
    work of ``f_w`` (zero in still air) plus ``dU^T J dU / h <= 0`` (``M``'s
    symmetric part, the drag, is positive; the lift's part is antisymmetric
    and does no work). Returns ``u1, v1``."""
    wx = fx - (j00 * vx + j01 * vz)
    wz = fz - (j10 * vx + j11 * vz)
    g = bu * inv_h
    m00 = 1.0 - g * j00
    m01 = -g * j01
    m10 = -g * j10
    m11 = 1.0 - g * j11
    rx = am1 * ux + b * vx + bu * wx
    rz = am1 * uz + b * vz + bu * wz
    inv = 1.0 / (m00 * m11 - m01 * m10)  # >= 1: J's symmetric part is negative (drag >= 0)
    dx = (m11 * rx - m01 * rz) * inv
    dz = (m00 * rz - m10 * rx) * inv
    gx = wx + (j00 * dx + j01 * dz) * inv_h
    gz = wz + (j10 * dx + j11 * dz) * inv_h
    return ux + dx, uz + dz, c * ux + d * vx + bv * gx, c * uz + d * vz + bv * gz


@njit(**PARALLEL)
def aero_frame(br, pl, prm, wind, plan, t0, sample0, st, scr, fail):
    """One frame of the aero method, from ``t0`` to ``t0 + n_sub * h`` of each
    tree; leaves the kinematics consistent with the final ``u``.

    Per tree (``prange``): the wind at its tips at the start (if
    ``sample0``; else ``scr.wind0`` holds it already) and the end of the frame,
    interpolated linearly in time for the sub-steps (at each sub-step's
    midpoint): sampling is the costliest part of a sub-step, and the field
    varies over tenths of a second, not milliseconds. Then ``n_sub + 1``
    trunk -> tips passes: pass ``k`` integrates sub-step ``k - 1`` and poses
    each branch (``k > 0``), then computes its own forces for sub-step ``k``
    (``k < n_sub``), followed by a tips -> trunk pass carrying the loads.

    On return ``st.load`` holds the external loads of the last sub-step (not
    carried), ``st.wind_at`` its wind, and ``fail[t]`` the time at which tree
    ``t`` went non-finite or beyond :data:`U_LIMIT` (left as it was, NaN,
    when it did not; a failed tree stops there)."""
    for t in prange(br.tree_start.shape[0] - 1):
        aero_tree(br, pl, prm, wind, plan, t0, sample0, st, scr, fail, t)


@njit(**JIT)
def aero_tree(br, pl, prm, wind, plan, t0, sample0, st, scr, fail, t):
    """:func:`aero_frame` for tree ``t`` alone, on the calling thread (what
    each thread runs; a model of one tree calls it directly). (A function of
    its own: numba loses writes into NamedTuple members made directly in a
    ``prange`` body.)"""
    s = br.tree_start[t]
    e = br.tree_start[t + 1]
    n_sub = plan.n_sub[t]
    h = plan.h[t]
    inv_h = 1.0 / h
    # this tree's work arrays, on its thread: carried load (N); and J (row-major
    # 2x2, N s/m, see _advance) and half the own wood drag on the bending axes
    carried = np.empty((e - s, 3))
    aux = np.empty((e - s, 6))
    if wind.model == 1:
        if sample0:
            _sample_tips_atmos(wind, t0, st.tip, s, e, scr.wind0)
        _sample_tips_atmos(wind, t0 + n_sub * h, st.tip, s, e, scr.wind1)
    else:
        if sample0:
            _sample_tips(wind, t0, wind.mean0, st.tip, s, e, scr.wind0)
        _sample_tips(wind, t0 + n_sub * h, wind.mean1, st.tip, s, e, scr.wind1)
    n_pass = n_sub + 1
    k = 0
    while k < n_pass:
        frac = (k + 0.5) / n_sub
        bad = False
        for i in range(s, e):
            p = br.parent[i]
            if k > 0:
                # -- integrate sub-step k - 1 (the carried load, less half the
                #    branch's own wood drag: it acts at mid-length)
                if not (prm.fixed_roots and br.held[i]):
                    li = i - s
                    bx = carried[li, 0]
                    by = carried[li, 1]
                    bz = carried[li, 2]
                    ux, uz, vx, vz = _advance(
                        st.u[i, 0], st.u[i, 1], st.v[i, 0], st.v[i, 1],
                        bx * st.ex[i, 0] + by * st.ex[i, 1] + bz * st.ex[i, 2] - aux[li, 4],
                        bx * st.ez[i, 0] + by * st.ez[i, 1] + bz * st.ez[i, 2] - aux[li, 5],
                        aux[li, 0], aux[li, 1], aux[li, 2], aux[li, 3],
                        plan.coef[i, 0], plan.coef[i, 1], plan.coef[i, 2], plan.coef[i, 3],
                        plan.coef[i, 4], plan.coef[i, 5], inv_h)
                    if p < 0:
                        # the ground rule: a free root swings at most to its limit,
                        # where it stops (no bounce)
                        r = math.sqrt(ux * ux + uz * uz)
                        lim = br.swing_limit[i]
                        if r > lim:
                            ux, uz, vx, vz = _stop_at(ux, uz, vx, vz, r, lim)
                    if not (abs(ux) + abs(uz) < U_LIMIT and abs(vx) + abs(vz) < 1e30):
                        bad = True
                    st.u[i, 0] = ux
                    st.u[i, 1] = uz
                    st.v[i, 0] = vx
                    st.v[i, 1] = vz
                # -- pose (Fig. 5)
                if p < 0:
                    pre = _pre_root(br, st, i)
                else:
                    pre = _pre_child(br, st, p, i)
                _swing_pose(br, st, i, pre)
            if k < n_sub:
                # -- own forces for sub-step k and how they change with the own velocity
                wx = scr.wind0[i, 0] + frac * (scr.wind1[i, 0] - scr.wind0[i, 0])
                wy = scr.wind0[i, 1] + frac * (scr.wind1[i, 1] - scr.wind0[i, 1])
                wz = scr.wind0[i, 2] + frac * (scr.wind1[i, 2] - scr.wind0[i, 2])
                e0x = st.ex[i, 0]
                e0y = st.ex[i, 1]
                e0z = st.ex[i, 2]
                e1x = st.ez[i, 0]
                e1y = st.ez[i, 1]
                e1z = st.ez[i, 2]
                # air velocity relative to the branch's *own* tip (Eq. 17 damping
                # without feeding the ancestors' motion back, docs/physics.md §3)
                rx = wx - (e0x * st.v[i, 0] + e1x * st.v[i, 1])
                ry = wy - (e0y * st.v[i, 0] + e1y * st.v[i, 1])
                rz = wz - (e0z * st.v[i, 0] + e1z * st.v[i, 1])
                # bare wood: a cylinder across the flow, 1/2 rho C_D (2 r) L |r_p| r_p
                ax = st.rot[i, 0, 1]
                ay = st.rot[i, 1, 1]
                az = st.rot[i, 2, 1]
                da = rx * ax + ry * ay + rz * az
                px = rx - da * ax
                py = ry - da * ay
                pz = rz - da * az
                pn = math.sqrt(px * px + py * py + pz * pz)
                cw = br.wood_coef[i]
                dx = cw * pn * px
                dy = cw * pn * py
                dz = cw * pn * pz
                lx = dx + st.force_ext[i, 0]
                ly = dy + st.force_ext[i, 1]
                lz = dz + st.force_ext[i, 2]
                # the velocity dependence, as a linear map of the relative air
                # velocity frozen at its present value, F ~ M r with M r0 = F(r0)
                # (see _advance): wood M = cw |p| (I - a a^T), symmetric; on the
                # bending axes (E = [ex ez], E^T E = I) J = -E^T M E, half for the wood
                ga0 = e0x * ax + e0y * ay + e0z * az
                ga1 = e1x * ax + e1y * ay + e1z * az
                hw = 0.5 * cw * pn
                j00 = -hw * (1.0 - ga0 * ga0)
                j01 = hw * ga0 * ga1
                j11 = -hw * (1.0 - ga1 * ga1)
                j10 = j01
                j_lo = br.plane_start[i]
                j_hi = br.plane_start[i + 1]
                speed = math.sqrt(rx * rx + ry * ry + rz * rz) if j_hi > j_lo else 0.0
                if speed > 1e-9:
                    inv = 1.0 / speed
                    hx = rx * inv
                    hy = ry * inv
                    hz = rz * inv
                    q0 = 0.5 * prm.rho * speed * speed  # Eq. 11
                    if speed > prm.reconfig_speed:  # foliage reconfiguration
                        q0 *= (speed / prm.reconfig_speed) ** prm.vogel
                    drag = 0.0  # |drag| of the branch's planes, along W_hat
                    fx = 0.0  # their lift, perpendicular to W_hat
                    fy = 0.0
                    fz = 0.0
                    for j in range(j_lo, j_hi):
                        # §3.1: the plane is fixed to its branch, so it turns as the branch swings
                        nx = (st.rot[i, 0, 0] * pl.normal[j, 0] + st.rot[i, 0, 1] * pl.normal[j, 1]
                              + st.rot[i, 0, 2] * pl.normal[j, 2])
                        ny = (st.rot[i, 1, 0] * pl.normal[j, 0] + st.rot[i, 1, 1] * pl.normal[j, 1]
                              + st.rot[i, 1, 2] * pl.normal[j, 2])
                        nz = (st.rot[i, 2, 0] * pl.normal[j, 0] + st.rot[i, 2, 1] * pl.normal[j, 1]
                              + st.rot[i, 2, 2] * pl.normal[j, 2])
                        sa = min(max(nx * hx + ny * hy + nz * hz, -1.0), 1.0)  # Eq. 12: sin(alpha)
                        q = q0 * pl.area[j]
                        drag += q * _lookup(prm.cd, sa)  # Eq. 14: along W_hat
                        if prm.lift:
                            # Eq. 13: V_L = (N - s W_hat) / cos(alpha), L = q C_L
                            g = q * _lookup(prm.cl_cos, sa)
                            fx += g * (nx - sa * hx)
                            fy += g * (ny - sa * hy)
                            fz += g * (nz - sa * hz)
                    lx += drag * hx + fx  # Eq. 15
                    ly += drag * hy + fy
                    lz += drag * hz + fz
                    # planes: M = (drag / V) I + (F_L r^T - r F_L^T) / V^2, the lift's
                    # part antisymmetric (it does no work on the relative motion)
                    kd = drag * inv
                    gr0 = e0x * rx + e0y * ry + e0z * rz
                    gr1 = e1x * rx + e1y * ry + e1z * rz
                    gf0 = e0x * fx + e0y * fy + e0z * fz
                    gf1 = e1x * fx + e1y * fy + e1z * fz
                    al = (gf0 * gr1 - gr0 * gf1) * inv * inv
                    j00 -= kd
                    j11 -= kd
                    j01 -= al
                    j10 += al
                li = i - s
                carried[li, 0] = lx
                carried[li, 1] = ly
                carried[li, 2] = lz
                aux[li, 0] = j00
                aux[li, 1] = j01
                aux[li, 2] = j10
                aux[li, 3] = j11
                aux[li, 4] = 0.5 * (e0x * dx + e0y * dy + e0z * dz)
                aux[li, 5] = 0.5 * (e1x * dx + e1y * dy + e1z * dz)
                if k == n_sub - 1:  # the state reports the last sub-step's loads
                    st.wind_at[i, 0] = wx
                    st.wind_at[i, 1] = wy
                    st.wind_at[i, 2] = wz
                    st.wood[i, 0] = dx
                    st.wood[i, 1] = dy
                    st.wood[i, 2] = dz
                    st.load[i, 0] = lx
                    st.load[i, 1] = ly
                    st.load[i, 2] = lz
        if bad:
            fail[t] = t0 + k * h
            n_pass = 0  # this tree stops here
        elif k < n_sub:
            for i in range(e - 1, s, -1):  # Eq. 19, tips -> trunk (the root, first, passes nothing)
                q = br.parent[i] - s
                li = i - s
                carried[q, 0] += carried[li, 0]
                carried[q, 1] += carried[li, 1]
                carried[q, 2] += carried[li, 2]
        k += 1


# ---------------------------------------------------------------------------
# the full model: whole-tree dynamics (articulated, linearised about rest)
# ---------------------------------------------------------------------------


@njit(**INLINE)
def bend_stiffening(s: float, c: float, isb: float) -> tuple[float, float]:
    """The joint's large-deflection stiffening at ``s = (|u| / L)^2`` (the
    bend ``theta = |u| / L`` squared): ``(g, g')`` of the restoring force
    ``k g(s) u``, ``g(s) = 1 + c s^3 / (1 - s / s_b)`` (1 for small bends, a
    pole at the bend limit ``theta_b``, ``isb = 1 / theta_b^2``), and its
    derivative ``dg/ds`` (the tangent stiffness is ``k (g 1 + 2 g' u u^T /
    L^2)``). ``s`` must be below ``s_b`` (the caller caps it)."""
    d = 1.0 - s * isb
    s2 = s * s
    g = 1.0 + c * s2 * s / d
    gp = c * s2 * (3.0 - 2.0 * s * isb) / (d * d)
    return g, gp


@njit(**INLINE)
def _bend_linearise(kk, cc, il2, u0x, u0z, vx, vz, h, c, isb, s_max):
    """The stiffening of a joint bent past ``BEND_LINEAR_S``, linearised about
    its bend ``u0`` at the sub-step's start for the articulated solve: what
    its force and damping take off ``b`` beyond the rest spring's (2), the
    spring's part of it at ``w = 0``, ``A`` (2), the spring tangent's excess
    over ``k`` in ``D~``, ``T`` (3: t00, t01, t11), and all it adds to ``D~``
    (3). The force ``k g (u0 + h/2 v0) + k g_q (u0 . v0) h/2 u0``, ``g_q = 2
    g' / L^2``, and ``T = h^2/4 k ((g - 1) 1 + g_q u0 u0^T)``; the structural
    damping keeps its ratio on the stiffer joint: ``c sqrt(g)`` across the
    bend, ``c sqrt(g + 2 s g')`` along it (the tangent's two stiffnesses),
    its excess over ``c`` implicit too."""
    s = min((u0x * u0x + u0z * u0z) * il2, s_max)
    g, gp = bend_stiffening(s, c, isb)
    sx = u0x + 0.5 * h * vx
    sz = u0z + 0.5 * h * vz
    gq = 2.0 * gp * il2
    kq = kk * gq * (u0x * vx + u0z * vz) * 0.5 * h
    ct = math.sqrt(g)
    cr = (math.sqrt(g + 2.0 * s * gp) - ct) / s * il2
    ct -= 1.0
    e00 = cc * (ct + cr * u0x * u0x)
    e01 = cc * cr * u0x * u0z
    e11 = cc * (ct + cr * u0z * u0z)
    a0 = kk * (g - 1.0) * sx + kq * u0x
    a1 = kk * (g - 1.0) * sz + kq * u0z
    kt = 0.25 * h * h * kk
    tk00 = kt * (g - 1.0 + gq * u0x * u0x)
    tk01 = kt * gq * u0x * u0z
    tk11 = kt * (g - 1.0 + gq * u0z * u0z)
    return (a0 + e00 * vx + e01 * vz, a1 + e01 * vx + e11 * vz, a0, a1, tk00, tk01, tk11,
            tk00 + 0.5 * h * e00, tk01 + 0.5 * h * e01, tk11 + 0.5 * h * e11)


@njit(**INLINE)
def _stop_at(ux, uz, vx, vz, r, lim):
    """A joint at ``|u| = r`` past its limit ``lim`` stopped there: ``u``
    scaled to ``|u| = lim`` and the outward part of ``v`` removed (no bounce:
    the full model's ground rule and bend limit)."""
    ux *= lim / r
    uz *= lim / r
    vr = (vx * ux + vz * uz) / lim
    if vr > 0.0:
        vx -= vr * ux / lim
        vz -= vr * uz / lim
    return ux, uz, vx, vz


BEND_ITERATIONS = 8
"""Most Newton iterations of a stiffened joint's own step (:func:`_bend_correct`)."""


@njit(**JIT)
def _bend_correct(kk, il2, u0x, u0z, vx0, vz0, h, w0, w1, d00, d01, d10, d11, a0, a1, tk00, tk01, tk11,
                  c, isb, s_max):
    """A stiffened joint's rate of change ``w`` over a sub-step with its spring
    force ``k g(s1) u_mid`` (``s1`` the bend at the sub-step's end, ``u_mid =
    (u0 + u1) / 2``) in place of its linearisation about ``u0``
    (:func:`_bend_linearise`: ``A + T w``; zero for a joint that started
    within ``BEND_LINEAR_S``), by Newton iterations on the joint's own 2 x 2
    equation from the linear solve ``w`` (``d`` = ``D~^-1``, row-major), its
    base's acceleration held: the spring's work over the sub-step is then at
    least the rise of its energy (``g`` grows with ``s``), so the stiffening
    adds no energy at any step (the linearisation alone pumped a ringing twig
    into a limit cycle at 1/24 s)."""
    det = 1.0 / (d00 * d11 - d01 * d10)  # D~ from its inverse
    # D~ less the linearised stiffening's tangent: what the rest of the step weighs w with
    m00 = d11 * det - tk00
    m01 = -d01 * det - tk01
    m10 = -d10 * det - tk01
    m11 = d00 * det - tk11
    # the linear solve D~ w_l = rhs: rhs + A = (D~ - T) w_l + T w_l + A
    c0 = m00 * w0 + m01 * w1 + tk00 * w0 + tk01 * w1 + a0
    c1 = m10 * w0 + m11 * w1 + tk01 * w0 + tk11 * w1 + a1
    hq = 0.25 * h * h
    tol = 1e-12 / math.sqrt(il2)
    for _ in range(BEND_ITERATIONS):
        # the residual (D~ - T) w + k (g(s1) - 1) u_mid - (rhs + A) and its Jacobian
        mx = u0x + 0.5 * h * vx0 + hq * w0
        mz = u0z + 0.5 * h * vz0 + hq * w1
        ux = 2.0 * mx - u0x
        uz = 2.0 * mz - u0z
        s1 = (ux * ux + uz * uz) * il2
        gm = 0.0
        gp = 0.0
        if s1 > BEND_LINEAR_S:
            if s1 < s_max:
                gm, gp = bend_stiffening(s1, c, isb)
            else:  # beyond the clamp: the force there, held (the clamp stops the joint)
                gm, _ = bend_stiffening(s_max, c, isb)
            gm -= 1.0
        r0 = m00 * w0 + m01 * w1 + kk * gm * mx - c0
        r1 = m10 * w0 + m11 * w1 + kk * gm * mz - c1
        q = 4.0 * hq * il2 * kk * gp
        j00 = m00 + kk * gm * hq + q * mx * ux
        j01 = m01 + q * mx * uz
        j10 = m10 + q * mz * ux
        j11 = m11 + kk * gm * hq + q * mz * uz
        di = 1.0 / (j00 * j11 - j01 * j10)
        dw0 = (j11 * r0 - j01 * r1) * di
        dw1 = (j00 * r1 - j10 * r0) * di
        w0 -= dw0
        w1 -= dw1
        if hq * (abs(dw0) + abs(dw1)) < tol:
            break
    return w0, w1


class Bodies(NamedTuple):
    """Static inputs of the ``full`` model's sub-steps (``n`` rows; rest pose,
    world axes; ``trees.modes`` builds the same quantities for the
    eigen-solve; few arrays: each costs the call a little)."""

    axes: np.ndarray  # (n, 2, 3) joint axes w_e = (a x e) / L at rest, 1/m
    rvec: np.ndarray  # (n, 3) rest base minus the parent's rest base, m (0 for a root)
    joint: np.ndarray  # (n, 5) k (N/m), structural c (N s/m), 1 / V_r^2 (s^2/m^2), v / 2 of its crown, 1 / L (1/m)
    normal: np.ndarray  # (m, 3) each packed plane's unit normal in the world at rest (weathervaning)
    rtab: np.ndarray  # (n_tree, RT) R of each tree at V = 0, RT_DV, 2 RT_DV, ... m/s (linear between)


class Factors(NamedTuple):
    """The articulated-body factors of ``M + h/2 C + h^2/4 K`` for each
    tree's sub-step (:func:`articulated_factors`)."""

    U: np.ndarray  # (n, 6, 2) articulated inertia times the joint's motion subspace, kg m (per unit rate)
    D: np.ndarray  # (n, 3) joint inertia S^T I^A S + h/2 c + h^2/4 k, symmetric 2x2: d00, d01, d11, kg


@njit(**JIT)
def articulated_factors(parent, bd, inertia, h_branch, fixed_roots, held, U, D):
    """Tips -> trunk once per sub-step length: the articulated inertia ``I^A``
    of each branch with its subtree free on its springs (Featherstone's
    articulated-body algorithm, joint armature ``h/2 c + h^2/4 k`` from the
    implicit midpoint rule), and the factors ``U = I^A S``, ``D = S^T I^A S +
    armature`` that the sub-steps solve with. ``S`` (the joint's motion
    subspace at its base) is ``(w_e, 0)``; shifting an articulated inertia to
    the parent's base is ``X^T I X``, ``X = [[1, 0], [-[r]x, 1]]``. With
    ``fixed_roots`` the branches of ``held`` do not move (a held trunk)."""
    n = parent.shape[0]
    IA = inertia.copy()  # (n, 6, 6) each body's spatial inertia about its base, (w, v) coordinates
    for i in range(n - 1, -1, -1):
        p = parent[i]
        if fixed_roots and held[i]:
            for c in range(6):
                U[i, c, 0] = 0.0
                U[i, c, 1] = 0.0
            D[i, 0] = 1.0
            D[i, 1] = 0.0
            D[i, 2] = 1.0
            continue
        h = h_branch[i]
        arm = 0.5 * h * bd.joint[i, 1] + 0.25 * h * h * bd.joint[i, 0]
        for c in range(6):
            for e in range(2):
                U[i, c, e] = IA[i, c, 0] * bd.axes[i, e, 0] + IA[i, c, 1] * bd.axes[i, e, 1] \
                    + IA[i, c, 2] * bd.axes[i, e, 2]
        d00 = arm
        d01 = 0.0
        d11 = arm
        for c in range(3):
            d00 += bd.axes[i, 0, c] * U[i, c, 0]
            d01 += bd.axes[i, 0, c] * U[i, c, 1]
            d11 += bd.axes[i, 1, c] * U[i, c, 1]
        D[i, 0] = d00
        D[i, 1] = d01
        D[i, 2] = d11
        if p < 0:
            continue
        det = d00 * d11 - d01 * d01
        i00 = d11 / det
        i01 = -d01 / det
        i11 = d00 / det
        Ia = np.empty((6, 6))
        for r in range(6):
            w0 = U[i, r, 0] * i00 + U[i, r, 1] * i01
            w1 = U[i, r, 0] * i01 + U[i, r, 1] * i11
            for c in range(6):
                Ia[r, c] = IA[i, r, c] - (w0 * U[i, c, 0] + w1 * U[i, c, 1])
        X = np.eye(6)
        rx, ry, rz = bd.rvec[i, 0], bd.rvec[i, 1], bd.rvec[i, 2]
        # rows 3:6, cols 0:3 = -[r]x
        X[3, 1] = rz
        X[3, 2] = -ry
        X[4, 0] = -rz
        X[4, 2] = rx
        X[5, 0] = ry
        X[5, 1] = -rx
        IA[p] += X.T @ Ia @ X
    return IA


@njit(**PARALLEL)
def full_frame(br, pl, prm, wind, plan, bd, fac, t0, sample0, st, scr, fail):
    """One frame of the ``full`` model, tree by tree (``prange``; see
    :func:`full_tree`), as :func:`aero_frame` for the paper's."""
    for t in prange(br.tree_start.shape[0] - 1):
        full_tree(br, pl, prm, wind, plan, bd, fac, t0, sample0, st, scr, fail, t)


@njit(**JIT)
def full_tree(br, pl, prm, wind, plan, bd, fac, t0, sample0, st, scr, fail, t):
    """:func:`full_frame` for tree ``t`` alone, on the calling thread.

    Whole-tree dynamics, linearised about the rest pose: ``M u'' + C u' + K u
    = Q`` with ``M`` the joint-space inertia of the tree of branches
    (``trees.modes``), ``Q`` the generalised forces of the loads in the
    present pose (each branch's load and its moment about the base carried
    tips -> trunk: recursive Newton-Euler) and the implicit midpoint rule,
    ``(M + h/2 C + h^2/4 K - h/2 J) w = Q - C v0 - K (u0 + h/2 v0)``,
    ``v1 = v0 + h w``, ``u1 = u0 + h (v0 + v1) / 2``, solved in O(n) by the
    articulated-body algorithm with the factors of :func:`articulated_factors`:
    tips -> trunk, each branch passes its parent the bias of its subtree
    (``p^a = p^A + U D~^-1 (b - S^T p^A)``); trunk -> tips, each branch's rate
    of change ``w = D~^-1 (b - S^T p^A - U^T a_base)`` follows from its base's
    acceleration (the moving-base load). ``J`` is the branch's own
    aerodynamic damping (as :func:`_advance`'s), taken implicitly on its own
    joint (``D~ = D - h/2 J``); the relative wind is the air velocity less
    the plane's world velocity, ancestors' motion included. A plane's forces
    take its rest orientation in the world (weathervaning: bending does not
    turn it face-on) and the crown's reconfiguration ``R(V)``: area ``S R``,
    ``sin(alpha) R`` (docs/physics.md, section 3)."""
    s = br.tree_start[t]
    e = br.tree_start[t + 1]
    n_sub = plan.n_sub[t]
    h = plan.h[t]
    # the tree's work arrays, one row of 40 per branch (locality), each written before it is read
    wk = np.empty((e - s, 40))
    # wk[:, 0:6] carried: load (N) and its moment about the present base (N m)
    # wk[:, 6:11] aux: own aerodynamic J, row-major 2x2, N s/m; own planes' drag / speed, N s/m
    #   (wk[:, 10], once read tips -> trunk: with the stiffening, 1 for a joint bent past BEND_LINEAR_S)
    # wk[:, 11:16] the planes' drag damping of each strict subtree (isotropic kappa = drag /
    #   speed at each tip): sum kappa, sum kappa x, sum kappa |x|^2, x from the tree's root base
    # wk[:, 16:22] pa: articulated bias of the subtree, at the rest base
    # wk[:, 22:24] bb: b - S^T p^A (tips -> trunk, for the next step trunk -> tips)
    # wk[:, 24:28] dinv: D~^-1, row-major (as bb)
    # wk[:, 22:28] acc: spatial acceleration of the sub-step (rest axes), at the rest base, in the
    #   step trunk -> tips once the branch's own bb and dinv are read (fewer columns: fewer cache lines)
    # wk[:, 28:34] vel: world angular velocity and base velocity, present pose
    # wk[:, 34:40] the present joint axes (a x e_x) / L, (a x e_z) / L, 1/m
    if wind.model == 1:
        if sample0:
            _sample_tips_atmos(wind, t0, st.tip, s, e, scr.wind0)
        _sample_tips_atmos(wind, t0 + n_sub * h, st.tip, s, e, scr.wind1)
    else:
        if sample0:
            _sample_tips(wind, t0, wind.mean0, st.tip, s, e, scr.wind0)
        _sample_tips(wind, t0 + n_sub * h, wind.mean1, st.tip, s, e, scr.wind1)
    n_pass = n_sub + 1
    tm = prm.cd.shape[0] - 1  # the coefficient tables' last index (cd and cl_cos: the same size)
    k = 0
    while k < n_pass:
        frac = (k + 0.5) / n_sub
        bad = False
        for i in range(s, e):
            p = br.parent[i]
            li = i - s
            lp = p - s
            held = prm.fixed_roots and br.held[i]
            if k > 0:
                if held:
                    for c in range(6):
                        wk[li, 22 + c] = 0.0
                else:
                    # -- the base's acceleration (the parent's, moved to this base)
                    if p >= 0:
                        a0 = wk[lp, 22]
                        a1 = wk[lp, 23]
                        a2 = wk[lp, 24]
                        rx = bd.rvec[i, 0]
                        ry = bd.rvec[i, 1]
                        rz = bd.rvec[i, 2]
                        a3 = wk[lp, 25] + a1 * rz - a2 * ry
                        a4 = wk[lp, 26] + a2 * rx - a0 * rz
                        a5 = wk[lp, 27] + a0 * ry - a1 * rx
                    else:
                        a0 = a1 = a2 = a3 = a4 = a5 = 0.0
                    t0_ = wk[li, 22] - (fac.U[i, 0, 0] * a0 + fac.U[i, 1, 0] * a1 + fac.U[i, 2, 0] * a2
                                       + fac.U[i, 3, 0] * a3 + fac.U[i, 4, 0] * a4 + fac.U[i, 5, 0] * a5)
                    t1_ = wk[li, 23] - (fac.U[i, 0, 1] * a0 + fac.U[i, 1, 1] * a1 + fac.U[i, 2, 1] * a2
                                       + fac.U[i, 3, 1] * a3 + fac.U[i, 4, 1] * a4 + fac.U[i, 5, 1] * a5)
                    w0 = wk[li, 24] * t0_ + wk[li, 25] * t1_
                    w1 = wk[li, 26] * t0_ + wk[li, 27] * t1_
                    # -- implicit midpoint: v1 = v0 + h w, u1 = u0 + h (v0 + v1) / 2
                    vx0 = st.v[i, 0]
                    vz0 = st.v[i, 1]
                    vx = vx0 + h * w0
                    vz = vz0 + h * w1
                    ux = st.u[i, 0] + 0.5 * h * (vx0 + vx)
                    uz = st.u[i, 1] + 0.5 * h * (vz0 + vz)
                    if prm.bend_c > 0.0:
                        # the stiffened joint's own step (:func:`_bend_correct`), for a joint
                        # past BEND_LINEAR_S at either end of the sub-step (calls: rare)
                        il2 = bd.joint[i, 4] * bd.joint[i, 4]
                        e0 = wk[li, 10] > 0.5  # bent past BEND_LINEAR_S at the start (tips -> trunk)
                        if e0 or (ux * ux + uz * uz) * il2 > BEND_LINEAR_S:
                            u0x = st.u[i, 0]
                            u0z = st.u[i, 1]
                            kk = bd.joint[i, 0]
                            a0_ = a1_ = k00 = k01 = k11 = 0.0
                            if e0:  # its linearisation in D~ and b (as the tips -> trunk pass made it)
                                _, _, a0_, a1_, k00, k01, k11, _, _, _ = _bend_linearise(
                                    kk, bd.joint[i, 1], il2, u0x, u0z, vx0, vz0, h, prm.bend_c, prm.bend_isb,
                                    prm.bend_s_max)
                            w0, w1 = _bend_correct(kk, il2, u0x, u0z, vx0, vz0, h, w0, w1,
                                                   wk[li, 24], wk[li, 25], wk[li, 26], wk[li, 27],
                                                   a0_, a1_, k00, k01, k11, prm.bend_c, prm.bend_isb, prm.bend_s_max)
                            vx = vx0 + h * w0
                            vz = vz0 + h * w1
                            ux = u0x + 0.5 * h * (vx0 + vx)
                            uz = u0z + 0.5 * h * (vz0 + vz)
                            r2 = (ux * ux + uz * uz) * il2
                            if r2 > prm.bend_s_max:
                                # the bend limit: a joint that the sub-step took past (just
                                # under) its pole stops there, its outward rate removed (as the
                                # ground rule stops a trunk); its acceleration is what the stop
                                # left of it
                                ux, uz, vx, vz = _stop_at(ux, uz, vx, vz, math.sqrt(r2 / il2),
                                                          math.sqrt(prm.bend_s_max / il2))
                                w0 = (vx - vx0) / h
                                w1 = (vz - vz0) / h
                    wk[li, 22] = a0 + bd.axes[i, 0, 0] * w0 + bd.axes[i, 1, 0] * w1
                    wk[li, 23] = a1 + bd.axes[i, 0, 1] * w0 + bd.axes[i, 1, 1] * w1
                    wk[li, 24] = a2 + bd.axes[i, 0, 2] * w0 + bd.axes[i, 1, 2] * w1
                    wk[li, 25] = a3
                    wk[li, 26] = a4
                    wk[li, 27] = a5
                    if p < 0:
                        # the ground rule, as in the paper model; the root's
                        # acceleration is then what its stop left of it, so that
                        # its subtree feels the base motion that took place
                        r = math.sqrt(ux * ux + uz * uz)
                        lim = br.swing_limit[i]
                        if r > lim:
                            ux, uz, vx, vz = _stop_at(ux, uz, vx, vz, r, lim)
                            w0 = (vx - vx0) / h
                            w1 = (vz - vz0) / h
                            wk[li, 22] = bd.axes[i, 0, 0] * w0 + bd.axes[i, 1, 0] * w1
                            wk[li, 23] = bd.axes[i, 0, 1] * w0 + bd.axes[i, 1, 1] * w1
                            wk[li, 24] = bd.axes[i, 0, 2] * w0 + bd.axes[i, 1, 2] * w1
                    if not (abs(ux) + abs(uz) < U_LIMIT and abs(vx) + abs(vz) < 1e30):
                        bad = True
                    st.u[i, 0] = ux
                    st.u[i, 1] = uz
                    st.v[i, 0] = vx
                    st.v[i, 1] = vz
                if p < 0:
                    pre = _pre_root(br, st, i)
                else:
                    pre = _pre_child(br, st, p, i)
                _swing_pose(br, st, i, pre)
            if k < n_sub:
                e0x = st.ex[i, 0]
                e0y = st.ex[i, 1]
                e0z = st.ex[i, 2]
                e1x = st.ez[i, 0]
                e1y = st.ez[i, 1]
                e1z = st.ez[i, 2]
                ax = st.rot[i, 0, 1]
                ay = st.rot[i, 1, 1]
                az = st.rot[i, 2, 1]
                # -- world velocity: the parent's angular velocity and base velocity moved here
                if p >= 0:
                    ox = wk[lp, 28]
                    oy = wk[lp, 29]
                    oz = wk[lp, 30]
                    dx_ = st.pos[i, 0] - st.pos[p, 0]
                    dy_ = st.pos[i, 1] - st.pos[p, 1]
                    dz_ = st.pos[i, 2] - st.pos[p, 2]
                    bvx = wk[lp, 31] + oy * dz_ - oz * dy_
                    bvy = wk[lp, 32] + oz * dx_ - ox * dz_
                    bvz = wk[lp, 33] + ox * dy_ - oy * dx_
                else:
                    ox = oy = oz = bvx = bvy = bvz = 0.0
                # the ancestors' part of the tip's velocity
                tx_ = st.tip[i, 0] - st.pos[i, 0]
                ty_ = st.tip[i, 1] - st.pos[i, 1]
                tz_ = st.tip[i, 2] - st.pos[i, 2]
                avx = bvx + oy * tz_ - oz * ty_
                avy = bvy + oz * tx_ - ox * tz_
                avz = bvz + ox * ty_ - oy * tx_
                vx = st.v[i, 0]
                vz = st.v[i, 1]
                if held:
                    vx = 0.0
                    vz = 0.0
                il = bd.joint[i, 4]
                # own joint: the present axes (a x e) / L, angular velocity (a x e) v / L
                w0x = (ay * e0z - az * e0y) * il
                w0y = (az * e0x - ax * e0z) * il
                w0z = (ax * e0y - ay * e0x) * il
                w1x = (ay * e1z - az * e1y) * il
                w1y = (az * e1x - ax * e1z) * il
                w1z = (ax * e1y - ay * e1x) * il
                wk[li, 34] = w0x
                wk[li, 35] = w0y
                wk[li, 36] = w0z
                wk[li, 37] = w1x
                wk[li, 38] = w1y
                wk[li, 39] = w1z
                wk[li, 28] = ox + w0x * vx + w1x * vz
                wk[li, 29] = oy + w0y * vx + w1y * vz
                wk[li, 30] = oz + w0z * vx + w1z * vz
                wk[li, 31] = bvx
                wk[li, 32] = bvy
                wk[li, 33] = bvz
                # the paper's forces, in the air velocity relative to the world velocity
                wx = scr.wind0[i, 0] + frac * (scr.wind1[i, 0] - scr.wind0[i, 0])
                wy = scr.wind0[i, 1] + frac * (scr.wind1[i, 1] - scr.wind0[i, 1])
                wz = scr.wind0[i, 2] + frac * (scr.wind1[i, 2] - scr.wind0[i, 2])
                rx = wx - avx - (e0x * vx + e1x * vz)
                ry = wy - avy - (e0y * vx + e1y * vz)
                rz = wz - avz - (e0z * vx + e1z * vz)
                da = rx * ax + ry * ay + rz * az
                px = rx - da * ax
                py = ry - da * ay
                pz = rz - da * az
                pn = math.sqrt(px * px + py * py + pz * pz)
                cw = br.wood_coef[i]
                dx = cw * pn * px
                dy = cw * pn * py
                dz = cw * pn * pz
                lx = st.force_ext[i, 0]
                ly = st.force_ext[i, 1]
                lz = st.force_ext[i, 2]
                ga0 = e0x * ax + e0y * ay + e0z * az
                ga1 = e1x * ax + e1y * ay + e1z * az
                hw = 0.5 * cw * pn
                j00 = -hw * (1.0 - ga0 * ga0)
                j01 = hw * ga0 * ga1
                j11 = -hw * (1.0 - ga1 * ga1)
                j10 = j01
                j_lo = br.plane_start[i]
                j_hi = br.plane_start[i + 1]
                sp2 = rx * rx + ry * ry + rz * rz if j_hi > j_lo else 0.0
                if sp2 > 1e-18:
                    # reconfiguration (docs/physics.md, the full model): the cluster's
                    # area and its angle to the flow both fall by R = (1 + V^2 / V_r^2)^(v / 2)
                    # (from V^2: a chain beside the square root's)
                    speed = math.sqrt(sp2)
                    xr = speed * (1.0 / RT_DV)
                    if xr < RT - 1:
                        jr = int(xr)
                        wr = xr - jr
                        rc = bd.rtab[t, jr] * (1.0 - wr) + bd.rtab[t, jr + 1] * wr
                    else:
                        rc = math.exp(bd.joint[i, 3] * math.log(1.0 + sp2 * bd.joint[i, 2]))
                    inv = 1.0 / speed
                    hx = rx * inv
                    hy = ry * inv
                    hz = rz * inv
                    q0 = 0.5 * prm.rho * sp2 * rc  # Eq. 11, on the area S R
                    drag = 0.0
                    fx = 0.0
                    fy = 0.0
                    fz = 0.0
                    for j in range(j_lo, j_hi):
                        # weathervaning: the plane keeps its rest orientation in the world
                        # (it does not turn face-on as the branch bends) ...
                        nx = bd.normal[j, 0]
                        ny = bd.normal[j, 1]
                        nz = bd.normal[j, 2]
                        sr = min(max(nx * hx + ny * hy + nz * hz, -1.0), 1.0)
                        # ... and turns toward edge-on as it folds: sin(alpha) R
                        sa = sr * rc
                        q = q0 * pl.area[j]
                        # _lookup of both tables (the same size) at one index
                        xt = min(max((sa + 1.0) * 0.5 * tm, 0.0), tm - 1e-9)
                        jt = int(xt)
                        wt = xt - jt
                        drag += q * (prm.cd[jt] * (1.0 - wt) + prm.cd[jt + 1] * wt)
                        if prm.lift:
                            # along the rest plane's lift direction N - s W_hat
                            g = q * (prm.cl_cos[jt] * (1.0 - wt) + prm.cl_cos[jt + 1] * wt)
                            fx += g * (nx - sr * hx)
                            fy += g * (ny - sr * hy)
                            fz += g * (nz - sr * hz)
                    lx += drag * hx + fx
                    ly += drag * hy + fy
                    lz += drag * hz + fz
                    kd = drag * inv
                    gr0 = e0x * rx + e0y * ry + e0z * rz
                    gr1 = e1x * rx + e1y * ry + e1z * rz
                    gf0 = e0x * fx + e0y * fy + e0z * fz
                    gf1 = e1x * fx + e1y * fy + e1z * fz
                    al = (gf0 * gr1 - gr0 * gf1) * inv * inv
                    j00 -= kd
                    j11 -= kd
                    j01 -= al
                    j10 += al
                    wk[li, 10] = kd
                else:
                    wk[li, 10] = 0.0
                # tip loads at the tip, the wood at mid-length: force and moment about the base
                wk[li, 0] = lx + dx
                wk[li, 1] = ly + dy
                wk[li, 2] = lz + dz
                gx = lx + 0.5 * dx
                gy = ly + 0.5 * dy
                gz = lz + 0.5 * dz
                wk[li, 3] = ty_ * gz - tz_ * gy
                wk[li, 4] = tz_ * gx - tx_ * gz
                wk[li, 5] = tx_ * gy - ty_ * gx
                wk[li, 6] = j00
                wk[li, 7] = j01
                wk[li, 8] = j10
                wk[li, 9] = j11
                for c in range(6):
                    wk[li, 16 + c] = 0.0
                for c in range(5):
                    wk[li, 11 + c] = 0.0
                if k == n_sub - 1:
                    st.wind_at[i, 0] = wx
                    st.wind_at[i, 1] = wy
                    st.wind_at[i, 2] = wz
                    st.wood[i, 0] = dx
                    st.wood[i, 1] = dy
                    st.wood[i, 2] = dz
                    st.load[i, 0] = lx + dx
                    st.load[i, 1] = ly + dy
                    st.load[i, 2] = lz + dz
        if bad:
            fail[t] = t0 + k * h
            n_pass = 0
        elif k < n_sub:
            o0 = st.pos[s, 0]  # the root's base: the origin of the damping's moments
            o1 = st.pos[s, 1]
            o2 = st.pos[s, 2]
            for i in range(e - 1, s - 1, -1):  # tips -> trunk: loads, moments and the articulated bias
                p = br.parent[i]
                li = i - s
                fx = wk[li, 0]
                fy = wk[li, 1]
                fz = wk[li, 2]
                if p >= 0:
                    lp = p - s
                    dx_ = st.pos[i, 0] - st.pos[p, 0]
                    dy_ = st.pos[i, 1] - st.pos[p, 1]
                    dz_ = st.pos[i, 2] - st.pos[p, 2]
                    wk[lp, 0] += fx
                    wk[lp, 1] += fy
                    wk[lp, 2] += fz
                    wk[lp, 3] += wk[li, 3] + dy_ * fz - dz_ * fy
                    wk[lp, 4] += wk[li, 4] + dz_ * fx - dx_ * fz
                    wk[lp, 5] += wk[li, 5] + dx_ * fy - dy_ * fx
                if p >= 0:
                    # this branch's planes and its subtree's, for the parent
                    kd = wk[li, 10]
                    x0 = st.tip[i, 0] - o0
                    x1 = st.tip[i, 1] - o1
                    x2 = st.tip[i, 2] - o2
                    lp = p - s
                    wk[lp, 11] += wk[li, 11] + kd
                    wk[lp, 12] += wk[li, 12] + kd * x0
                    wk[lp, 13] += wk[li, 13] + kd * x1
                    wk[lp, 14] += wk[li, 14] + kd * x2
                    wk[lp, 15] += wk[li, 15] + kd * (x0 * x0 + x1 * x1 + x2 * x2)
                if prm.fixed_roots and br.held[i]:
                    continue
                # generalised force of the carried moment on the joint axes (a x e) / L, present pose
                mx = wk[li, 3]
                my = wk[li, 4]
                mz = wk[li, 5]
                w0x = wk[li, 34]
                w0y = wk[li, 35]
                w0z = wk[li, 36]
                w1x = wk[li, 37]
                w1y = wk[li, 38]
                w1z = wk[li, 39]
                q0 = w0x * mx + w0y * my + w0z * mz
                q1 = w1x * mx + w1y * my + w1z * mz
                kk = bd.joint[i, 0]
                cc = bd.joint[i, 1]
                vx = st.v[i, 0]
                vz = st.v[i, 1]
                b0 = q0 - cc * vx - kk * (st.u[i, 0] + 0.5 * h * vx)
                b1 = q1 - cc * vz - kk * (st.u[i, 1] + 0.5 * h * vz)
                t00 = 0.0
                t01 = 0.0
                t11 = 0.0
                bent = False
                if prm.bend_c > 0.0:
                    # the stiffening, on a joint bent past BEND_LINEAR_S (else the linear
                    # spring, as above): :func:`_bend_linearise`, a call (rare: kept out of
                    # this loop's registers)
                    il2 = bd.joint[i, 4] * bd.joint[i, 4]
                    u0x = st.u[i, 0]
                    u0z = st.u[i, 1]
                    bent = (u0x * u0x + u0z * u0z) * il2 > BEND_LINEAR_S
                    # for the step trunk -> tips: wk[:, 10] (the planes' drag / speed, read
                    # above) is free until the forces of the next sub-step
                    wk[li, 10] = 1.0 if bent else 0.0
                    if bent:
                        db0, db1, _, _, _, _, _, t00, t01, t11 = \
                            _bend_linearise(kk, cc, il2, u0x, u0z, vx, vz, h, prm.bend_c, prm.bend_isb,
                                            prm.bend_s_max)
                        b0 -= db0
                        b1 -= db1
                b0 -= bd.axes[i, 0, 0] * wk[li, 16] + bd.axes[i, 0, 1] * wk[li, 17] + bd.axes[i, 0, 2] * wk[li, 18]
                b1 -= bd.axes[i, 1, 0] * wk[li, 16] + bd.axes[i, 1, 1] * wk[li, 17] + bd.axes[i, 1, 2] * wk[li, 18]
                wk[li, 22] = b0
                wk[li, 23] = b1
                hh = 0.5 * h
                # the drag damping of the planes this branch carries beyond its own, on
                # its own joint, implicit too: exactly w^T (tr(P) 1 - P) w, P their second
                # moment about this base (the ancestors' velocity in their relative wind);
                # taken as its bound tr(P) w^T w (>= it: the forces themselves use the
                # true relative wind, the implicit part only stabilises; the difference
                # acts as an inertia h/2 (tr(P) w^T w - C), and moved the first mode's
                # damping by 0.4 %)
                # (no branch: a subtree without planes has all its sums 0, so tr = 0)
                bx = st.pos[i, 0] - o0
                by = st.pos[i, 1] - o1
                bz = st.pos[i, 2] - o2
                tr = wk[li, 15] - 2.0 * (wk[li, 12] * bx + wk[li, 13] * by + wk[li, 14] * bz) \
                    + wk[li, 11] * (bx * bx + by * by + bz * bz)
                c00 = tr * (w0x * w0x + w0y * w0y + w0z * w0z)
                c01 = tr * (w0x * w1x + w0y * w1y + w0z * w1z)
                c11 = tr * (w1x * w1x + w1y * w1y + w1z * w1z)
                m00 = fac.D[i, 0] - hh * wk[li, 6] + hh * c00
                m01 = fac.D[i, 1] - hh * wk[li, 7] + hh * c01
                m10 = fac.D[i, 1] - hh * wk[li, 8] + hh * c01
                m11 = fac.D[i, 2] - hh * wk[li, 9] + hh * c11
                if bent:  # the stiffening's part of D~ (_bend_linearise)
                    m00 += t00
                    m01 += t01
                    m10 += t01
                    m11 += t11
                inv = 1.0 / (m00 * m11 - m01 * m10)
                wk[li, 24] = m11 * inv
                wk[li, 25] = -m01 * inv
                wk[li, 26] = -m10 * inv
                wk[li, 27] = m00 * inv
                if p >= 0:
                    g0 = wk[li, 24] * b0 + wk[li, 25] * b1
                    g1 = wk[li, 26] * b0 + wk[li, 27] * b1
                    lp = p - s
                    f0 = wk[li, 16] + fac.U[i, 0, 0] * g0 + fac.U[i, 0, 1] * g1
                    f1 = wk[li, 17] + fac.U[i, 1, 0] * g0 + fac.U[i, 1, 1] * g1
                    f2 = wk[li, 18] + fac.U[i, 2, 0] * g0 + fac.U[i, 2, 1] * g1
                    f3 = wk[li, 19] + fac.U[i, 3, 0] * g0 + fac.U[i, 3, 1] * g1
                    f4 = wk[li, 20] + fac.U[i, 4, 0] * g0 + fac.U[i, 4, 1] * g1
                    f5 = wk[li, 21] + fac.U[i, 5, 0] * g0 + fac.U[i, 5, 1] * g1
                    rx = bd.rvec[i, 0]
                    ry = bd.rvec[i, 1]
                    rz = bd.rvec[i, 2]
                    wk[lp, 16] += f0 + ry * f5 - rz * f4
                    wk[lp, 17] += f1 + rz * f3 - rx * f5
                    wk[lp, 18] += f2 + rx * f4 - ry * f3
                    wk[lp, 19] += f3
                    wk[lp, 20] += f4
                    wk[lp, 21] += f5
        k += 1


# ---------------------------------------------------------------------------
# the spring method (the baseline)
# ---------------------------------------------------------------------------


@njit(**PARALLEL)
def spring_frame(br, pl, prm, wind, t, noise_load, carried, st):
    """One quasi-static pose of the baseline (docs/physics.md §4), tree by tree.

    Load: horizontal drag only, the same magnitude law as the aero method's
    drag, on the planes and the bare wood, with the directional wind
    ``wind.mean1`` at time ``t``; ``st.load`` gets the external loads,
    ``carried`` the loads carried tip -> trunk (Eq. 19). Pose: Eqs. 3 and 6
    with the accumulation of Fig. 5, ``D = P / k`` in the pre-swing bending
    axes, ``P`` = carried load - half the branch's own wood drag + its noise
    load ``noise_load``."""
    for t_ in prange(br.tree_start.shape[0] - 1):
        _spring_tree(br, pl, prm, wind, t, noise_load, carried, st, t_)


@njit(**JIT)
def _spring_tree(br, pl, prm, wind, t, noise_load, carried, st, t_):
    """:func:`spring_frame` for tree ``t_``."""
    s = br.tree_start[t_]
    e = br.tree_start[t_ + 1]
    for i in range(s, e):
        if wind.model == 1:
            wx, wy, wz = sample_atmos(wind.box, wind.offsets, wind.gust, wind.atm, t,
                                      st.tip[i, 0], st.tip[i, 1], st.tip[i, 2])
        else:
            wx, wy, wz = sample_wind(wind.tex, wind.mean1, wind.shift, wind.texel, t,
                                     st.tip[i, 0], st.tip[i, 1], st.tip[i, 2])
        st.wind_at[i, 0] = wx
        st.wind_at[i, 1] = wy
        st.wind_at[i, 2] = wz
        ax = st.rot[i, 0, 1]
        az = st.rot[i, 2, 1]
        # horizontal wind across the branch
        d = wx * ax + wz * az
        px = wx - d * ax
        pz = wz - d * az
        c = br.wood_coef[i] * math.sqrt(px * px + pz * pz)
        st.wood[i, 0] = c * px
        st.wood[i, 1] = 0.0
        st.wood[i, 2] = c * pz
        lx = st.wood[i, 0] + st.force_ext[i, 0]
        lz = st.wood[i, 2] + st.force_ext[i, 2]
        # planes: horizontal wind only, |W_h| W_h, angle of attack against W_h
        speed = math.sqrt(wx * wx + wz * wz)
        if speed > 1e-9:
            qs = 0.5 * prm.rho * speed
            if speed > prm.reconfig_speed:
                qs *= (speed / prm.reconfig_speed) ** prm.vogel
            for j in range(br.plane_start[i], br.plane_start[i + 1]):
                nx = (st.rot[i, 0, 0] * pl.normal[j, 0] + st.rot[i, 0, 1] * pl.normal[j, 1]
                      + st.rot[i, 0, 2] * pl.normal[j, 2])
                nz = (st.rot[i, 2, 0] * pl.normal[j, 0] + st.rot[i, 2, 1] * pl.normal[j, 1]
                      + st.rot[i, 2, 2] * pl.normal[j, 2])
                sa = min(max((nx * wx + nz * wz) / speed, -1.0), 1.0)
                q = qs * pl.area[j] * _lookup(prm.cd, sa)
                lx += q * wx
                lz += q * wz
        st.load[i, 0] = lx
        st.load[i, 1] = st.force_ext[i, 1]
        st.load[i, 2] = lz
        carried[i, 0] = lx
        carried[i, 1] = st.force_ext[i, 1]
        carried[i, 2] = lz
    _propagate(br.parent, carried, s, e)
    for i in range(s, e):
        p = br.parent[i]
        if p < 0:
            pre = _pre_root(br, st, i)
        else:
            pre = _pre_child(br, st, p, i)
        if prm.fixed_roots and br.held[i]:
            st.u[i, 0] = 0.0
            st.u[i, 1] = 0.0
        else:
            bx = carried[i, 0] - 0.5 * st.wood[i, 0] + noise_load[i, 0]
            by = carried[i, 1] - 0.5 * st.wood[i, 1] + noise_load[i, 1]
            bz = carried[i, 2] - 0.5 * st.wood[i, 2] + noise_load[i, 2]
            inv_k = 1.0 / br.stiffness[i]
            st.u[i, 0] = (bx * pre[0] + by * pre[3] + bz * pre[6]) * inv_k  # on the pre-swing x axis
            st.u[i, 1] = (bx * pre[2] + by * pre[5] + bz * pre[8]) * inv_k  # and z axis
        _swing_pose(br, st, i, pre)
