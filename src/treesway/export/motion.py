"""Baking a scene's motion into per-frame tables, and writing them as .npz or .csv.

:func:`bake` steps a :class:`~treesway.scene.Scene` at a fixed frame rate and
records, for every frame, each branch's animated *local* rotation (relative to
its parent: ``rot[parent].T @ rot[i]``; the world rotation for a root) as a
quaternion, and what the leaves' flutter angles are made of: the simulation
time and each branch's flutter gain (:class:`LeafClip`; the angles are a
function of these and per-leaf noise, made again leaf set by leaf set when
they are read). Everything else (world rotations, bases, tips) is derived
from the local rotations by forward kinematics, so a looped clip
(``loop=True``, see :func:`bake`) stays a consistent tree.

Table formats (``treesway export -o motion.npz`` / ``motion.csv``) are described
in ``docs/export.md``.
"""

from __future__ import annotations

import csv
import io
import math
import threading
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from treesway import signals, validate
from treesway.leaves import LeafSource
from treesway.model import TreeModel
from treesway.validate import ParameterError

from . import quat

F64 = NDArray[np.float64]
F32 = NDArray[np.float32]

NPZ_FORMAT_VERSION = 1


@dataclass
class LeafRecord:
    """What a bake records of the leaves per frame (:func:`record`): the
    simulation time (n_recorded,) and each branch's flutter gain
    (n_recorded, n_branch) float64, when the leaves turn from the wind each
    branch's wind in its frame over the tilt speed (``across``, (n_recorded,
    n_branch, 3) float64; else None), with the leaves' :class:`LeafSource`."""

    time: F64
    gain: F64
    source: LeafSource | None
    across: F64 | None = None

    def keep(self, branches: NDArray, leaves: NDArray) -> LeafRecord:
        """The record of the branches ``branches`` and leaves ``leaves``
        (indices, every leaf's branch among the branches: whole trees) only."""
        b = np.asarray(branches, np.int64)
        col = np.full(self.gain.shape[1], -1, np.int64)
        col[b] = np.arange(b.size)
        return LeafRecord(self.time, np.ascontiguousarray(self.gain[:, b]),
                          None if self.source is None else self.source.take(leaves, col),
                          None if self.across is None else np.ascontiguousarray(self.across[:, b]))


class LeafClip:
    """A clip's leaf flutter angles, made when they are read: from the times
    and per-branch gains of the recorded frames (:class:`LeafRecord`, 8 bytes
    a branch and frame instead of 12 a leaf and frame: for the 100-tree
    forest 0.28 GB against 5.9 GB), the loop's cross-fade applied as
    :func:`finish` applies it. :meth:`angles` gives any leaves' angles, the
    same float32 numbers as a recording of every leaf's angles in every
    frame (a test compares them bit for bit); it may be called from several
    threads at once."""

    def __init__(self, rec: LeafRecord, nf_fade: int = 0, loop: bool = False):
        self.record, self.nf_fade, self.loop = rec, int(nf_fade), bool(loop)
        self.gain = np.ascontiguousarray(rec.gain, np.float64)
        self.across = None if rec.across is None else np.ascontiguousarray(rec.across, np.float64)
        if rec.source is None:
            raise ValueError("LeafClip: the record has no leaf source")
        self.source = rec.source
        self._phases = rec.source.phases(rec.time)

    @property
    def n_frames(self) -> int:
        return int(self.gain.shape[0]) - self.nf_fade

    @property
    def n_leaf(self) -> int:
        return self.source.n_leaf

    def room(self, k: int) -> int:
        """The float32 elements :meth:`angles` of ``k`` leaves makes them in
        (every recorded frame's, the loop's fade included)."""
        return int(self.gain.shape[0]) * int(k) * 3

    def angles(self, leaves: NDArray | None = None, out: F32 | None = None) -> F32:
        """(n_frames, k, 3) float32 flutter angles of ``leaves`` (indices;
        None: every leaf, 12 bytes a leaf and frame). ``out``: a flat
        float32 buffer of at least :meth:`room` elements to make them in
        (the result is a view of it; default: a fresh array)."""
        k = self.n_leaf if leaves is None else len(leaves)
        buf = None if out is None else shaped(out, (int(self.gain.shape[0]), k, 3))
        ang = self.source.angles(self._phases, self.gain, leaves, out=buf, across=self.across)  # every recorded frame
        return _clip_angles(ang, self.n_frames - 1, self.nf_fade, self.loop)


