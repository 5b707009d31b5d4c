"""Wind data for live engine wind: the physics treesway computes per branch
and per leaf-cluster plane, as plain JSON-ready lists (see ``docs/export.md``,
"Wind data"). Written to the glTF ``extras`` (each tree node's
``extras.treesway_wind``) and next to VAT output (``NAME_wind.json``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

WIND_FORMAT_VERSION = 1


def _r(a, digits: int = 5) -> list:
    """Rounded to ``digits`` decimals (positions: 10 um; unit vectors: 1e-5)."""
    return np.round(np.asarray(a, np.float64), digits).tolist()


def _sig(a, digits: int = 6) -> list:
    """Rounded to ``digits`` significant digits."""
    a = np.asarray(a, np.float64)
    mag = np.floor(np.log10(np.where(a != 0, np.abs(a), 1.0)))
    return [round(v, int(d)) for v, d in zip(a.tolist(), (digits - 1 - mag).tolist())]


def wind_data(model, branches: NDArray[np.integer], joint_of: NDArray[np.integer] | None = None) -> dict:
    """The wind data of one tree (its ``branches``, model indices, sorted).
    ``joint_of``: (n_branch,) the joint (or VAT piece) each branch is bound
    to, written as ``joint``. Indices in the output (``parent``,
    ``plane_branch``) count within the tree: entry ``k`` is ``branches[k]``."""
    b = np.asarray(branches, np.int64)
    local = np.full(model.n_branch, -1, np.int64)
    local[b] = np.arange(b.size)
    par = model.branch_parent[b]
    parent = np.where(par >= 0, local[np.maximum(par, 0)], -1)
    planes = np.flatnonzero(np.isin(model.plane_branch, b))
    pb = model.plane_branch[planes]
    normal_world = np.einsum("nij,nj->ni", model.branch_frame[pb], model.plane_normal[planes])
    out: dict = {
        "format_version": WIND_FORMAT_VERSION,
        "units": "SI: m, kg, s, N; Y up; rotations about each branch's base (pivot)",
        "n_branch": int(b.size),
        "branch": {
            "model_index": b.tolist(),
            "parent": parent.tolist(),
            "pivot_m": _r(model.branch_base[b]),
            "axis": _r(model.branch_frame[b][:, :, 1]),
            "length_m": _sig(model.branch_length[b]),
            "radius_m": _sig(model.branch_radius[b]),
            "stiffness_n_m": _sig(model.branch_stiffness[b]),
            "effective_mass_kg": _sig(model.branch_eff_mass[b]),
            "natural_frequency_hz": _sig(model.branch_frequency_hz[b]),
            "damping_n_s_m": _sig(model.branch_damping[b]),
            "damping_ratio": float(model.materials.damping_ratio),
        },
        "plane": {
            "branch": local[pb].tolist(),
            "area_m2": _sig(model.plane_area[planes]),
            "normal_local": _r(model.plane_normal[planes]),
            "normal_world": _r(normal_world),
        },
    }
    if joint_of is not None:
        out["branch"]["joint"] = np.asarray(joint_of)[b].tolist()
    return out
