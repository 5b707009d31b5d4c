"""The kernels' inputs, packed once per model and parameter set.

``pack(model, params)`` gathers the static arrays into the named groups of
:mod:`treesway.dynamics.kernels` (``Branches``, ``Planes``, ``Params``); the Simulator
keeps them as ``Simulator.packed`` so that tests and tools can call single
kernels with exactly what the Simulator uses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from treesway.dynamics import kernels
from treesway.dynamics.coefficients import Coefficients
from treesway.model import TreeModel, stem_links
from treesway.trees.modes import body_inertia, joint_axes
from treesway.trees.species import SPECIES
from treesway.wind import WindField

from .params import BEND_CLAMP, BEND_STIFFENING_C, DynamicsParams

F64 = NDArray[np.float64]
I32 = NDArray[np.int32]


@dataclass(frozen=True)
class Packed:
    """Static kernel inputs of one Simulator.

    Attributes:
        branches: :class:`treesway.dynamics.kernels.Branches`.
        planes: :class:`treesway.dynamics.kernels.Planes`, sorted by branch.
        params: :class:`treesway.dynamics.kernels.Params`.
        plane_order: (n_plane,) int32, packed plane ``j`` is the model's plane
            ``plane_order[j]``.
        bodies: :class:`treesway.dynamics.kernels.Bodies` for the ``full``
            model; None for the paper's.
        body_inertia: (n, 6, 6) each branch's body inertia about its base
            (:func:`treesway.trees.modes.body_inertia`) for the ``full``
            model's factors; None for the paper's.
    """

    branches: kernels.Branches
    planes: kernels.Planes
    params: kernels.Params
    plane_order: I32
    bodies: kernels.Bodies | None = None
    body_inertia: F64 | None = None


def wood_coefficient(model: TreeModel, wood_drag_cd: float, air_density: float) -> F64:
    """(n,) bare-wood drag coefficient ``1/2 rho C_D (2 r) L`` (a cylinder across the flow), kg/m; a
    reduced skeleton's branch adds its pruned twigs' frontal area (``model.lump``)."""
    area = 2.0 * model.branch_radius * model.branch_length
    if model.lump is not None:
        area = area + model.lump.wood_area
    return 0.5 * air_density * wood_drag_cd * area


def ground_swing_limit(model: TreeModel, limit_deg: float, ground_margin: float) -> F64:
    """(n_tree,) largest swing of each tree's root, radians (the ground rule,
    docs/physics.md): ``limit_deg``, and at most ``ground_margin`` times the
    tilt at which the rest tree, tilted rigidly about its root's base toward
    its lowest side, would touch the ground (the horizontal plane through the
    root's base)."""
    t = model.branch_tree
    root_base = model.branch_base[model.tree_branch_start[:-1]]  # each tree's first branch is its root
    pts = np.concatenate([model.branch_base, model.branch_tip]) - np.concatenate([root_base[t], root_base[t]])
    tree = np.concatenate([t, t])
    reach = np.hypot(pts[:, 0], pts[:, 2])
    ok = reach > 1e-9
    tilt = np.full(model.n_tree, np.pi / 2)
    np.minimum.at(tilt, tree[ok], np.arctan2(np.maximum(pts[ok, 1], 0.0), reach[ok]))
    return np.minimum(np.radians(limit_deg), ground_margin * tilt)


def lift_over_cos(coefficients: Coefficients, n: int | None = None) -> tuple[F64, F64]:
    """The kernels' tables: ``C_D(s)`` and ``C_L(s) / cos(alpha)`` sampled
    uniformly in ``s = sin(alpha)`` over [-1, 1] (the lift is
    ``q S (C_L / cos alpha) (N - s W_hat)``, Eq. 13, with no division in the
    kernel); face-on (``s = +-1``, ``cos = 0``) the ratio is extrapolated from
    its neighbours."""
    cl, cd = coefficients.tables()
    s = np.linspace(-1.0, 1.0, cl.size)
    cos = np.sqrt(np.maximum(1.0 - s * s, 0.0))
    ratio = np.divide(cl, cos, out=np.zeros_like(cl), where=cos > 0)
    ratio[0] = 2.0 * ratio[1] - ratio[2]
    ratio[-1] = 2.0 * ratio[-2] - ratio[-3]
    return np.ascontiguousarray(cd, np.float64), np.ascontiguousarray(ratio, np.float64)


def pack_branches(model: TreeModel, wood_drag_cd: float = 0.0, air_density: float = 0.0,
                  swing_limit: F64 | None = None) -> kernels.Branches:
    """The model's branch arrays as the kernels take them (``plane_start``
    indexes the planes sorted by branch, as :func:`pack` sorts them;
    ``swing_limit`` (n_tree,) radians, default none)."""
    plane_start = np.searchsorted(np.sort(model.plane_branch), np.arange(model.n_branch + 1)).astype(np.int32)
    limit = np.full(model.n_branch, np.inf)
    if swing_limit is not None:
        roots = model.tree_branch_start[:-1]
        limit[roots] = model.branch_length[roots] * np.tan(np.minimum(swing_limit, np.radians(89.0)))
    return kernels.Branches(
        parent=model.branch_parent, rel_rot=model.branch_rel_rot, attach=model.branch_attach,
        length=model.branch_length, stiffness=model.branch_stiffness,
        wood_coef=wood_coefficient(model, wood_drag_cd, air_density), swing_limit=limit,
        plane_start=plane_start, tree_start=model.tree_branch_start, held=stem_links(model))


def pack(model: TreeModel, params: DynamicsParams) -> Packed:
    params = params.validated()  # model and fix_roots filled in
    order = np.argsort(model.plane_branch, kind="stable").astype(np.int32)
    planes = kernels.Planes(area=np.ascontiguousarray(model.plane_area[order]),
                            normal=np.ascontiguousarray(model.plane_normal[order]))
    cd, cl_cos = lift_over_cos(params.coefficients)
    kp = kernels.Params(rho=float(params.air_density), lift=bool(params.lift),
                        reconfig_speed=float(params.reconfig_speed), vogel=float(params.vogel_exponent),
                        fixed_roots=bool(params.fix_roots), cd=cd, cl_cos=cl_cos, **bend_params(params))
    limit = ground_swing_limit(model, params.trunk_swing_limit_deg, params.ground_margin)
    branches = pack_branches(model, params.wood_drag_cd, params.air_density, limit)
    return Packed(branches=branches, planes=planes, params=kp, plane_order=order,
                  bodies=pack_bodies(model, params, order) if params.model == "full" else None,
                  body_inertia=np.ascontiguousarray(body_inertia(model)) if params.model == "full" else None)


def bend_params(params: DynamicsParams) -> dict[str, float]:
    """The kernels' stiffening scalars (:class:`treesway.dynamics.kernels.Params`):
    ``bend_c`` (0: a linear spring: the ``paper`` model, or ``stiffening``
    off), ``bend_isb = 1 / theta_b^2`` and the clamp's ``bend_s_max``."""
    if params.model != "full" or not params.stiffening:
        return {"bend_c": 0.0, "bend_isb": 0.0, "bend_s_max": math.inf}
    tb = math.radians(params.bend_limit_deg)
    return {"bend_c": BEND_STIFFENING_C, "bend_isb": 1.0 / (tb * tb), "bend_s_max": (BEND_CLAMP * tb) ** 2}


def crown_reconfiguration(model: TreeModel, params: DynamicsParams) -> F64:
    """(n_tree, 2) ``(V_r, v)`` of each tree's crown reconfiguration in the
    ``full`` model: its species' (:attr:`treesway.trees.species.Species.reconfiguration`,
    by ``tree_name``, ``-leafless`` or not), else ``params.reconfig_speed``
    and ``params.vogel_exponent``."""
    out = np.empty((model.n_tree, 2))
    for t, name in enumerate(model.tree_name):
        sp = SPECIES.get(str(name).removesuffix("-leafless"))
        out[t] = sp.reconfiguration if sp is not None else (params.reconfig_speed, params.vogel_exponent)
    return out


def pack_bodies(model: TreeModel, params: DynamicsParams | None = None, order: I32 | None = None) -> kernels.Bodies:
    """The ``full`` model's static inputs: each branch's joint axes at rest
    (:mod:`treesway.trees.modes`, the same as the eigen-solve's), its base
    relative to its parent's, stiffness, damping and inverse length;
    each plane's normal in the world at rest (planes in ``order``, as
    :func:`pack` sorts them) and each branch's crown reconfiguration
    (:func:`crown_reconfiguration`)."""
    params = (params or DynamicsParams()).validated()
    if order is None:
        order = np.argsort(model.plane_branch, kind="stable").astype(np.int32)
    par = model.branch_parent
    rvec = np.zeros((model.n_branch, 3))
    has = par >= 0
    rvec[has] = model.branch_base[has] - model.branch_base[par[has]]
    pb = model.plane_branch[order]
    normal = np.einsum("mij,mj->mi", model.branch_frame[pb], model.plane_normal[order])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)
    rc = crown_reconfiguration(model, params)[model.branch_tree]
    joint = np.stack([model.branch_stiffness, model.branch_damping, 1.0 / rc[:, 0] ** 2, 0.5 * rc[:, 1],
                      1.0 / model.branch_length], axis=1)
    tree_rc = crown_reconfiguration(model, params)
    speed = np.arange(kernels.RT) * kernels.RT_DV
    rtab = (1.0 + (speed[None, :] / tree_rc[:, :1]) ** 2) ** (0.5 * tree_rc[:, 1:])
    return kernels.Bodies(axes=np.ascontiguousarray(joint_axes(model)), rvec=rvec,
                          joint=np.ascontiguousarray(joint), normal=np.ascontiguousarray(normal),
                          rtab=np.ascontiguousarray(rtab))


def wind_frame(field: WindField, t0: float, t1: float) -> kernels.Wind:
    """The wind of a frame from ``t0`` to ``t1`` s as the kernels take it.
    The mean winds are always fresh writable copies: ``mean_at`` returns a
    read-only array without gusts and a new one with them, and numba would
    compile the kernels once more for the other type (inside a timed run)."""
    return kernels.Wind(tex=field.textures, shift=field.shift, texel=float(field.texel),
                        mean0=np.array(field.mean_at(t0), np.float64),
                        mean1=np.array(field.mean_at(t1), np.float64), model=int(field.model), box=field.box_lookup,
                        offsets=field.offsets, gust=field.gust_table, atm=field.atm)