class JoinedLeafClip:
    """Clips of the same leaves one after the other (:func:`treesway.export.winds.combined`)."""

    def __init__(self, parts: list):
        self.parts = parts

    @property
    def n_frames(self) -> int:
        return sum(p.n_frames for p in self.parts)

    @property
    def n_leaf(self) -> int:
        return int(self.parts[0].n_leaf)

    def room(self, k: int) -> int:
        """The float32 elements :meth:`angles` of ``k`` leaves fills (the joined clip's)."""
        return self.n_frames * int(k) * 3

    def angles(self, leaves: NDArray | None = None, out: F32 | None = None) -> F32:
        """The parts' angles one after the other (``out``: as :meth:`LeafClip.angles`)."""
        parts = [p.angles(leaves) for p in self.parts]
        if out is None:
            return np.concatenate(parts)
        return np.concatenate(parts, out=shaped(out, (self.n_frames, parts[0].shape[1], 3)))


class LeafSubset:
    """The leaves ``rows`` of another clip's (a sub-model's leaves, :func:`treesway.export.shards.sub_motion`)."""

    def __init__(self, clip, rows: NDArray):
        self.clip, self.rows = clip, np.asarray(rows, np.int64)

    @property
    def n_frames(self) -> int:
        return int(self.clip.n_frames)

    @property
    def n_leaf(self) -> int:
        return int(self.rows.size)

    def room(self, k: int) -> int:
        return int(self.clip.room(k))

    def angles(self, leaves: NDArray | None = None, out: F32 | None = None) -> F32:
        return self.clip.angles(self.rows if leaves is None else self.rows[np.asarray(leaves, np.int64)], out=out)


def shaped(buf: NDArray, shape: tuple[int, ...]) -> NDArray:
    """The first ``prod(shape)`` elements of the flat C-contiguous buffer
    ``buf`` as an array of ``shape`` (a view); ValueError when it is short
    or not flat."""
    n = math.prod(shape)
    if buf.ndim != 1 or not buf.flags.c_contiguous or buf.size < n:
        raise ValueError(f"buffer: got {buf.dtype} {buf.shape}, expected a flat C-contiguous buffer of at least {n} "
                         "elements")
    return buf[:n].reshape(shape)


def _clip_angles(ang: F32, n: int, nf_fade: int, loop: bool) -> F32:
    """The clip frames ``0..n`` of angles recorded from frame ``-nf_fade``
    (a view), the loop's cross-fade applied (in place; see :func:`finish`)."""
    clip_a = ang[nf_fade:]
    if loop:
        # clip frame k in [n - nf, n] blends toward recorded frame k - n in [-nf, 0]
        # (the right-hand side is evaluated before it is written)
        ks = np.arange(n - nf_fade, n + 1)
        w = (ks - (n - nf_fade)) / nf_fade
        wa = w[:, None, None].astype(np.float32)
        clip_a[ks] = (1 - wa) * clip_a[ks] + wa * ang[ks - n + nf_fade]
        clip_a[-1] = clip_a[0]
    return clip_a


