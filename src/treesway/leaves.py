"""Leaf motion by 1/f^beta noise (paper §2.2, Eqs. 7-10).

Each leaf has a local frame at its petiole base: Y normal to the blade, X in
the blade plane, Z along the petiole. Three rotations, each driven by the
leaf's own noise ``N(t)`` in [-1, 1]:

- Eq. 7, horizontal swing ``theta_X = N_X(t) W_X`` about the blade normal (Y);
- Eq. 7, vertical flap ``theta_Y = N_Y(t) W_Y`` about the blade's X axis
  (``W_Y > W_X``: leaves move more vertically when wind strikes their face);
- Eqs. 8-10, petiole twist ``theta_R = N_R(t) W_R + a theta_X`` about Z (the
  spiral term couples twist to the swing).

A leaf's world transform is its terminal branch's animated transform, times
its rest placement, times ``R_Y(theta_X) R_X(theta_Y) R_Z(theta_R)``.

The amplitudes scale with the local wind: ``min(V / reference_speed,
max_gain)`` with ``V`` the wind speed at the branch tip, so a calm leaves the
leaves still and a storm shakes them harder.

Beyond the paper, a blade also turns away from the wind it faces (its mean
reorientation, :attr:`LeafParams.tilt_deg`): ``theta_Y`` gains
``-T s |s| / (1 + s^2)``, ``s = (w . n) / tilt_speed`` the wind across the
blade (``n`` its rest normal, ``w`` the wind at its branch) in units of the
tilt speed, so the turn grows as the wind's pressure for a light wind and
saturates at ``T`` in a strong one (broad leaves reorient by tens of degrees
in moderate winds before they roll up: Vogel 1989; Tadrist, Saudreau & de
Langre 2014). Off by default: ``T = 0`` is the paper's leaves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from llvmlite import ir
from numba import njit, prange, types
from numba.core import cgutils
from numba.extending import intrinsic
from numpy.typing import NDArray

from . import seeds, validate
from .model import TreeModel
from .noise import NoiseBank
from .threads import tree_threads

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]

LEAVES_PER_THREAD = 50_000
"""Leaf transforms use one thread per this many leaves, up to all threads."""

LEAF_NOISE_TABLES = 8
"""Noise tables all leaves share. Each leaf channel reads its own table at its
own random offset into 4096 samples (410 s at the default rate), so two
leaves follow the same signal within 0.3 s of each other with probability
about 1/8 x 7/4096 = 2e-4: as good as independent. 8 float32 tables (128 kB)
stay in a core's L2 beside the leaf rows streaming through it; 32 (512 kB)
made the table reads a third of each leaf's time (1.6 M leaves: 18.4 ms a
frame on 2 threads against 15.5 ms with 8), 256 (4 MB) half."""


@dataclass(frozen=True)
class LeafParams:
    """Leaf flutter parameters (angles in degrees).

    Attributes:
        horizontal_deg: ``W_X``, largest horizontal swing. Default 8.
        vertical_deg: ``W_Y``, largest vertical flap. Default 20.
        petiole_deg: ``W_R``, largest petiole twist from noise. Default 12.
        spiral: ``a`` in Eq. 9, twist per unit swing. Default 0.8.
        beta: spectral exponent of the leaf noise. Default 2.
        rate_hz: samples per second of the noise tables: higher is faster
            flutter. Default 10.
        reference_speed: wind speed at which the amplitudes are as given, m/s.
            Default 3.8 (the paper's wind).
        max_gain: cap of the wind scaling. Default 2.5.
        tilt_deg: ``T``, the largest turn of a blade away from the wind that
            faces it (about its flap axis, added to ``theta_Y``), degrees,
            0-90. Default 0: the paper's leaves, pure noise.
        tilt_speed: the wind speed across the blade at which it has turned by
            half of ``T``, m/s (> 0). Default 3.
    """

    horizontal_deg: float = 8.0
    vertical_deg: float = 20.0
    petiole_deg: float = 12.0
    spiral: float = 0.8
    beta: float = 2.0
    rate_hz: float = 10.0
    reference_speed: float = 3.8
    max_gain: float = 2.5
    tilt_deg: float = 0.0
    tilt_speed: float = 3.0

    def validated(self) -> LeafParams:
        for nm in ("horizontal_deg", "vertical_deg", "petiole_deg"):
            validate.number(nm, getattr(self, nm), min=0.0, max=90.0, unit="degrees")
        validate.number("spiral", self.spiral, min=-10.0, max=10.0)
        validate.number("beta", self.beta, min=0.0, max=6.0)
        validate.positive("rate_hz", self.rate_hz, "Hz")
        validate.positive("reference_speed", self.reference_speed, "m/s")
        validate.non_negative("max_gain", self.max_gain)
        validate.number("tilt_deg", self.tilt_deg, min=0.0, max=90.0, unit="degrees")
        validate.positive("tilt_speed", self.tilt_speed, "m/s")
        return self


class LeafMotion:
    """Per-leaf noise, built once; :meth:`matrices` gives the transforms."""

    def __init__(self, model: TreeModel, params: LeafParams | None = None, seed: int = 0):
        self.model = model
        self.params = (params or LeafParams()).validated()
        self.tilt = math.radians(self.params.tilt_deg)
        """``T`` in radians (0: no turn, the paper's leaves)."""
        rng = seeds.rng(seed, "leaves")
        self.noise = NoiseBank(model.n_leaf, 3, self.params.beta, self.params.rate_hz, rng,
                               n_tables=LEAF_NOISE_TABLES, length=4096)
        p = self.params
        self.amplitude = np.radians([p.horizontal_deg, p.vertical_deg, p.petiole_deg])
        self._angles: F64 | None = None  # angles()' own buffer, made at its first use
        self._layout: tuple | None = None  # the kernels' per-leaf rows, made at the first use (_rows)
        self._tables32 = np.ascontiguousarray(self.noise.tables, np.float32)
        self._shifted = np.empty(self._tables32.shape[0] * (self._tables32.shape[1] + 2), np.float32)
        self._gain = np.ones(model.n_branch)
        self._across = np.zeros((model.n_branch, 3))  # each branch's wind in its frame / tilt_speed
        self._leaf_branch = np.ascontiguousarray(model.leaf_branch, np.int64)
        self._counter = np.zeros(1, np.int64)

    def refresh_layout(self) -> None:
        """Rebuild the kernels' per-leaf rows from ``self.noise`` (at their
        next use); call it after changing the bank's ``index`` or ``offset``
        (the distributed bake gives a worker's leaves the full scene's rows)."""
        self._layout = None

    def _rows(self) -> tuple:
        """``(sample, rest, run_start, run_branch, block_run)`` of
        :func:`_leaf_layout`, made at the first leaf transform or angle asked
        for (about 80 bytes a leaf that a run without leaves, ``simulate``,
        never holds)."""
        if self._layout is None:
            self._layout = _leaf_layout(self.model, self.noise)
        return self._layout

    def angles(self, t: float, wind_at: F64 | None = None, out: NDArray | None = None,
               rot: F64 | None = None) -> NDArray:
        """(n_leaf, 3) ``(theta_X, theta_Y, theta_R)`` in radians at time ``t``:
        ``gain amplitude N(t)``, plus the spiral term on ``theta_R`` and the
        blade's turn from the wind on ``theta_Y`` (:attr:`tilt`), the gain
        ``min(|wind_at[branch]| / reference_speed, max_gain)`` (1 without
        ``wind_at``). The same numbers :meth:`matrices` turns the leaves by
        (the same float32 tables, the same arithmetic), on all cores. Into
        ``out`` (float32 or float64, C-contiguous) when given, else into a
        float64 buffer this object reuses (copy it to keep it). ``rot``, the
        branches' rotations (n_branch, 3, 3), is needed with ``wind_at`` when
        the leaves turn from the wind (``tilt > 0``): the wind across a blade
        is in its branch's frame."""
        m = self.model
        if out is None:
            if self._angles is None:
                self._angles = np.zeros((m.n_leaf, 3))
            out = self._angles
        if out.shape != (m.n_leaf, 3) or out.dtype not in (np.float32, np.float64) or not out.flags.c_contiguous:
            raise ValueError(f"out: got {out.dtype} {out.shape}, expected C-contiguous float32 or float64 "
                             f"({m.n_leaf}, 3)")
        if m.n_leaf == 0:
            return out
        phase = self._turn_tables(t, wind_at, rot)
        n_chunk = -(-m.n_leaf // ANGLE_CHUNK)
        self._counter[0] = 0
        with tree_threads(max(1, m.n_leaf // LEAVES_PER_THREAD), chunk=0) as n_worker:
            sample, rest = self._rows()[:2]
            leaf_angles_frame(n_worker, self._counter, n_chunk, ANGLE_CHUNK, self._shifted, phase, sample,
                              rest, self.amplitude, self.params.spiral, self._gain, self.tilt, self._across,
                              self._leaf_branch, out)
        return out

    def gains(self, wind_at: F64 | None, out: F64 | None = None, rot: F64 | None = None,
              across: F64 | None = None) -> F64:
        """(n_branch,) each branch's flutter gain ``min(|wind_at[branch]| /
        reference_speed, max_gain)`` (1 without ``wind_at``) and, when the
        leaves turn from the wind (``tilt > 0``), each branch's wind in its
        own frame over the tilt speed into ``across`` (n_branch, 3; 0 without
        ``wind_at``; ``rot`` the branches' rotations): with the time, all
        that the angles take from the simulation (:meth:`source`). Into
        ``out`` (float64) when given."""
        p = self.params
        if out is None:
            out = np.empty(self.model.n_branch)
        if wind_at is None:
            out[:] = 1.0
            if across is not None:
                across[:] = 0.0
        else:
            branch_gain(wind_at, 1.0 / p.reference_speed, p.max_gain, out)
            if self.tilt > 0.0 and across is not None:
                if rot is None:
                    raise ValueError("rot: the branches' rotations are needed with wind_at when the leaves turn "
                                     "from the wind (tilt > 0)")
                branch_across(wind_at, rot, 1.0 / p.tilt_speed, across)
        return out

    def source(self) -> LeafSource:
        """What the leaves' angles are made of besides the time and the
        branches' gains (a copy, small: 32 bytes a leaf, 64 when the leaves
        turn from the wind): the clip of a bake keeps this and the gains per
        frame instead of every leaf's angles."""
        n = self.model.n_leaf
        rows = 11 if self.tilt > 0.0 else 3  # the offsets' fractions, and the blades' rest normals for the turn
        sample, rest = self._rows()[:2]
        return LeafSource(tables=self._tables32.copy(), rate_hz=float(self.noise.rate_hz),
                          sample=np.ascontiguousarray(sample[:, :n]),
                          frac=np.ascontiguousarray(rest[0:rows, :n]),
                          amplitude=np.array(self.amplitude, np.float64), spiral=float(self.params.spiral),
                          leaf_branch=self._leaf_branch.copy(), tilt=float(self.tilt))

    def _turn_tables(self, t: float, wind_at: F64 | None, rot: F64 | None) -> float:
        """Each branch's gain for ``wind_at`` into ``_gain`` (and, with a tilt,
        its wind in its own frame over the tilt speed into ``_across``), the
        tables turned by the whole samples of time ``t`` into ``_shifted``;
        returns the fraction of a sample left (what every leaf adds to its
        own offset)."""
        self.gains(wind_at, out=self._gain, rot=rot, across=self._across)
        n_len = self._tables32.shape[1]
        whole, frac = table_phase(t, self.noise.rate_hz, n_len)
        shift_tables(self._tables32, whole, self._shifted)
        return frac

    def matrices(self, t: float, rot: F64, pos: F64, wind_at: F64 | None = None,
                 out: F32 | None = None) -> F32:
        """(n_leaf, 4, 4) float32 world transforms (column vectors, metres).
        ``rot``/``pos`` are the branches' animated rotations and bases.
        Computed on all cores (blocks of leaves in parallel; the same result
        for any thread count)."""
        m = self.model
        if out is None:
            out = np.empty((m.n_leaf, 4, 4), np.float32)
        if m.n_leaf == 0:
            return out
        if out.dtype != np.float32 or not out.flags.c_contiguous:
            out[...] = self.matrices(t, rot, pos, wind_at)
            return out
        p = self.params
        frac = self._turn_tables(t, wind_at, rot)
        flat = out.reshape(-1)
        # streaming stores (past the caches) for outputs far larger than them;
        # they need 16-byte aligned rows
        stream = out.nbytes >= STREAM_BYTES and flat.ctypes.data % 16 == 0
        sample, rest, run_start, run_branch, block_run = self._rows()
        n_chunk = -(-(len(block_run) - 1) // LEAF_CHUNK_BLOCKS)
        self._counter[0] = 0
        # one thread per LEAVES_PER_THREAD leaves at most: for one tree's leaves,
        # waking the pool costs more than it gives
        with tree_threads(max(1, m.n_leaf // LEAVES_PER_THREAD), chunk=0) as n_worker:
            leaf_frame(n_worker, self._counter, n_chunk, self._shifted, frac, sample, rest,
                       self.amplitude, p.spiral, self._gain, self.tilt, self._across, run_start,
                       run_branch, block_run, rot, pos, flat, stream)
        return out


def table_phase(t: float, rate_hz: float, n_len: int) -> tuple[int, float]:
    """The noise tables' phase at time ``t``: the whole samples they are
    turned by (in ``[0, n_len)``) and the fraction of a sample left."""
    # the phase t * rate reduced in float64 once: its whole samples turn
    # the tables (once a frame), its fraction is added to each leaf's
    phase = math.fmod(float(t) * rate_hz, float(n_len))
    if phase < 0.0:
        phase += n_len
    whole = math.floor(phase)
    return whole % n_len, phase - whole


@dataclass(frozen=True)
class LeafSource:
    """Everything a leaf's flutter angles are made of but the time and its
    branch's gain (:meth:`LeafMotion.source`): so a clip's angles can be
    made again, leaf set by leaf set, from the times and the per-branch
    gains of its frames (:meth:`angles`), bit for bit the numbers
    :meth:`LeafMotion.angles` gave into float32 at those frames.

    Attributes:
        tables: (n_tables, length) float32 noise tables.
        rate_hz: their samples per second.
        sample: (3, n_leaf) uint32, each channel's table and whole offset
            (``table (length + 2) + floor(offset)``).
        frac: (3, n_leaf) float32, each channel's offset's fraction; (11,
            n_leaf) when the leaves turn from the wind (rows 3-10 the rest
            rotation's first rows, as :func:`_leaf_layout`'s ``rest``: the
            turn reads each blade's rest normal from rows 4, 7 and 10).
        amplitude: (3,) ``W_X, W_Y, W_R`` in radians.
        spiral: ``a`` of Eq. 9.
        leaf_branch: (n_leaf,) int64, each leaf's branch (a column of the gains).
        tilt: ``T`` of the blades' turn from the wind, radians (0: none).
    """

    tables: F32
    rate_hz: float
    sample: NDArray[np.uint32]
    frac: F32
    amplitude: F64
    spiral: float
    leaf_branch: NDArray[np.int64]
    tilt: float = 0.0

    @property
    def n_leaf(self) -> int:
        return int(self.leaf_branch.shape[0])

    def phases(self, times: F64) -> tuple[NDArray[np.int64], F64]:
        """Per time, the whole samples the tables are turned by (F,) and the
        fraction of a sample left (F,) (:func:`table_phase`)."""
        n_len = self.tables.shape[1]
        whole = np.empty(len(times), np.int64)
        frac = np.empty(len(times))
        for f, t in enumerate(np.asarray(times, np.float64).tolist()):
            whole[f], frac[f] = table_phase(t, self.rate_hz, n_len)
        return whole, frac

    def take(self, leaves: NDArray, branch_of: NDArray | None = None) -> LeafSource:
        """The source of the leaves ``leaves`` (indices) only; their branches
        stay columns of the same gains, or become ``branch_of[branch]``
        (the columns of a cut of the gains) when given."""
        lv = np.asarray(leaves, np.int64)
        lb = self.leaf_branch[lv]
        if branch_of is not None:
            lb = np.asarray(branch_of, np.int64)[lb]
        return LeafSource(self.tables, self.rate_hz, np.ascontiguousarray(self.sample[:, lv]),
                          np.ascontiguousarray(self.frac[:, lv]), self.amplitude, self.spiral,
                          np.ascontiguousarray(lb, np.int64), self.tilt)

    def angles(self, phases: tuple[NDArray[np.int64], F64], gains: F64, leaves: NDArray | None = None,
               out: F32 | None = None, across: F64 | None = None) -> F32:
        """(F, k, 3) float32 angles of ``leaves`` (indices; None: all) in the
        frames of ``phases`` (:meth:`phases` of their times) with each
        frame's branch gains ``gains`` (F, n_branch) float64 and, when the
        leaves turn from the wind, the branches' winds across them
        ``across`` (F, n_branch, 3) float64: per frame the kernel of
        :meth:`LeafMotion.angles` on these leaves (on the calling thread,
        without the GIL: a caller's threads can make several sets at once)."""
        whole, phase = phases
        src = self if leaves is None else self.take(leaves)
        sample, frac, lb = src.sample, src.frac, src.leaf_branch
        nf = whole.shape[0]
        if gains.shape[0] != nf or gains.dtype != np.float64 or not gains.flags.c_contiguous:
            raise ValueError(f"gains: got {gains.dtype} {gains.shape}, expected C-contiguous float64 ({nf}, n_branch)")
        if self.tilt > 0.0:
            if across is None or across.shape != (*gains.shape, 3) or across.dtype != np.float64 \
                    or not across.flags.c_contiguous:
                raise ValueError("across: the branches' winds across the blades are needed (C-contiguous float64 "
                                 f"{(*gains.shape, 3)}) when the leaves turn from the wind")
        else:
            across = np.zeros((nf, 1, 3))  # not read without a tilt
        if out is None:
            out = np.empty((nf, lb.shape[0], 3), np.float32)
        if lb.shape[0]:
            n_tab, n_len = self.tables.shape
            shifted = np.empty(n_tab * (n_len + 2), np.float32)
            leaf_angles_clip(self.tables, whole, phase, shifted, sample, frac, self.amplitude, self.spiral, gains,
                             self.tilt, across, lb, out)
        return out


def _leaf_layout(model: TreeModel, noise: NoiseBank) -> tuple[NDArray[np.uint32], F32, NDArray[np.int64],
                                                                NDArray[np.int64], NDArray[np.int64]]:
    """What :func:`leaf_frame` reads per leaf, row by row (one row a stream
    through memory), in blocks of :data:`LEAF_BLOCK` leaves:

    - ``sample`` (3, n) uint32: each channel's whole samples into the turned
      tables, ``table (length + 2) + floor(offset)``;
    - ``rest`` (15, n) float32: each channel's fraction of a sample, the
      rest rotation row by row, the rest offset.

    Both padded by 4 leaves a block's groups of 4 may read past the end.
    Then the runs: leaves in a row on one branch, cut at block boundaries
    (``run_start``, ``run_branch``), and each block's first run
    (``block_run``, one more than blocks)."""
    n = model.n_leaf
    n_blk = -(-n // LEAF_BLOCK)
    width = n_blk * LEAF_BLOCK + 4
    if n == 0:
        none = np.zeros(1, np.int64)
        return np.zeros((3, width), np.uint32), np.zeros((15, width), np.float32), none, none[:0], none
    n_len = noise.tables.shape[1]
    whole = np.floor(noise.offset)
    sample = np.zeros((3, width), np.uint32)
    sample[:, :n] = (noise.index.astype(np.int64) * (n_len + 2) + whole.astype(np.int64)).T
    rest = np.zeros((15, width), np.float32)
    rest[0:3, :n] = (noise.offset - whole).T
    rest[3:12, :n] = model.leaf_rot.reshape(n, 9).T
    rest[12:15, :n] = model.leaf_offset.T
    lb = model.leaf_branch
    cuts = np.union1d(np.flatnonzero(np.diff(lb) != 0) + 1, np.arange(LEAF_BLOCK, n, LEAF_BLOCK))
    run_start = np.concatenate([[0], cuts, [n]]).astype(np.int64)
    run_branch = lb[run_start[:-1]].astype(np.int64)
    block_run = np.searchsorted(run_start, np.arange(n_blk + 1) * LEAF_BLOCK).astype(np.int64)
    block_run[-1] = len(run_start) - 1
    return sample, rest, run_start, run_branch, block_run


@njit(cache=True, fastmath=True)
def branch_gain(wind_at, inv_ref_speed, max_gain, out):
    """Each branch's flutter gain ``min(|wind| / reference_speed, max_gain)``."""
    for b in range(wind_at.shape[0]):
        w = math.sqrt(wind_at[b, 0] ** 2 + wind_at[b, 1] ** 2 + wind_at[b, 2] ** 2)
        out[b] = min(w * inv_ref_speed, max_gain)


@njit(cache=True)
def branch_across(wind_at, rot, inv_tilt_speed, out):
    """Each branch's wind in its own frame, ``rot[b]^T wind_at[b]``, over the
    tilt speed: the leaves' turn reads its component along each blade's
    normal (:func:`_tilt`)."""
    for b in range(wind_at.shape[0]):
        for a in range(3):
            out[b, a] = (rot[b, 0, a] * wind_at[b, 0] + rot[b, 1, a] * wind_at[b, 1]
                         + rot[b, 2, a] * wind_at[b, 2]) * inv_tilt_speed


@njit(cache=True, fastmath=True, inline="always")
def _tilt(tilt, q0, q1, q2, n0, n1, n2):
    """A blade's turn from the wind about its flap axis, radians, added to
    ``theta_Y``: ``-T s |s| / (1 + s^2)``, ``s = q . n`` the wind across the
    blade over the tilt speed (``q`` its branch's, :func:`branch_across`; ``n``
    its rest normal in the branch's frame). ``R_X(theta)`` moves the blade
    toward ``-Y`` for ``theta > 0``, so the sign turns it downwind. (The
    kernels skip it when ``tilt`` is 0: the paper's leaves, bit for bit.)"""
    s = q0 * n0 + q1 * n1 + q2 * n2
    return -tilt * (s * abs(s)) / (1.0 + s * s)


@njit(cache=True)
def shift_tables(tables, whole, out):
    """``out`` holds each table turned by ``whole`` samples, ``length + 2``
    samples a table (the first two again at the end): a leaf reads two
    neighbours at its own offset without wrapping around."""
    n_tab, n_len = tables.shape
    w = n_len + 2
    m = n_len - whole
    for tb in range(n_tab):
        o = tb * w
        out[o:o + m] = tables[tb, whole:]
        out[o + m:o + n_len] = tables[tb, :whole]
        out[o + n_len] = out[o]
        out[o + n_len + 1] = out[o + 1]


# ---- the leaf kernel -----------------------------------------------------------
#
# A block's leaves go through three passes over small scratch rows on the
# stack: the three noise values (gathered from the tables, one channel a loop),
# then, one run of leaves on the same branch at a time, angles, rotations and
# the twelve first-row entries (vectorised: contiguous rows, unsigned indices,
# no branches), then the 4x4 matrices written four leaves at a time. The
# passes read each other's rows from L1; the kernel reads the per-leaf rows
# and writes the output once each, streaming.

LEAF_BLOCK = 256
"""Leaves a block (scratch rows on the stack are this long, plus 4)."""

LEAF_CHUNK_BLOCKS = 8
"""Blocks a work item of the threads (2048 leaves)."""

STREAM_BYTES = 8 << 20
"""Outputs this large or larger are written with streaming stores."""

_SCRATCH = LEAF_BLOCK + 4
_PLAIN = 1.5707963267948966  # |angle| up to which the polynomial alone serves
_U1 = np.uint64(1)


@intrinsic
def _scratch(typingctx):
    """Pointer to ``_SCRATCH`` float64 on the stack of the calling function
    (each call site its own; apart from every array, which lets the loops
    that fill and read them vectorise)."""
    def codegen(context, builder, sig, args):
        return cgutils.alloca_once(builder, ir.DoubleType(), size=ir.Constant(ir.IntType(64), _SCRATCH))
    return types.CPointer(types.float64)(), codegen


@intrinsic
def _scratch32(typingctx):
    """As :func:`_scratch`, float32."""
    def codegen(context, builder, sig, args):
        return cgutils.alloca_once(builder, ir.FloatType(), size=ir.Constant(ir.IntType(64), _SCRATCH))
    return types.CPointer(types.float32)(), codegen


def _transpose4(builder, rows):
    """The 4x4 transpose of four <4 x float>."""
    i32 = ir.IntType(32)

    def shuf(a, b, m):
        return builder.shuffle_vector(a, b, ir.Constant(ir.VectorType(i32, 4), m))
    t0, t1 = shuf(rows[0], rows[1], [0, 4, 1, 5]), shuf(rows[0], rows[1], [2, 6, 3, 7])
    t2, t3 = shuf(rows[2], rows[3], [0, 4, 1, 5]), shuf(rows[2], rows[3], [2, 6, 3, 7])
    return [shuf(t0, t2, [0, 1, 4, 5]), shuf(t0, t2, [2, 3, 6, 7]), shuf(t1, t3, [0, 1, 4, 5]),
            shuf(t1, t3, [2, 3, 6, 7])]


@intrinsic(prefer_literal=True)
def _write4(typingctx, out, o, k, stream, e0, e1, e2, e3, e4, e5, e6, e7, e8, e9, e10, e11):
    """``out[o:o + 64]`` = four leaf matrices: rows 0-2 of leaf ``j`` are
    ``e[4 a + c][k + j]`` (row ``a``, column ``c``), row 3 is (0, 0, 0, 1).
    16-byte stores, streaming (non-temporal; ``out`` 16-byte aligned at ``o``)
    if the literal ``stream``."""
    if not isinstance(stream, types.BooleanLiteral):
        return None
    nontemporal = stream.literal_value

    def codegen(context, builder, sig, args):
        v4 = ir.VectorType(ir.FloatType(), 4)
        dest = context.make_array(sig.args[0])(context, builder, args[0])
        entries = []
        for j in range(12):
            row = context.make_array(sig.args[4 + j])(context, builder, args[4 + j])
            p = builder.gep(row.data, [args[2]], inbounds=True)
            entries.append(builder.load(builder.bitcast(p, v4.as_pointer()), align=4))
        rows = [_transpose4(builder, entries[4 * a:4 * a + 4]) for a in range(3)]
        last = ir.Constant(v4, [0.0, 0.0, 0.0, 1.0])
        nt = builder.module.add_metadata([ir.Constant(ir.IntType(32), 1)])
        for j in range(4):
            for a in range(4):
                idx = builder.add(args[1], ir.Constant(ir.IntType(64), 16 * j + 4 * a))
                p = builder.bitcast(builder.gep(dest.data, [idx], inbounds=True), v4.as_pointer())
                st = builder.store(rows[a][j] if a < 3 else last, p, align=16 if nontemporal else 4)
                if nontemporal:
                    st.set_metadata("nontemporal", nt)
        return context.get_dummy_value()
    return types.void(out, o, k, stream, e0, e1, e2, e3, e4, e5, e6, e7, e8, e9, e10, e11), codegen


@intrinsic
def _next_item(typingctx, counter):
    """Atomically take the next work item: ``counter[0]`` before adding 1."""
    def codegen(context, builder, sig, args):
        a = context.make_array(sig.args[0])(context, builder, args[0])
        return builder.atomic_rmw("add", a.data, ir.Constant(ir.IntType(64), 1), "monotonic")
    return types.int64(counter), codegen


@intrinsic
def _store_fence(typingctx):
    """A full fence: the streaming stores before it are seen by all threads."""
    def codegen(context, builder, sig, args):
        builder.fence("seq_cst")
        return context.get_dummy_value()
    return types.void(), codegen


@njit(cache=True, fastmath=True, inline="always")
def _sincos(a):
    """sin and cos of ``|a| <= pi/2``: a polynomial (error < 6e-8, below float32's)."""
    x2 = a * a
    s = a * (1.0 + x2 * (-1.0 / 6.0 + x2 * (1.0 / 120.0 + x2 * (-1.0 / 5040.0 + x2 * (
        1.0 / 362880.0 - x2 / 39916800.0)))))
    c = 1.0 + x2 * (-0.5 + x2 * (1.0 / 24.0 + x2 * (-1.0 / 720.0 + x2 * (1.0 / 40320.0 + x2 * (
        -1.0 / 3628800.0 + x2 / 479001600.0)))))
    return s, c


@njit(cache=True, fastmath=True, inline="always")
def _sincos_any(a):
    """sin and cos of any ``a``: reduced by the nearest multiple of pi (sign
    flipped for odd ones), then :func:`_sincos` (no branch: vectorises)."""
    k = np.floor(a * 0.3183098861837907 + 0.5)
    r = (a - k * 3.141592653589793) - k * 1.2246467991473532e-16
    sign = 1.0 - 2.0 * (k - 2.0 * np.floor(0.5 * k))
    s, c = _sincos(r)
    return sign * s, sign * c


@njit(cache=True, fastmath=True, inline="always")
def _noise(shifted, sample, frac, phase):
    """A turned table at ``sample + phase + frac`` samples (``phase``,
    ``frac`` in [0, 1)), linear."""
    x = phase + np.float64(frac)
    k = np.int32(x)
    w = x - np.float64(k)
    j = np.uint64(sample + np.uint32(k))
    return np.float64(shifted[j]) * (1.0 - w) + np.float64(shifted[j + _U1]) * w


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def _run(any_angle, n0, n1, n2, gx, gy, gr, spiral, t1, rest, c0, k0, k1, rot, pos, b,
         e0, e1, e2, e3, e4, e5, e6, e7, e8, e9, e10, e11):
    """Rows 0-2 of leaves ``k0 <= k < k1`` of a block (columns ``c0 + k`` of
    the per-leaf rows) on branch ``b``, into ``e0..e11``:
    ``[rot | pos][b] @ [leaf_rot | leaf_offset] @ R_Y(tx) R_X(ty) R_Z(tr)``,
    the angles ``gain amplitude noise`` (plus the spiral term, and the
    blade's turn from the wind ``t1`` on ``ty``: 0 without a tilt). (Fewer
    than 30 arguments: CPython passes more as a tuple, which numba cannot
    inline.)"""
    r00 = rot[b, 0, 0]
    r01 = rot[b, 0, 1]
    r02 = rot[b, 0, 2]
    r10 = rot[b, 1, 0]
    r11 = rot[b, 1, 1]
    r12 = rot[b, 1, 2]
    r20 = rot[b, 2, 0]
    r21 = rot[b, 2, 1]
    r22 = rot[b, 2, 2]
    p0 = pos[b, 0]
    p1 = pos[b, 1]
    p2 = pos[b, 2]
    u0 = np.uint64(k0)
    for j in range(np.uint64(k1 - k0)):
        k = u0 + j
        i = c0 + k
        tx = gx * n0[k]
        ty = gy * n1[k] + t1[k]
        tr = gr * n2[k] + spiral * tx
        if any_angle:
            sx, cx = _sincos_any(tx)
            sy, cy = _sincos_any(ty)
            sr, cr = _sincos_any(tr)
        else:
            sx, cx = _sincos(tx)
            sy, cy = _sincos(ty)
            sr, cr = _sincos(tr)
        # F = R_Y(tx) @ R_X(ty) @ R_Z(tr), written out
        f00 = cx * cr + sx * sy * sr
        f01 = -cx * sr + sx * sy * cr
        f02 = sx * cy
        f10 = cy * sr
        f11 = cy * cr
        f12 = -sy
        f20 = -sx * cr + cx * sy * sr
        f21 = sx * sr + cx * sy * cr
        f22 = cx * cy
        # local = leaf_rot @ F (the leaf in its branch's frame)
        a0 = np.float64(rest[3, i])
        a1 = np.float64(rest[4, i])
        a2 = np.float64(rest[5, i])
        l00 = a0 * f00 + a1 * f10 + a2 * f20
        l01 = a0 * f01 + a1 * f11 + a2 * f21
        l02 = a0 * f02 + a1 * f12 + a2 * f22
        a0 = np.float64(rest[6, i])
        a1 = np.float64(rest[7, i])
        a2 = np.float64(rest[8, i])
        l10 = a0 * f00 + a1 * f10 + a2 * f20
        l11 = a0 * f01 + a1 * f11 + a2 * f21
        l12 = a0 * f02 + a1 * f12 + a2 * f22
        a0 = np.float64(rest[9, i])
        a1 = np.float64(rest[10, i])
        a2 = np.float64(rest[11, i])
        l20 = a0 * f00 + a1 * f10 + a2 * f20
        l21 = a0 * f01 + a1 * f11 + a2 * f21
        l22 = a0 * f02 + a1 * f12 + a2 * f22
        ox = np.float64(rest[12, i])
        oy = np.float64(rest[13, i])
        oz = np.float64(rest[14, i])
        e0[k] = r00 * l00 + r01 * l10 + r02 * l20
        e1[k] = r00 * l01 + r01 * l11 + r02 * l21
        e2[k] = r00 * l02 + r01 * l12 + r02 * l22
        e3[k] = p0 + r00 * ox + r01 * oy + r02 * oz
        e4[k] = r10 * l00 + r11 * l10 + r12 * l20
        e5[k] = r10 * l01 + r11 * l11 + r12 * l21
        e6[k] = r10 * l02 + r11 * l12 + r12 * l22
        e7[k] = p1 + r10 * ox + r11 * oy + r12 * oz
        e8[k] = r20 * l00 + r21 * l10 + r22 * l20
        e9[k] = r20 * l01 + r21 * l11 + r22 * l21
        e10[k] = r20 * l02 + r21 * l12 + r22 * l22
        e11[k] = p2 + r20 * ox + r21 * oy + r22 * oz


@njit(cache=True, fastmath=True, error_model="numpy")
def _leaf_chunk(chunk, shifted, phase, sample, rest, amplitude, spiral, gain, tilt, across, run_start, run_branch,
                block_run, rot, pos, out, stream):
    """The blocks of one work item of :func:`leaf_frame`."""
    n0 = numba.carray(_scratch(), (_SCRATCH,))
    n1 = numba.carray(_scratch(), (_SCRATCH,))
    n2 = numba.carray(_scratch(), (_SCRATCH,))
    t1 = numba.carray(_scratch(), (_SCRATCH,))
    e0 = numba.carray(_scratch32(), (_SCRATCH,))
    e1 = numba.carray(_scratch32(), (_SCRATCH,))
    e2 = numba.carray(_scratch32(), (_SCRATCH,))
    e3 = numba.carray(_scratch32(), (_SCRATCH,))
    e4 = numba.carray(_scratch32(), (_SCRATCH,))
    e5 = numba.carray(_scratch32(), (_SCRATCH,))
    e6 = numba.carray(_scratch32(), (_SCRATCH,))
    e7 = numba.carray(_scratch32(), (_SCRATCH,))
    e8 = numba.carray(_scratch32(), (_SCRATCH,))
    e9 = numba.carray(_scratch32(), (_SCRATCH,))
    e10 = numba.carray(_scratch32(), (_SCRATCH,))
    e11 = numba.carray(_scratch32(), (_SCRATCH,))
    n_leaf = out.shape[0] // 16
    for blk in range(chunk * LEAF_CHUNK_BLOCKS, min((chunk + 1) * LEAF_CHUNK_BLOCKS, block_run.shape[0] - 1)):
        i0 = blk * LEAF_BLOCK
        n = min(LEAF_BLOCK, n_leaf - i0)
        c0 = np.uint64(i0)
        un = np.uint64(n)
        for k in range(un):
            n0[k] = _noise(shifted, sample[0, c0 + k], rest[0, c0 + k], phase)
        for k in range(un):
            n1[k] = _noise(shifted, sample[1, c0 + k], rest[1, c0 + k], phase)
        for k in range(un):
            n2[k] = _noise(shifted, sample[2, c0 + k], rest[2, c0 + k], phase)
        for k in range(n, n + 4):  # what the last group of 4 reads past the leaves
            n0[k] = 0.0
            n1[k] = 0.0
            n2[k] = 0.0
        if tilt > 0.0:  # each blade's turn from the wind across it (its run's branch)
            for r in range(block_run[blk], block_run[blk + 1]):
                b = run_branch[r]
                for k in range(run_start[r] - i0, run_start[r + 1] - i0):
                    i = c0 + np.uint64(k)
                    t1[k] = _tilt(tilt, across[b, 0], across[b, 1], across[b, 2], np.float64(rest[4, i]),
                                  np.float64(rest[7, i]), np.float64(rest[10, i]))
            for k in range(n, n + 4):
                t1[k] = 0.0
        else:
            for k in range(n + 4):
                t1[k] = 0.0
        for r in range(block_run[blk], block_run[blk + 1]):
            b = run_branch[r]
            g = gain[b]
            gx = g * amplitude[0]
            gy = g * amplitude[1]
            gr = g * amplitude[2]
            k0 = run_start[r] - i0
            k1 = k0 + ((run_start[r + 1] - run_start[r] + 3) & ~3)  # whole groups of 4: the next run
            # writes over the extra ones
            any_angle = abs(gx) > _PLAIN or abs(gy) + tilt > _PLAIN or abs(gr) + abs(spiral * gx) > _PLAIN
            _run(any_angle, n0, n1, n2, gx, gy, gr, spiral, t1, rest, c0, k0, k1, rot, pos, b,
                 e0, e1, e2, e3, e4, e5, e6, e7, e8, e9, e10, e11)
        n4 = n & ~3
        if stream:
            for k in range(0, n4, 4):
                _write4(out, np.uint64(16 * (i0 + k)), np.uint64(k), True,
                        e0, e1, e2, e3, e4, e5, e6, e7, e8, e9, e10, e11)
        else:
            for k in range(0, n4, 4):
                _write4(out, np.uint64(16 * (i0 + k)), np.uint64(k), False,
                        e0, e1, e2, e3, e4, e5, e6, e7, e8, e9, e10, e11)
        for k in range(n4, n):
            o = np.uint64(16 * (i0 + k))
            out[o] = e0[k]
            out[o + np.uint64(1)] = e1[k]
            out[o + np.uint64(2)] = e2[k]
            out[o + np.uint64(3)] = e3[k]
            out[o + np.uint64(4)] = e4[k]
            out[o + np.uint64(5)] = e5[k]
            out[o + np.uint64(6)] = e6[k]
            out[o + np.uint64(7)] = e7[k]
            out[o + np.uint64(8)] = e8[k]
            out[o + np.uint64(9)] = e9[k]
            out[o + np.uint64(10)] = e10[k]
            out[o + np.uint64(11)] = e11[k]
            out[o + np.uint64(12)] = 0.0
            out[o + np.uint64(13)] = 0.0
            out[o + np.uint64(14)] = 0.0
            out[o + np.uint64(15)] = 1.0
    if stream:
        _store_fence()


@njit(cache=True, parallel=True)
def leaf_frame(n_worker, counter, n_chunk, shifted, phase, sample, rest, amplitude, spiral, gain, tilt, across,
               run_start, run_branch, block_run, rot, pos, out, stream):
    """Angles (Eqs. 7-10, as :meth:`LeafMotion.angles`) and world transforms
    of every leaf, ``[rot | pos][b] @ [leaf_rot | leaf_offset] @ R_Y(tx)
    R_X(ty) R_Z(tr)``, into ``out`` (flat, 16 float32 a leaf). ``n_worker``
    threads take work items of :data:`LEAF_CHUNK_BLOCKS` blocks, the next one
    each from ``counter`` (int64, 0 on entry): a thread slowed down (its core
    shared with another program) takes fewer. ``shifted`` (float32) are the
    tables turned by the time's whole samples, ``phase`` its fraction of one;
    ``gain`` is per branch, as ``across`` (:func:`branch_across`) that the
    turn ``tilt`` (radians) reads; the rest is :func:`_leaf_layout`'s."""
    for _ in prange(n_worker):
        chunk = _next_item(counter)
        while chunk < n_chunk:
            _leaf_chunk(chunk, shifted, phase, sample, rest, amplitude, spiral, gain, tilt, across, run_start,
                        run_branch, block_run, rot, pos, out, stream)
            chunk = _next_item(counter)


ANGLE_CHUNK = 4096
"""Leaves a work item of :func:`leaf_angles_frame`."""


@njit(cache=True, fastmath=True, error_model="numpy")
def _angle_chunk(chunk, size, shifted, phase, sample, rest, amplitude, spiral, gain, tilt, across, leaf_branch,
                 out):
    """The leaves of work item ``chunk`` (``size`` leaves) of :func:`leaf_angles_frame`."""
    n = leaf_branch.shape[0]
    for i in range(chunk * size, min((chunk + 1) * size, n)):
        b = leaf_branch[i]
        g = gain[b]
        # as _leaf_chunk and _run: the gain times the amplitude, times the noise
        tx = (g * amplitude[0]) * _noise(shifted, sample[0, i], rest[0, i], phase)
        ty = (g * amplitude[1]) * _noise(shifted, sample[1, i], rest[1, i], phase)
        if tilt > 0.0:
            ty += _tilt(tilt, across[b, 0], across[b, 1], across[b, 2], np.float64(rest[4, i]),
                        np.float64(rest[7, i]), np.float64(rest[10, i]))
        tr = (g * amplitude[2]) * _noise(shifted, sample[2, i], rest[2, i], phase) + spiral * tx
        out[i, 0] = tx
        out[i, 1] = ty
        out[i, 2] = tr


@njit(cache=True, parallel=True)
def leaf_angles_frame(n_worker, counter, n_chunk, size, shifted, phase, sample, rest, amplitude, spiral, gain,
                      tilt, across, leaf_branch, out):
    """Every leaf's angles (Eqs. 7-10) into ``out`` (n_leaf, 3), as
    :func:`leaf_frame` computes them before it turns the leaves; work items
    of ``size`` leaves handed out from ``counter`` (see there)."""
    for _ in prange(n_worker):
        chunk = _next_item(counter)
        while chunk < n_chunk:
            _angle_chunk(chunk, size, shifted, phase, sample, rest, amplitude, spiral, gain, tilt, across,
                         leaf_branch, out)
            chunk = _next_item(counter)


@njit(cache=True, nogil=True)
def leaf_angles_clip(tables, whole, phase, shifted, sample, rest, amplitude, spiral, gain, tilt, across,
                     leaf_branch, out):
    """The angles of :func:`leaf_angles_frame` in many frames (``whole``,
    ``phase``, ``gain`` and ``across`` one row a frame: the tables turned by
    ``whole`` into the scratch ``shifted``) into ``out`` (F, n, 3), on the
    calling thread: the leaves of each frame are one work item of
    :func:`_angle_chunk`, the same arithmetic (``rest`` needs rows 0-2 only,
    0-10 with a ``tilt``)."""
    n = leaf_branch.shape[0]
    for f in range(whole.shape[0]):
        shift_tables(tables, whole[f], shifted)
        _angle_chunk(0, n, shifted, phase[f], sample, rest, amplitude, spiral, gain[f], tilt, across[f],
                     leaf_branch, out[f])


def leaf_matrices_reference(model: TreeModel, angles: F64, rot: F64, pos: F64) -> F64:
    """Plain numpy version of :func:`leaf_matrices` (for tests and shader checks)."""
    def ry(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])

    def rx(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])

    def rz(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])

    out = np.zeros((model.n_leaf, 4, 4))
    for li in range(model.n_leaf):
        b = model.leaf_branch[li]
        local = model.leaf_rot[li] @ ry(angles[li, 0]) @ rx(angles[li, 1]) @ rz(angles[li, 2])
        out[li, :3, :3] = rot[b] @ local
        out[li, :3, 3] = pos[b] + rot[b] @ model.leaf_offset[li]
        out[li, 3, 3] = 1.0
    return out
