"""Plain, branch-by-branch reference versions of the dynamics kernels.

Slow and easy to read: recursion over children instead of flat passes,
numpy 3x3 algebra instead of written-out loops. The tests check that the
compiled kernels (``kernels.py``) agree with these on seeded random trees.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from treesway.model import TreeModel

F64 = NDArray[np.float64]

__all__ = ["accumulate", "aero_frame", "children_lists", "own_force", "propagate", "propagator_expm", "swing_matrix"]


def children_lists(model: TreeModel) -> list[list[int]]:
    ch: list[list[int]] = [[] for _ in range(model.n_branch)]
    for i, p in enumerate(model.branch_parent):
        if p >= 0:
            ch[int(p)].append(i)
    return ch


def swing_matrix(ux: float, uz: float, length: float) -> F64:
    """Rotation taking +Y to the deflected axis, by axis-angle (a different
    construction from the kernel's, same rotation): the swing angles are
    ``atan(u / L)`` (Eq. 6)."""
    t = np.array([ux, length, uz]) / math.sqrt(ux * ux + length * length + uz * uz)
    y = np.array([0.0, 1.0, 0.0])
    axis = np.cross(y, t)
    s = np.linalg.norm(axis)
    if s < 1e-15:
        return np.eye(3)
    axis /= s
    angle = math.atan2(s, t[1])
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def accumulate(model: TreeModel, u: F64) -> tuple[F64, F64, F64]:
    """Fig. 5 by recursion from each root: world rotation, base and tip of each branch."""
    n = model.n_branch
    rot = np.zeros((n, 3, 3))
    pos = np.zeros((n, 3))
    tip = np.zeros((n, 3))
    ch = children_lists(model)

    def visit(i: int, parent_rot: F64, parent_pos: F64) -> None:
        pre = parent_rot @ model.branch_rel_rot[i]
        pos[i] = parent_pos + parent_rot @ model.branch_attach[i]
        rot[i] = pre @ swing_matrix(u[i, 0], u[i, 1], model.branch_length[i])
        tip[i] = pos[i] + model.branch_length[i] * rot[i][:, 1]
        for c in ch[i]:
            visit(c, rot[i], pos[i])

    for r in model.roots:
        visit(int(r), np.eye(3), np.zeros(3))
    return rot, pos, tip


def propagate(model: TreeModel, external: F64) -> F64:
    """Eq. 19 by recursion: the load a branch carries is its own external
    force plus the loads its children carry."""
    ch = children_lists(model)
    out = np.zeros_like(external)

    def carried(i: int) -> F64:
        out[i] = external[i] + sum((carried(c) for c in ch[i]), np.zeros(3))
        return out[i]

    for r in model.roots:
        carried(int(r))
    return out


# ---------------------------------------------------------------------------
# one aero frame, branch by branch
# ---------------------------------------------------------------------------


def propagator_expm(k: float, m: float, c: float, h: float) -> F64:
    """The exact sub-step of ``m u'' + c u' + k u = f`` (f held) by a matrix
    exponential of the augmented system ``d/dt (u, v, f) = A (u, v, f)``:
    ``(a, b, B_u, c, d, B_v)`` as a (2, 3) matrix acting on ``(u0, v0, f)``."""
    from scipy.linalg import expm

    a = np.array([[0.0, 1.0, 0.0], [-k / m, -c / m, 1.0 / m], [0.0, 0.0, 0.0]])
    return expm(a * h)[:2]


def _table(tab: F64, s: float) -> float:
    return float(np.interp(s, np.linspace(-1.0, 1.0, tab.size), tab))


def own_force(packed, i: int, rot: F64, ex: F64, ez: F64, v: F64, wind: F64,
              force_ext: F64) -> tuple[F64, F64, F64]:
    """Branch ``i``'s external load (N), its bare-wood drag, and the (3, 3)
    linear map ``M`` of the relative air velocity ``r`` that gives its bending
    load ``planes + wood / 2`` at the present ``r`` (symmetric drag part,
    antisymmetric lift part): Eqs. 11-15 on each of its planes and a cylinder's
    drag on its wood, in the air velocity relative to its own tip
    (``wind - ex v_x - ez v_z``), plus ``force_ext``."""
    br, pl, prm = packed.branches, packed.planes, packed.params
    r = wind - ex * v[0] - ez * v[1]
    axis = rot[:, 1]
    p = r - np.dot(r, axis) * axis
    wood = br.wood_coef[i] * np.linalg.norm(p) * p
    load = wood + force_ext
    m_map = 0.5 * br.wood_coef[i] * np.linalg.norm(p) * (np.eye(3) - np.outer(axis, axis))
    speed = float(np.linalg.norm(r))
    if speed > 1e-9:
        w_hat = r / speed
        q0 = 0.5 * prm.rho * speed**2
        if speed > prm.reconfig_speed:
            q0 *= (speed / prm.reconfig_speed) ** prm.vogel
        for j in range(br.plane_start[i], br.plane_start[i + 1]):
            n = rot @ pl.normal[j]
            s = float(np.clip(np.dot(n, w_hat), -1.0, 1.0))
            drag = q0 * pl.area[j] * _table(prm.cd, s) * w_hat
            lift = q0 * pl.area[j] * (_table(prm.cl_cos, s) if prm.lift else 0.0) * (n - s * w_hat)
            load = load + drag + lift
            m_map += np.linalg.norm(drag) / speed * np.eye(3) + (np.outer(lift, r) - np.outer(r, lift)) / speed**2
    return load, wood, m_map


def aero_frame(sim, dt: float):
    """One frame of the aero method from ``sim.state`` (not changed),
    branch by branch: the plain version of ``kernels.aero_frame`` with the
    sub-steps of ``sim.substeps``, the oscillator advanced by
    :func:`propagator_expm` and the velocity dependence of the branch's own
    force by the frozen map of :func:`own_force` (3 x 3 matrices projected,
    where the kernel uses scalars). Returns the new state (one tree)."""
    model, packed, wind = sim.model, sim.packed, sim.wind
    assert model.n_tree == 1
    st = sim.state.copy()
    n_sub, h = sim.substeps(dt)
    t0 = st.time
    w0 = wind.sample(st.tip, t0)
    w1 = wind.sample(st.tip, t0 + dt)
    parent = model.branch_parent
    for k in range(n_sub):
        w = w0 + (k + 0.5) / n_sub * (w1 - w0)
        own = np.zeros((model.n_branch, 3))
        jac = np.zeros((model.n_branch, 2, 2))
        for i in range(model.n_branch):
            e = np.stack([st.ex[i], st.ez[i]], axis=1)  # (3, 2) bending axes
            own[i], st.wood[i], m_map = own_force(packed, i, st.rot[i], st.ex[i], st.ez[i], st.v[i], w[i],
                                                  st.force_ext[i])
            jac[i] = -e.T @ m_map @ e  # r = w - E v
        st.load[:] = own
        st.wind_at[:] = w
        carried = propagate(model, own)
        for i in range(model.n_branch):
            if packed.params.fixed_roots and parent[i] < 0:
                continue
            e = np.stack([st.ex[i], st.ez[i]], axis=1)
            f0 = e.T @ (carried[i] - 0.5 * st.wood[i])
            prop = propagator_expm(model.branch_stiffness[i], model.branch_eff_mass[i], model.branch_damping[i], h)
            a, b, bu = prop[0]
            c_, d, bv = prop[1]
            u0, v0, J = st.u[i].copy(), st.v[i].copy(), jac[i]
            # f = f0 + J ((u1 - u0) / h - v0): solve for u1 - u0, then v1
            fw = f0 - J @ v0
            du = np.linalg.solve(np.eye(2) - bu / h * J, (a - 1) * u0 + b * v0 + bu * fw)
            st.u[i] = u0 + du
            st.v[i] = c_ * u0 + d * v0 + bv * (fw + J @ du / h)
        st.rot[:], st.pos[:], st.tip[:] = accumulate(model, st.u)
        for i in range(model.n_branch):  # pre-swing axes: parent's frame times the rest rotation
            pre = model.branch_rel_rot[i] if parent[i] < 0 else st.rot[parent[i]] @ model.branch_rel_rot[i]
            st.ex[i], st.ez[i] = pre[:, 0], pre[:, 2]
    st.time = t0 + dt
    return st