@dataclass
class BakedMotion:
    """A clip of ``n_frames`` frames at ``fps``, frame ``k`` at ``k / fps`` s.

    Attributes:
        model: the tree.
        fps: frames per second.
        local_quat: (n_frames, n_branch, 4) float64, animated rotation of each
            branch in its parent's frame (a root: in the world), ``(x, y, z, w)``,
            sign-continuous in time.
        leaf_angles: (n_frames, n_leaf, 3) float32 flutter angles
            ``(theta_X, theta_Y, theta_R)`` in radians, or None when not baked
            (a property: a baked clip keeps a :class:`LeafClip` and makes the
            table on the first read, then keeps it: 12 bytes a leaf and frame,
            5.9 GB for a 100-tree forest over 10 s; :meth:`leaf_angles_of`
            makes only some leaves' angles and keeps nothing).
        start_time_s: simulation time of frame 0 (the warm-up).
        loop: whether the end was cross-faded into the start (then the last
            frame equals the first).
        loop_fade_s: length of that cross-fade, s (0 without ``loop``).
        settings: what produced the clip (tree, method, wind, seed), for metadata.
        leaf_clip: what makes the leaf angles (:class:`LeafClip`), or None
            when they are given as a table (the fourth argument) or not baked.
    """

    model: TreeModel
    fps: float
    local_quat: F64
    _leaf_angles: F32 | None
    start_time_s: float
    loop: bool = False
    loop_fade_s: float = 0.0
    settings: dict = field(default_factory=dict)
    leaf_clip: LeafClip | JoinedLeafClip | LeafSubset | None = None
    _fk: tuple[F64, F64, F64] | None = field(default=None, repr=False)
    _fk_part: dict[tuple[int, int], tuple[F64, F64, F64]] = field(default_factory=dict, repr=False, init=False,
                                                                  compare=False)
    _fk_lock: Any = field(default_factory=threading.Lock, repr=False, init=False, compare=False)

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_fk_part"], state["_fk_lock"] = {}, None  # a lock does not pickle; the kinematics are made again
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._fk_lock = threading.Lock()

    @property
    def leaf_angles(self) -> F32 | None:
        """(n_frames, n_leaf, 3) float32 flutter angles, or None (see the class)."""
        if self._leaf_angles is None and self.leaf_clip is not None:
            self._leaf_angles = self.leaf_clip.angles()
        return self._leaf_angles

    @leaf_angles.setter
    def leaf_angles(self, value: F32 | None) -> None:
        self._leaf_angles = value
        self.leaf_clip = None

    @property
    def has_leaf_angles(self) -> bool:
        """Whether the clip holds the leaves' flutter (as a table or a :class:`LeafClip`)."""
        return self._leaf_angles is not None or self.leaf_clip is not None

    def leaf_angles_room(self, k: int) -> int:
        """The float32 elements :meth:`leaf_angles_of` of ``k`` leaves may
        make them in (its ``out``). ValueError when the clip has no leaf angles."""
        if self._leaf_angles is not None:
            return self.n_frames * int(k) * 3
        if self.leaf_clip is None:
            raise ValueError("leaf_angles_of: the clip was baked without leaf angles")
        return int(self.leaf_clip.room(k))

    def leaf_angles_of(self, leaves: NDArray, out: F32 | None = None) -> F32:
        """(n_frames, k, 3) float32 flutter angles of the leaves ``leaves``
        (indices): a view of the table when it is held and the leaves are a
        run, else made for these leaves only (a tree's at a time: what the
        exporters read). ``out``: a flat float32 buffer of at least
        :meth:`leaf_angles_room` elements they are made in, the result a
        view of it (the exporters' threads reuse one from tree to tree: a
        fresh array of a tree's angles, 60 MB for a ``paper`` tree over 10
        s, costs more to map and zero than the kernel that fills it);
        default: a fresh array. ValueError when the clip has no leaf angles."""
        lv = np.asarray(leaves, np.int64)
        if self._leaf_angles is not None:
            if lv.size and int(lv[-1]) - int(lv[0]) + 1 == lv.size and bool(np.all(np.diff(lv) == 1)):
                return self._leaf_angles[:, int(lv[0]):int(lv[-1]) + 1]
            if out is None:
                return self._leaf_angles[:, lv]
            return np.take(self._leaf_angles, lv, axis=1, out=shaped(out, (self.n_frames, lv.size, 3)))
        if self.leaf_clip is None:
            raise ValueError("leaf_angles_of: the clip was baked without leaf angles")
        return self.leaf_clip.angles(lv, out=out)

    @property
    def n_frames(self) -> int:
        return int(self.local_quat.shape[0])

    @property
    def times(self) -> F64:
        """(n_frames,) clip time of each frame, s (starting at 0)."""
        return np.arange(self.n_frames) / self.fps

    @property
    def duration_s(self) -> float:
        return (self.n_frames - 1) / self.fps

    def local_rot(self) -> F64:
        """(n_frames, n_branch, 3, 3) local rotation matrices."""
        return quat.to_matrix(self.local_quat)

    def world(self) -> tuple[F64, F64, F64]:
        """Forward kinematics: world rotation (F, n, 3, 3), base (F, n, 3) and
        tip (F, n, 3), m."""
        if self._fk is None:
            self._fk = forward_kinematics(self.model, self.local_rot())
        return self._fk

    def world_of(self, lo: int, hi: int) -> tuple[F64, F64, F64]:
        """Forward kinematics of the branches ``lo:hi`` only (whole trees of
        the forest layout: every parent inside the range): world rotation
        (F, k, 3, 3), base and tip (F, k, 3). A forest's exporter works tree
        by tree with this instead of holding :meth:`world` of every tree; the
        last :data:`FK_KEPT` ranges asked for are kept (threads may ask for
        theirs at once)."""
        if self._fk is not None or (lo == 0 and hi == self.model.n_branch):
            rot, pos, tip = self.world()
            return rot[:, lo:hi], pos[:, lo:hi], tip[:, lo:hi]
        with self._fk_lock:
            got = self._fk_part.get((lo, hi))
        if got is not None:
            return got
        m = self.model
        par = m.branch_parent[lo:hi].astype(np.int64) - lo
        if (par[m.branch_parent[lo:hi] >= 0] < 0).any():
            raise ValueError(f"world_of: branches {lo}:{hi} are not whole trees")
        out = _fk_quaternions(par, m.branch_attach[lo:hi], m.branch_length[lo:hi], self.local_quat[:, lo:hi])
        with self._fk_lock:
            self._fk_part[(lo, hi)] = out
            while len(self._fk_part) > FK_KEPT:
                del self._fk_part[next(iter(self._fk_part))]  # the oldest
        return out


