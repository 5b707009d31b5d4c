"""Measurements on a simulation run shared by ``simulate`` and ``analyze``."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]


def wind_axes(direction: F64) -> F64:
    """(3, 3) rows: downwind (horizontal mean-wind direction), crosswind
    (horizontal, perpendicular: up x downwind), vertical."""
    d = np.asarray(direction, np.float64).copy()
    d[1] = 0.0
    d /= np.linalg.norm(d)
    up = np.array([0.0, 1.0, 0.0])
    return np.stack([d, np.cross(up, d), up])


def axis_rms(tips: F64, direction: F64) -> dict[str, float]:
    """RMS of tip displacement about each tip's mean, per axis, averaged over tips.

    ``tips``: (n_frames, n_tips, 3) world positions after the warm-up.
    Returns ``rms_downwind_m``, ``rms_crosswind_m``, ``rms_vertical_m`` and
    ``rms_total_m`` (root of the sum of the three squares). Per axis, the RMS
    is ``sqrt(mean over tips and frames of (x - mean_t x)^2)``.
    """
    dev = tips - tips.mean(axis=0, keepdims=True)
    proj = dev @ wind_axes(direction).T  # (frames, tips, 3)
    ms = np.mean(proj**2, axis=(0, 1))
    r = np.sqrt(ms)
    return {
        "rms_downwind_m": float(r[0]),
        "rms_crosswind_m": float(r[1]),
        "rms_vertical_m": float(r[2]),
        "rms_total_m": float(np.sqrt(ms.sum())),
    }
