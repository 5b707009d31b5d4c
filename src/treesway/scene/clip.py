"""A clip: a scene's transforms recorded frame by frame, as numpy arrays.

:meth:`treesway.scene.Scene.bake` steps a scene at a fixed frame rate and keeps,
for every frame, the world transform and tip of every branch (and, if asked,
of every leaf)::

    clip = scene.bake(seconds=10, fps=30)
    clip.branch_matrices.shape      # (301, n_branch, 4, 4) float32
    f, psd = clip.tip_spectrum()    # Hz, m^2/Hz per wind axis

The frame convention is the exporter's (:func:`treesway.export.motion.bake`):
a clip of ``seconds`` at ``fps`` has ``round(seconds * fps) + 1`` frames, the
first at the scene's time when the recording starts (after the warm-up), the
last at the rounded length. Unlike the exporter's bake, which keeps local
rotations as quaternions for keyframes, a clip keeps the world transforms the
renderer would draw, exactly as the simulation produced them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from treesway import validate
from treesway.measure import wind_axes
from treesway.model import TreeModel
from treesway.validate import ParameterError

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]

MAX_CLIP_BYTES = 4 * 1024**3
"""Largest clip :func:`record` makes, bytes (all arrays together)."""

AXES = ("downwind", "crosswind", "vertical")
"""The wind axes of :meth:`Clip.tip_displacement` and :meth:`Clip.tip_spectrum`, in order."""


@dataclass
class Clip:
    """A recorded clip of ``n_frames`` frames, ``1 / fps`` s apart.

    Attributes:
        model: the tree (or forest) that was simulated.
        fps: frames per second, 1/s.
        times: (n_frames,) simulation time of each frame, s.
        branch_matrices: (n_frames, n_branch, 4, 4) float32 world-from-branch-local
            transforms (column vectors, the base of the branch at the origin
            of its local frame, its axis along local +Y), as
            :meth:`treesway.scene.Scene.branch_matrices` returns them.
        tips: (n_frames, n_branch, 3) float64 world position of every branch
            tip, m.
        leaf_matrices: (n_frames, n_leaf, 4, 4) float32 world transforms of the
            leaves, or None when the leaves were not recorded.
        wind_direction: (3,) unit vector of the mean wind (toward), in the world.
        settings: what produced the clip (tree, method, wind, seed).
    """

    model: TreeModel
    fps: float
    times: F64
    branch_matrices: F32
    tips: F64
    leaf_matrices: F32 | None
    wind_direction: F64
    settings: dict

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return int(self.times.shape[0])

    @property
    def duration_s(self) -> float:
        """Time from the first frame to the last, s."""
        return (self.n_frames - 1) / self.fps

    @property
    def terminal(self) -> NDArray[np.int64]:
        """Indices of the terminal branches (those without children)."""
        return np.asarray(self.model.terminal, np.int64)

    def tip_displacement(self, terminal_only: bool = True) -> F64:
        """(n_frames, n_tips, 3) tip positions minus each tip's mean over the
        clip, m, projected on (downwind, crosswind, vertical) (see :data:`AXES`).

        Args:
            terminal_only: only the terminal branches' tips (the ones that
                carry leaves). Default True; False gives every branch.
        """
        tips = self.tips[:, self.terminal] if terminal_only else self.tips
        return (tips - tips.mean(axis=0)) @ wind_axes(self.wind_direction).T

    def tip_rms(self) -> dict[str, float]:
        """RMS of the terminal tips' displacement about their means, m, per
        wind axis (``downwind``, ``crosswind``, ``vertical``) and in all
        (``total``: the root of the sum of the three squares)."""
        d = self.tip_displacement()
        rms = np.sqrt(np.mean(d * d, axis=(0, 1)))
        out = {a: float(v) for a, v in zip(AXES, rms)}
        out["total"] = float(np.sqrt(np.sum(rms * rms)))
        return out

    def tip_spectrum(self, nperseg: int = 256) -> tuple[F64, F64]:
        """Power spectrum of the terminal tips' displacement per wind axis.

        Welch's method (Hann window, linear detrend, 50 % overlap, see
        :func:`treesway.noise.welch_spectrum`) on each tip's displacement,
        averaged over the tips.

        Args:
            nperseg: samples per Welch segment (at most the clip's frames).
                Default 256: at 30 fps a resolution of about 0.12 Hz.

        Returns:
            ``(f, psd)``: ``f`` (n_f,) frequencies, Hz, from 0 to fps / 2; ``psd``
            (3, n_f) one-sided power spectral density, m^2/Hz, for downwind,
            crosswind and vertical (:data:`AXES`).
        """
        from treesway.noise import welch_spectrum

        n = validate.integer("nperseg", nperseg, min=8)
        if self.n_frames < 8:
            raise ParameterError(f"tip spectrum: the clip has {self.n_frames} frames, expected at least 8")
        d = self.tip_displacement()
        f = np.empty(0)
        rows = []
        for a in range(3):
            f, p = welch_spectrum(d[:, :, a].T, fs=self.fps, nperseg=min(n, self.n_frames))
            rows.append(p)
        return f, np.stack(rows)


def frame_count(seconds: float, fps: float) -> int:
    """Number of frame intervals of a clip (>= 1); the clip has one frame more."""
    return max(1, int(round(seconds * fps)))


def record(scene, seconds: float, fps: float, warmup_s: float = 0.0, leaves: bool = False) -> Clip:
    """Step ``scene`` in place and record a :class:`Clip` (see
    :meth:`treesway.scene.Scene.bake`, which calls this)."""
    seconds = validate.positive("seconds", seconds, "s")
    fps = validate.number("fps", fps, min=0.0, min_inclusive=False, max=1000.0, unit="frames/s")
    warmup_s = validate.non_negative("warmup_s", warmup_s, "s")
    model = scene.model
    n = frame_count(seconds, fps) + 1
    with_leaves = bool(leaves) and model.n_leaf > 0
    per_frame = model.n_branch * (64 + 24) + (model.n_leaf * 64 if with_leaves else 0) + 8
    if n * per_frame > MAX_CLIP_BYTES:
        raise ParameterError(f"bake: {n} frames of {model.n_branch} branches"
                             f"{f' and {model.n_leaf} leaves' if with_leaves else ''} need "
                             f"{n * per_frame / 1024**3:.1f} GiB, expected at most "
                             f"{MAX_CLIP_BYTES / 1024**3:.0f} GiB (fewer seconds, a lower fps or leaves=False)")
    dt = 1.0 / fps
    for _ in range(int(round(warmup_s * fps))):
        scene.advance(dt)
    times = np.empty(n)
    mats = np.empty((n, model.n_branch, 4, 4), np.float32)
    tips = np.empty((n, model.n_branch, 3))
    leaf = np.empty((n, model.n_leaf, 4, 4), np.float32) if with_leaves else None
    for k in range(n):
        if k:
            scene.advance(dt)
        times[k] = scene.time
        mats[k] = scene.branch_matrices()
        tips[k] = scene.state.tip
        if leaf is not None:
            scene.leaf_matrices(out=leaf[k])
    wind = scene.wind.params
    return Clip(model=model, fps=fps, times=times, branch_matrices=mats, tips=tips, leaf_matrices=leaf,
                wind_direction=np.asarray(wind.direction, np.float64), settings=run_settings(scene, warmup_s))


def run_settings(scene, warmup_s: float) -> dict:
    """What produced a clip of ``scene`` (its metadata's ``settings``): the
    tree, method and model, the trunk, the wind (its model, speed,
    direction, the turbulence it blows with -- see
    :func:`treesway.wind.turbulence_used` -- and its gusts), contact, the
    seed and the warm-up, s."""
    from treesway.wind import turbulence_used

    wind = scene.wind.params
    turbulence, beta, intensity = turbulence_used(wind)
    prm = scene.sim.params
    return {"tree": scene.model.name, "method": scene.sim.method, "model": prm.model,
            "fix_roots": bool(prm.fix_roots), "wind_model": wind.model, "wind_speed_m_s": wind.speed,
            "wind_direction_deg": wind.direction_deg, "turbulence_m_s": turbulence, "beta": beta,
            "intensity": intensity, "gust": wind.gust, "gust_direction_deg": wind.gust_direction_deg,
            "collisions": bool(prm.collisions), "seed": scene.seed, "warmup_s": warmup_s}