FK_KEPT = 4
"""Tree ranges whose forward kinematics :meth:`BakedMotion.world_of` keeps."""


def forward_kinematics(model: TreeModel, local: F64) -> tuple[F64, F64, F64]:
    """World rotations, bases and tips (per frame) from local rotations
    (F, n, 3, 3), one depth level at a time."""
    nf, n = local.shape[:2]
    rot = np.empty_like(local)
    pos = np.empty((nf, n, 3))
    par = model.branch_parent
    for d in range(model.n_level):
        s = model.level(d)
        p = par[s]
        if d == 0:
            rot[:, s] = local[:, s]
            pos[:, s] = model.branch_attach[s]
        else:
            rot[:, s] = np.einsum("fnij,fnjk->fnik", rot[:, p], local[:, s])
            pos[:, s] = pos[:, p] + np.einsum("fnij,nj->fni", rot[:, p], model.branch_attach[s])
    tip = pos + model.branch_length[None, :, None] * rot[:, :, :, 1]
    return rot, pos, tip


def _fk_quaternions(par: NDArray, attach: F64, length: F64, q: F64) -> tuple[F64, F64, F64]:
    """Forward kinematics of branches with parents ``par`` (-1 for a root;
    parents before children) from their local quaternions (F, n, 4): world
    rotations, bases and tips per frame, each frame's matrices
    (:func:`treesway.export.quat.to_matrix`'s arithmetic) made in a buffer of
    one frame, not all at once."""
    nf, n = q.shape[:2]
    rot = np.empty((nf, n, 3, 3))
    pos = np.empty((nf, n, 3))
    tip = np.empty((nf, n, 3))
    _fk_quat_kernel(np.asarray(par, np.int64), np.ascontiguousarray(attach, np.float64),
                    np.ascontiguousarray(length, np.float64), np.asarray(q, np.float64), rot, pos, tip)
    return rot, pos, tip


_FAST = {"nsz", "arcp", "contract", "afn"}  # as export/quat.py's: the copy below is its text


# export/quat.py's _to_matrix, copied: a jitted function calls only its own file's (numba's
# cache; tests/test_jit_rule.py pins the copy to the original's text)
@njit(cache=True, nogil=True, fastmath=_FAST, error_model="numpy")
def _to_matrix(q, m):  # pragma: no cover - compiled
    for k in range(q.shape[0]):
        inv = 1.0 / math.sqrt(q[k, 0] * q[k, 0] + q[k, 1] * q[k, 1] + q[k, 2] * q[k, 2] + q[k, 3] * q[k, 3])
        x = q[k, 0] * inv
        y = q[k, 1] * inv
        z = q[k, 2] * inv
        w = q[k, 3] * inv
        m[k, 0, 0] = 1 - 2 * (y * y + z * z)
        m[k, 0, 1] = 2 * (x * y - z * w)
        m[k, 0, 2] = 2 * (x * z + y * w)
        m[k, 1, 0] = 2 * (x * y + z * w)
        m[k, 1, 1] = 1 - 2 * (x * x + z * z)
        m[k, 1, 2] = 2 * (y * z - x * w)
        m[k, 2, 0] = 2 * (x * z - y * w)
        m[k, 2, 1] = 2 * (y * z + x * w)
        m[k, 2, 2] = 1 - 2 * (x * x + y * y)


@njit(cache=True, nogil=True)  # the exporters compute trees on threads
def _fk_frame(par, attach, length, local, rot, pos, tip):  # pragma: no cover - compiled
    """One frame of :func:`_fk_quaternions`: ``local`` (n, 3, 3), ``rot`` (n, 3, 3), ``pos``, ``tip`` (n, 3)."""
    for i in range(par.shape[0]):
        p = par[i]
        if p < 0:
            for r in range(3):
                pos[i, r] = attach[i, r]
                for c in range(3):
                    rot[i, r, c] = local[i, r, c]
        else:
            for r in range(3):
                acc = pos[p, r]
                for c in range(3):
                    acc += rot[p, r, c] * attach[i, c]
                    s = 0.0
                    for k in range(3):
                        s += rot[p, r, k] * local[i, k, c]
                    rot[i, r, c] = s
                pos[i, r] = acc
        for r in range(3):
            tip[i, r] = pos[i, r] + length[i] * rot[i, r, 1]


@njit(cache=True, nogil=True)  # the exporters compute trees on threads
def _fk_quat_kernel(par, attach, length, q, rot, pos, tip):  # pragma: no cover - compiled
    local = np.empty((q.shape[1], 3, 3))
    for f in range(q.shape[0]):
        _to_matrix(q[f], local)
        _fk_frame(par, attach, length, local, rot[f], pos[f], tip[f])


def local_rotations(model: TreeModel, rot: F64) -> F64:
    """(n, 3, 3) animated local rotations ``rot[parent].T @ rot[i]`` (roots: ``rot[i]``)
    from world rotations (n, 3, 3)."""
    par = model.branch_parent
    out = rot.copy()
    has = par >= 0
    out[has] = np.einsum("nji,njk->nik", rot[par[has]], rot[has])
    return out


def frame_count(seconds: float, fps: float) -> int:
    """Number of frame *intervals* in a clip of ``seconds`` at ``fps`` (>= 1)."""
    return max(1, int(round(seconds * fps)))


@dataclass(frozen=True)
class BakePlan:
    """The frames a bake records (from :func:`plan`): ``pre`` frames of warm-up
    stepped at ``dt`` s, then clip frames ``-nf_fade .. n`` recorded."""

    n: int
    fps: float
    dt: float
    pre: int
    nf_fade: int
    loop: bool
    leaves: bool

    @property
    def n_recorded(self) -> int:
        return self.n + 1 + self.nf_fade


PLAN_NAMES = ("seconds", "fps", "warmup_s", "loop_fade_s")
"""How :func:`plan`'s errors name its arguments (in Python: the arguments' names)."""
PLAN_FLAGS = ("--seconds", "--fps", "--warmup", "--loop-fade")
"""... and on the command line: the flags (``names=PLAN_FLAGS``)."""


def plan(seconds: float, fps: float, *, warmup_s: float = 5.0, loop: bool = False, loop_fade_s: float = 1.0,
         leaves: bool = True, names: tuple[str, str, str, str] = PLAN_NAMES) -> BakePlan:
    """The checked frame plan of :func:`bake` (its arguments as there);
    errors name the arguments as ``names`` does (seconds, fps, warm-up,
    loop fade)."""
    n_s, n_f, n_w, n_l = names
    seconds = validate.positive(n_s, seconds, "s")
    fps = validate.positive(n_f, fps, "frames/s")
    warmup_s = validate.non_negative(n_w, warmup_s, "s")
    # the command line's bounds (treesway export), for a clip asked for in Python too
    if fps > 1000:
        raise ParameterError(f"{n_f}: got {fps:g}, expected at most 1000 frames/s")
    if seconds * fps < 1:
        raise ParameterError(f"{n_s}: got {seconds:g} s, expected at least one frame interval at {n_f} {fps:g} "
                             f"({1 / fps:.4g} s)")
    n = frame_count(seconds, fps)
    if n + 1 > 1_000_000:
        raise ParameterError(f"{n_s}/{n_f}: {n + 1} frames, expected at most 1000000")
    dt = 1.0 / fps
    nf_fade = 0
    if loop:
        loop_fade_s = validate.positive(n_l, loop_fade_s, "s")
        nf_fade = max(1, int(round(loop_fade_s * fps)))
        if nf_fade > n:
            raise ParameterError(f"{n_l}: got {loop_fade_s:g} s, expected at most the clip length "
                                 f"{n * dt:g} s")
    pre = max(int(round(warmup_s * fps)), nf_fade)
    return BakePlan(n=n, fps=fps, dt=dt, pre=pre, nf_fade=nf_fade, loop=bool(loop), leaves=bool(leaves))


def record(scene, pl: BakePlan, progress: bool = False, on_frame=None) -> tuple[F64, LeafRecord | None]:
    """Step ``scene`` through the plan and record every branch's local
    rotation (n_recorded, n_branch, 4) and, with ``pl.leaves``, what the
    leaves' flutter angles are made of (:class:`LeafRecord`: each frame's
    time and branch gains), as they come (no sign continuity, no loop).
    ``on_frame``: called after each frame stepped."""
    from treesway.progress import bar
    from treesway.scene import warm_up

    model = scene.model
    with_leaves = pl.leaves and model.n_leaf > 0
    warm_up(scene.sim.method, model.n_tree, leaves=with_leaves)  # the kernels first: not counted as progress
    q = np.empty((pl.n_recorded, model.n_branch, 4))
    times = np.empty(pl.n_recorded)
    gain = np.empty((pl.n_recorded, model.n_branch)) if with_leaves else None
    turn = with_leaves and scene.leaves.tilt > 0.0  # the blades turn from the wind across them
    across = np.empty((pl.n_recorded, model.n_branch, 3)) if turn else None
    # (the count holds the warm-up's frames: say so, the result line counts the clip's)
    desc = f"export: baking ({pl.pre} warm-up frames, then the clip's {pl.n + 1})" if pl.pre else "export: baking"
    for j in bar(range(pl.pre + pl.n + 1), desc=desc, unit="frame", enabled=progress):
        if j > 0:
            scene.advance(pl.dt)
            if on_frame is not None:
                on_frame()
        k = j - pl.pre  # clip frame index
        if k < -pl.nf_fade:
            continue
        r = k + pl.nf_fade
        quat.local_quaternions(model.branch_parent, scene.state.rot, out=q[r])
        if gain is not None:
            st = scene.state
            times[r] = st.time
            scene.leaves.gains(st.wind_at, out=gain[r], rot=st.rot, across=across[r] if across is not None else None)
    return q, (LeafRecord(times, gain, scene.leaves.source(), across) if gain is not None else None)


TREES_AT_ONCE = 3
"""Trees whose leaf angles an exporter makes at once, at most (the one it
writes and the next two, :class:`treesway.export.skinned.TreesAhead`)."""


def series_bytes(n_recorded: int, n_branch: int, n_leaf: int = 0, tree_leaves: int = 0,
                 leaf_table: bool = False, tilt: bool = False) -> int:
    """The memory a bake's recorded series take, bytes: per recorded frame
    the rotations (the record and a sign-continuous copy, 2 x 4 doubles a
    branch) and, with ``n_leaf`` leaves, each branch's flutter gain and the
    time (:class:`LeafRecord`; with ``tilt``, the leaves turning from the
    wind, each branch's wind across them too, 3 doubles), with their source
    once (32 bytes a leaf, 64 with ``tilt``);
    then the angles as they are made: every leaf's with ``leaf_table`` (a
    table of them all, ``.npz --leaf-angles``), else those of
    :data:`TREES_AT_ONCE` trees of ``tree_leaves`` leaves (the exporters
    make them tree by tree), 12 bytes a leaf and frame."""
    per_frame = n_branch * 64
    once = 0
    if n_leaf > 0:
        per_frame += n_branch * (32 if tilt else 8) + 8
        per_frame += 12 * (n_leaf if leaf_table else min(n_leaf, TREES_AT_ONCE * tree_leaves))
        once = (64 if tilt else 32) * n_leaf
    return n_recorded * per_frame + once


def settings_of(scene, pl: BakePlan) -> dict:
    """What produced a clip of ``scene`` (for metadata)."""
    from treesway.scene.clip import run_settings

    return run_settings(scene, pl.pre * pl.dt)


def finish(model: TreeModel, pl: BakePlan, q: F64, leaves: LeafRecord | None, start_time: float,
           settings: dict) -> BakedMotion:
    """The clip of recorded frames (:func:`record`): quaternion signs made
    continuous in time and, for a loop, the end cross-faded into the start
    (every step is per branch; the leaves' angles are cross-faded the same
    way when they are made, :class:`LeafClip`)."""
    n, nf_fade = pl.n, pl.nf_fade
    q = quat.make_continuous(q, in_place=q.dtype == np.float64)  # the record is ours: no second copy
    clip_q = q[nf_fade:]
    if pl.loop:
        # clip frame k in [n - nf, n] blends toward recorded frame k - n in [-nf, 0]
        ks = np.arange(n - nf_fade, n + 1)
        w = (ks - (n - nf_fade)) / nf_fade
        src = q[ks - n + nf_fade]
        clip_q[ks] = quat.slerp(clip_q[ks], src, w[:, None])
        clip_q = quat.make_continuous(clip_q)
        # the ends are the same rotation: store the same value (up to the sign
        # that keeps the track continuous; engines do not interpolate across the wrap)
        sign = np.where(np.sum(clip_q[-1] * clip_q[0], axis=-1) < 0, -1.0, 1.0)
        clip_q[-1] = sign[:, None] * clip_q[0]
    clip = LeafClip(leaves, nf_fade, pl.loop) if leaves is not None else None
    return BakedMotion(model, pl.fps, clip_q, None, start_time, loop=pl.loop,
                       loop_fade_s=nf_fade * pl.dt if pl.loop else 0.0, settings=settings, leaf_clip=clip)


def bake(scene, seconds: float, fps: float, *, warmup_s: float = 5.0, loop: bool = False,
         loop_fade_s: float = 1.0, leaves: bool = True, progress: bool = False) -> BakedMotion:
    """Step ``scene`` and record a clip.

    Args:
        scene: a :class:`~treesway.scene.Scene`, stepped in place.
        seconds: clip length, s (> 0); the clip has ``round(seconds * fps) + 1``
            frames, the first at 0 and the last at the (rounded) length.
        fps: frames per second (> 0); the simulation steps one frame at a time
            (it sub-steps inside).
        warmup_s: simulated time before frame 0, s (>= 0), so the clip starts in
            steady sway rather than at rest. Default 5.
        loop: cross-fade the last ``loop_fade_s`` of the clip into its start: for
            ``t`` in the fade the output is the slerp from the simulation at ``t``
            to the simulation at ``t - seconds`` (recorded during the warm-up),
            with a weight that goes linearly from 0 to 1; the last frame then
            equals the first and the motion has no jump. Leaf angles are blended
            linearly with the same weight. Default False.
        loop_fade_s: length of that cross-fade, s (> 0, at most ``seconds``).
            Default 1. The warm-up is extended to at least this.
        leaves: record the leaves' flutter angles. Default True.
        progress: show a tqdm bar. Default False.
    """
    pl = plan(seconds, fps, warmup_s=warmup_s, loop=loop, loop_fade_s=loop_fade_s, leaves=leaves)
    start_time = scene.time + pl.pre * pl.dt
    q, rec = record(scene, pl, progress)
    return finish(scene.model, pl, q, rec, start_time, settings_of(scene, pl))


# ---------------------------------------------------------------------------
# tables
# ---------------------------------------------------------------------------


def npz_bytes(motion: BakedMotion, leaf_angles: bool = False) -> bytes:
    """The .npz table (see ``docs/export.md``), compressed, as bytes; with
    ``leaf_angles``, every leaf's flutter angles too."""
    m = motion.model
    rot, pos, tip = motion.world()
    arrays = {
        "format_version": np.array(NPZ_FORMAT_VERSION),
        "time_s": motion.times,
        "fps": np.array(motion.fps),
        "start_time_s": np.array(motion.start_time_s),
        "loop": np.array(motion.loop),
        "loop_fade_s": np.array(motion.loop_fade_s),
        "branch_parent": m.branch_parent,
        "branch_length_m": m.branch_length,
        "branch_radius_m": m.branch_radius,
        "branch_attach_m": m.branch_attach,
        "branch_rest_local_rot": m.branch_rel_rot,
        "local_quat_xyzw": motion.local_quat.astype(np.float32),
        "world_rot": rot.astype(np.float32),
        "base_m": pos.astype(np.float32),
        "tip_m": tip.astype(np.float32),
        "settings_json": np.array(_json(motion.settings)),
    }
    table = motion.leaf_angles if leaf_angles else None  # made whole here (the file holds every leaf's)
    if table is not None:
        arrays["leaf_branch"] = m.leaf_branch
        arrays["leaf_angles_rad"] = table
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)  # type: ignore[arg-type]
    return buf.getvalue()


def csv_bytes(motion: BakedMotion) -> bytes:
    """The .csv table (one row per frame and branch, see ``docs/export.md``)."""
    m = motion.model
    _, _, tip = motion.world()
    nf, n = motion.n_frames, m.n_branch
    frame = np.repeat(np.arange(nf), n)
    t = np.repeat(motion.times, n)
    branch = np.tile(np.arange(n), nf)
    parent = np.tile(m.branch_parent, nf)
    qq = motion.local_quat.reshape(-1, 4)
    tp = tip.reshape(-1, 3)
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["frame", "time_s", "branch", "parent", "qx", "qy", "qz", "qw", "tip_x_m", "tip_y_m", "tip_z_m"])
    # format in bulk, one block of rows at a time: numpy's formatting loses a
    # Ctrl-C, so check for one between blocks (treesway.signals)
    for r in range(0, frame.size, CSV_BLOCK_ROWS):
        s = slice(r, r + CSV_BLOCK_ROWS)
        cols = [frame[s].astype(str), np.char.mod("%.6f", t[s]), branch[s].astype(str), parent[s].astype(str)]
        cols += [np.char.mod("%.7f", qq[s, c]) for c in range(4)]
        cols += [np.char.mod("%.6f", tp[s, c]) for c in range(3)]
        w.writerows(zip(*cols))
        signals.check()
    return out.getvalue().encode("ascii")


CSV_BLOCK_ROWS = 50_000


def _json(d: dict) -> str:
    import json

    return json.dumps({k: (v if not isinstance(v, float) or math.isfinite(v) else None) for k, v in d.items()})
