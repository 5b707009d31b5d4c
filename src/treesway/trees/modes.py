"""Whole-tree modes: the linearised tree as a chain of rigid branches on springs.

Each branch ``i`` turns about its base by its two bending coordinates
``q_i = (u_x, u_z)`` (the tip displacement along its rest bending axes
``e_x, e_z``, the kernels' ``u``): turning it by ``du`` along ``e`` moves a
point ``x`` of its subtree by ``w_e x (x - base_i) du`` with the joint axis
``w_e = (a_i x e) / L_i`` (``a_i`` its axis; the contacts' J map). A body --
the branch's wood (a rod from base to tip) and its leaves (points) -- moves
with its own joint and every ancestor's, so the kinetic energy
``1/2 q'^T M q'`` couples each branch with its ancestors, while the springs
``k_i`` (Eq. 4) stay on the diagonal of ``K``:

    M = sum_i Phi_i^T I_i Phi_i,   K = diag(k_i, k_i)

with ``I_i`` body ``i``'s spatial inertia about its base (6 x 6, coordinates
angular velocity, then the velocity of the base point) and ``Phi_i`` (6 x
n_dof) the map from ``q'`` to body ``i``'s spatial velocity. The
eigenproblem ``K phi = omega^2 M phi`` (``scipy.linalg.eigh``) gives the
whole tree's natural frequencies: the reference for the ``full`` dynamics,
which advance the same ``M`` and ``K`` (docs/physics.md §3).

The diagonal ``M_ii`` is a branch's effective tip mass with everything it
carries held rigid: the model's ``branch_eff_mass`` up to its isotropic
approximation (it takes a point's whole distance from the base, ``M_ii``
the part perpendicular to the joint axis).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from treesway.model import ROW_CHUNK, Lump, TreeModel, stem_links
from treesway.validate import ParameterError

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

__all__ = ["PointMechanics", "articulated_inertia", "body_inertia", "body_moments", "joint_axes", "mass_matrix",
           "point_mechanics", "whole_tree_modes"]


def _skew(v: F64) -> F64:
    """(..., 3, 3) cross-product matrices: ``_skew(a) @ b == cross(a, b)``."""
    z = np.zeros(v.shape[:-1])
    return np.stack([np.stack([z, -v[..., 2], v[..., 1]], -1),
                     np.stack([v[..., 2], z, -v[..., 0]], -1),
                     np.stack([-v[..., 1], v[..., 0], z], -1)], -2)


def body_moments(model: TreeModel) -> tuple[F64, F64, F64]:
    """Mass (n,) kg, first moment (n, 3) kg m and second moment (n, 3, 3)
    kg m^2 (``sum m d d^T``) of each branch's own body about its base, rest
    pose, world axes: its wood as a thin rod along the axis, its leaves as
    points at their petiole bases (each tree's leaves with the mass per area
    its own species gave them: ``branch_leaf_mass``; a forest's
    ``materials`` are its first tree's)."""
    a = model.branch_frame[:, :, 1]
    L = model.branch_length
    mw = model.branch_mass
    mass = mw.copy()
    first = (mw * L / 2.0)[:, None] * a
    second = (mw * L**2 / 3.0)[:, None, None] * (a[:, :, None] * a[:, None, :])
    if model.n_leaf:
        lb = model.leaf_branch
        if model.n_tree == 1:
            lm = model.materials.leaf_mass_per_area_kg_m2 * model.leaf_area
        else:  # each branch's leaves carry the mass its tree's materials gave them
            area = np.bincount(lb, weights=model.leaf_area, minlength=model.n_branch)
            per_area = np.divide(model.branch_leaf_mass, area, out=np.zeros_like(area), where=area > 0)
            lm = per_area[lb] * model.leaf_area
        np.add.at(mass, lb, lm)
        for c0 in range(0, lb.shape[0], ROW_CHUNK):  # a chunk at a time, in order: the same sums
            b_, m_ = lb[c0:c0 + ROW_CHUNK], lm[c0:c0 + ROW_CHUNK]
            d = np.einsum("nij,nj->ni", model.branch_frame[b_], model.leaf_offset[c0:c0 + ROW_CHUNK])
            np.add.at(first, b_, m_[:, None] * d)
            np.add.at(second, b_, m_[:, None, None] * (d[:, :, None] * d[:, None, :]))
    if model.lump is not None:  # a reduced skeleton: the pruned twigs' wood it carries
        mass += model.lump.mass
        first += model.lump.first
        second += model.lump.second
    return mass, first, second


def body_inertia(model: TreeModel) -> F64:
    """(n, 6, 6) spatial inertia of each branch's body about its base, rest
    pose, world axes, in coordinates (angular velocity, velocity of the base):
    a point ``m`` at ``d`` from the base moves at ``v - d x w``, so
    ``I = [[tr(P) 1 - P, [s]x], [-[s]x, m 1]]`` with ``s = sum m d``,
    ``P = sum m d d^T``."""
    mass, s, P = body_moments(model)
    n = mass.shape[0]
    out = np.zeros((n, 6, 6))
    out[:, :3, :3] = np.trace(P, axis1=1, axis2=2)[:, None, None] * np.eye(3) - P
    sx = _skew(s)
    out[:, :3, 3:] = sx
    out[:, 3:, :3] = -sx
    out[:, 3:, 3:] = mass[:, None, None] * np.eye(3)
    return out


def joint_axes(model: TreeModel) -> F64:
    """(n, 2, 3) each branch's joint axes at rest, world, 1/m:
    ``w_e = (a x e) / L`` for its bending axes ``e_x, e_z`` (frame columns 0
    and 2): a turn by ``du`` along ``e`` moves its tip by ``e du``."""
    f = model.branch_frame
    a = f[:, :, 1]
    inv = (1.0 / model.branch_length)[:, None]
    return np.stack([np.cross(a, f[:, :, 0]) * inv, np.cross(a, f[:, :, 2]) * inv], axis=1)


def _moving(model: TreeModel, fix_roots: bool) -> I64:
    """The branches that move: all, or with ``fix_roots`` all but the held
    trunks (each root and its split links, :func:`~treesway.model.stem_links`)."""
    return np.flatnonzero(~stem_links(model)) if fix_roots else np.arange(model.n_branch)


def mass_matrix(model: TreeModel, fix_roots: bool = False) -> tuple[F64, F64, I64]:
    """The linearised tree's mass and stiffness matrices (module docstring):
    ``M`` (n_dof, n_dof) kg, ``K`` (n_dof,) N/m (the diagonal) and ``branch``
    (n_dof // 2,) the branch of each pair of coordinates (its ``u_x, u_z`` are
    coordinates ``2 j, 2 j + 1``). ``fix_roots`` holds each root (no
    coordinates)."""
    moving = _moving(model, fix_roots)
    col = np.full(model.n_branch, -1, np.int64)
    col[moving] = np.arange(moving.size)
    nd = 2 * moving.size
    inertia = body_inertia(model)
    w = joint_axes(model)
    base = model.branch_base
    par = model.branch_parent
    M = np.zeros((nd, nd))
    for i in range(model.n_branch):
        chain = []
        b = i
        while b >= 0:
            if col[b] >= 0:
                chain.append(b)
            b = int(par[b])
        if not chain:
            continue
        chain_a = np.array(chain)
        wa = w[chain_a].reshape(-1, 3)  # (2 c, 3) angular velocity per unit rate
        lin = np.cross(wa, np.repeat(base[i] - base[chain_a], 2, axis=0))  # base_i's velocity
        phi = np.concatenate([wa, lin], axis=1)  # (2 c, 6) rows: Phi_i^T
        idx = np.stack([2 * col[chain_a], 2 * col[chain_a] + 1], 1).reshape(-1)
        M[np.ix_(idx, idx)] += phi @ inertia[i] @ phi.T
    K = np.repeat(model.branch_stiffness[moving], 2)
    return M, K, moving


def _shift(inertia: F64, r: F64) -> F64:
    """(m, 6, 6) spatial inertias moved from each branch's base to its
    parent's, ``X^T I X`` with ``X = [[1, 0], [-[r]x, 1]]``, ``r`` (m, 3) the
    base less the parent's base (motion at the parent's base to motion here)."""
    X = np.zeros((r.shape[0], 6, 6))
    X[:] = np.eye(6)
    X[:, 3:, :3] = -_skew(r)
    return np.einsum("mji,mjk,mkl->mil", X, inertia, X)


def articulated_inertia(model: TreeModel, inertia: F64 | None = None) -> tuple[F64, F64, F64]:
    """Each branch's articulated inertia about its base with its subtree free
    on its joints and no springs (Featherstone's articulated-body algorithm,
    tips -> trunk, a depth at a time; the ``full`` kernels' factors at a zero
    sub-step): ``IA`` (n, 6, 6), ``U = IA S`` (n, 6, 2) and ``D = S^T IA S``
    (n, 2, 2), ``S = (w_e, 0)`` the joint's motion subspace. One tree
    (:func:`point_mechanics` passes a tree's own view); a root's rows are
    filled whether or not it is held (a held root's are not used).
    ``inertia``: the bodies' own (:func:`body_inertia`) if already at hand."""
    IA = (body_inertia(model) if inertia is None else inertia).copy()
    S = np.zeros((model.n_branch, 6, 2))
    S[:, :3, :] = joint_axes(model).transpose(0, 2, 1)
    par = model.branch_parent
    depth = model.branch_depth
    rvec = np.zeros((model.n_branch, 3))
    has = par >= 0
    rvec[has] = model.branch_base[has] - model.branch_base[par[has]]
    for d in range(int(depth.max()) if depth.size else 0, 0, -1):
        idx = np.flatnonzero(depth == d)
        U = IA[idx] @ S[idx]
        D = S[idx].transpose(0, 2, 1) @ U
        Ia = IA[idx] - U @ np.linalg.solve(D, U.transpose(0, 2, 1))
        np.add.at(IA, par[idx], _shift(Ia, rvec[idx]))
    U = IA @ S
    return IA, U, S.transpose(0, 2, 1) @ U


@dataclass(frozen=True)
class PointMechanics:
    """The linearised whole tree as a point of one branch sees it
    (:func:`point_mechanics`), world axes, rest pose.

    Attributes:
        compliance: (3, 3) ``J K^-1 J^T``, m/N: the point's static give under
            a force there (``J`` the point's velocity per joint rate).
        inverse_mass: (3, 3) ``J M^-1 J^T``, 1/kg: the point's acceleration per
            unit force at rest, everything else free (the operational-space
            inverse inertia).
        stiffness: ``1 / `` the largest eigenvalue of ``compliance``, N/m: the
            point's stiffness in its softest direction.
        mass: ``1 / `` the largest eigenvalue of ``inverse_mass``, kg: its
            lightest apparent mass (what an explicit force at the point sees
            over a short step).
        shape_mass: the mass of the tree's static deflection under a force at
            the point in its softest direction (``u^T M u`` for the shape that
            moves the point by one along it), kg: the mass of the slow motion
            a spring at the point drives.
        moving: whether anything moves the point (False on a held trunk).
    """

    compliance: F64
    inverse_mass: F64
    stiffness: float
    mass: float
    shape_mass: float
    moving: bool


def point_mechanics(model: TreeModel, branch: int, point, fix_roots: bool = False) -> PointMechanics:
    """The linearised whole tree (module docstring: the ``full`` dynamics'
    ``M`` and ``K``) seen at ``point`` (world, m; taken as fixed to
    ``branch``): its compliance, operational-space inertia and the mass of its
    static deflection (:class:`PointMechanics`), in O(n) for the tree that
    holds ``branch`` (the articulated inertias, then the branch's chain of
    ancestors; no ``n_dof`` x ``n_dof`` matrix is formed)."""
    t = int(model.branch_tree[branch]) if model.n_tree > 1 else 0
    lo = int(model.tree_branch_start[t])
    tree = _one_tree(model, t)
    i = int(branch) - lo
    x = np.asarray(point, np.float64)
    par = tree.branch_parent
    held = stem_links(tree)
    chain = []
    b = i
    while b >= 0:
        if not (fix_roots and held[b]):
            chain.append(b)
        b = int(par[b])
    chain.reverse()  # trunk -> branch
    if not chain:
        z = np.zeros((3, 3))
        return PointMechanics(z, z.copy(), math.inf, math.inf, math.inf, False)
    base = tree.branch_base
    w = joint_axes(tree)
    ks = tree.branch_stiffness
    jac = [np.cross(w[j], x - base[j]).T for j in chain]  # (3, 2) each: the point's velocity per rate
    compliance = np.zeros((3, 3))
    for j, jj in zip(chain, jac):
        compliance += jj @ jj.T / ks[j]
    # the operational-space inverse inertia: a unit force at the point, the
    # articulated-body algorithm with no velocity and no springs (only the
    # chain carries a bias or an acceleration)
    inertia = body_inertia(tree)
    _, U, D = articulated_inertia(tree, inertia)
    S = np.zeros((6, 2))
    force = np.zeros((6, 3))
    force[:3] = _skew(x - base[i])  # the moments r x f of the three unit forces, about the branch's base
    force[3:] = np.eye(3)
    bias = -force  # p^A of the branch (the external force's negative), three columns
    rates = {}
    for j in reversed(chain):
        S[:3] = w[j].T
        u = -S.T @ bias
        rates[j] = u
        pa = bias + U[j] @ np.linalg.solve(D[j], u)
        p = int(par[j])
        if p >= 0:  # to the parent's base (the next of the chain, if it moves)
            X = np.eye(6)
            X[3:, :3] = -_skew(base[j] - base[p])
            bias = X.T @ pa
    acc = np.zeros((6, 3))
    for j in chain:
        p = int(par[j])
        if p >= 0:
            r = base[j] - base[p]
            acc = np.concatenate([acc[:3], acc[3:] + np.cross(acc[:3].T, r).T])
        S[:3] = w[j].T
        qdd = np.linalg.solve(D[j], rates[j] - U[j].T @ acc)
        acc = acc + S @ qdd
    inverse_mass = acc[3:] + np.cross(acc[:3].T, x - base[i]).T
    inverse_mass = 0.5 * (inverse_mass + inverse_mass.T)
    ev_c, vec_c = np.linalg.eigh(compliance)
    ev_m = np.linalg.eigvalsh(inverse_mass)
    # the static shape along the softest direction, scaled to move the point by one along it
    d = vec_c[:, -1]
    scale = 1.0 / max(float(ev_c[-1]), 1e-300)
    spin = np.zeros((tree.n_branch, 3))  # each chain joint's angular velocity in that shape
    for j, jj in zip(chain, jac):
        spin[j] = w[j].T @ (jj.T @ d) * (scale / ks[j])
    # every body's angular velocity and linear velocity at the origin, the sums of its ancestors'
    # joints' (trunk -> tips, a depth at a time)
    omega = spin.copy()
    v0 = -np.cross(spin, base)
    for dd in range(1, int(tree.branch_depth.max()) + 1):
        idx = np.flatnonzero(tree.branch_depth == dd)
        omega[idx] += omega[par[idx]]
        v0[idx] += v0[par[idx]]
    vel = np.concatenate([omega, v0 + np.cross(omega, base)], axis=1)
    shape_mass = float(np.einsum("ni,nij,nj->", vel, inertia, vel))
    return PointMechanics(compliance=compliance, inverse_mass=inverse_mass,
                          stiffness=1.0 / max(float(ev_c[-1]), 1e-300),
                          mass=1.0 / max(float(ev_m[-1]), 1e-300), shape_mass=shape_mass, moving=True)


LEADER_RATIO = 1.5
"""A child continues its parent's stem when its base radius is at least this
many times every sibling's: a conifer's leader among its whorls' laterals
(radii 2.4x and more apart in the presets), not one of a broadleaf's forks
(its first fork's limbs within 1.3x of each other). The presets' stems are
the same for any ratio from 1.3 to 2."""


def stem(model: TreeModel) -> NDArray[np.bool_]:
    """(n,) the stems: each root and its continuations above it, a single
    child or one that dominates its siblings (:data:`LEADER_RATIO`): a
    broadleaf's trunk up to its first fork, a conifer's up its leader."""
    out = model.branch_parent < 0
    r = model.branch_radius
    widest = np.zeros(model.n_branch)  # each parent's children: the widest and the second widest base radius
    second = np.zeros(model.n_branch)
    for i in range(model.n_branch):
        p = int(model.branch_parent[i])
        if p >= 0:
            if r[i] > widest[p]:
                widest[p], second[p] = r[i], widest[p]
            elif r[i] > second[p]:
                second[p] = r[i]
    for i in range(model.n_branch):  # (parents come before their children)
        p = int(model.branch_parent[i])
        if p >= 0 and out[p] and r[i] == widest[p] and r[i] >= LEADER_RATIO * second[p]:
            out[i] = True
    return out


def whole_tree_modes(model: TreeModel, n: int = 5, fix_roots: bool = False) -> list[dict]:
    """The ``n`` lowest natural modes of the linearised tree (module docstring).

    Each is a dict: ``frequency_hz``; ``moves``, what bends most: ``"trunk"``
    (the stems), ``"limb"`` or ``"twig"`` (terminal branches), by the share of
    the mode's strain energy ``1/2 k |phi_i|^2`` in each; ``shares``, those
    shares; ``depth``, the depth of the branches that hold the most of it.
    (Strain, not kinetic energy: a trunk mode's kinetic energy is mostly the
    crown it carries.) A model of several trees: the modes of its first tree."""
    if model.n_tree > 1:
        s = slice(int(model.tree_branch_start[0]), int(model.tree_branch_start[1]))
        model = _first_tree(model, s)
    need = modes_bytes(model, fix_roots)
    if need > MODES_MAX_BYTES:
        raise ParameterError(
            f"whole-tree modes: {model.n_branch} branches need a {need / 2**30:.1f} GiB mass matrix "
            f"(at most {MODES_MAX_BYTES / 2**30:.0f} GiB; about {_max_branches()} branches)")
    M, K, moving = mass_matrix(model, fix_roots)
    freq, phi = _lowest(M, K, int(n))
    n = freq.size
    cls = np.where(stem(model), 0, np.where(model.branch_n_children == 0, 2, 1))[moving]
    depth = model.branch_depth[moving]
    out = []
    for j in range(n):
        e = 0.5 * K * phi[:, j] ** 2
        e = e[0::2] + e[1::2]
        e = e / e.sum()
        shares = np.bincount(cls, weights=e, minlength=3)
        by_depth = np.bincount(depth, weights=e)
        out.append({"frequency_hz": float(freq[j]),
                    "moves": ("trunk", "limb", "twig")[int(np.argmax(shares))],
                    "shares": {"trunk": float(shares[0]), "limb": float(shares[1]), "twig": float(shares[2])},
                    "depth": int(np.argmax(by_depth))})
    return out


def mode_shapes(model: TreeModel, n: int = 1, fix_roots: bool = False) -> tuple[F64, F64, F64, I64]:
    """The ``n`` lowest modes with their shapes, for a pluck in a mode's shape
    and for projecting a motion on a mode: frequencies (n,) Hz, shapes
    (n_dof, n) in the state's ``u`` coordinates (branch ``moving[j]``'s
    ``u_x, u_z`` are rows ``2 j, 2 j + 1``; unit strain energy), the mass
    matrix ``M`` and ``moving``. The modal coordinate of a motion ``u`` is
    ``phi^T M u / (phi^T M phi)``. One tree only (its first)."""
    if model.n_tree > 1:
        model = _first_tree(model, slice(int(model.tree_branch_start[0]), int(model.tree_branch_start[1])))
    need = modes_bytes(model, fix_roots)
    if need > MODES_MAX_BYTES:
        raise ParameterError(f"whole-tree modes: {model.n_branch} branches need a {need / 2**30:.1f} GiB mass "
                             f"matrix (at most {MODES_MAX_BYTES / 2**30:.0f} GiB)")
    M, K, moving = mass_matrix(model, fix_roots)
    freq, phi = _lowest(M, K, int(n))
    return freq, phi, M, moving


MODES_MAX_BYTES = 1 << 30
"""The largest mass matrix :func:`whole_tree_modes` assembles, bytes (it is
dense: 8 (2 n)^2 bytes for n moving branches, 1 GiB at about 5,800)."""


def modes_bytes(model: TreeModel, fix_roots: bool = False) -> int:
    """The bytes of the mass matrix :func:`whole_tree_modes` assembles for ``model``'s first tree."""
    n = int(model.tree_branch_start[1] - model.tree_branch_start[0]) if model.n_tree > 1 else model.n_branch
    if fix_roots:
        n -= 1
    return 8 * (2 * max(n, 0)) ** 2


def _max_branches() -> str:
    return f"{int((MODES_MAX_BYTES / 8) ** 0.5 / 2):,}"


DENSE_DOF = 600
"""Up to this many coordinates the modes come from a dense ``eigh``; above,
from Lanczos iterations on the same matrices (``eigsh``: 0.1 s for the paper
tree's 2,320 coordinates against 5 s; a test holds the two equal)."""


def _lowest(M: F64, K: F64, n: int, dense: bool | None = None) -> tuple[F64, F64]:
    """The ``n`` lowest modes of ``K phi = omega^2 M phi`` (``K`` diagonal):
    frequencies (n,) Hz and shapes (n_dof, n), scaled to unit strain energy
    ``phi^T K phi = 1``. Solved as the standard problem ``A y = y / omega^2``,
    ``A = K^-1/2 M K^-1/2``, ``phi = K^-1/2 y``."""
    nd = K.size
    n = min(n, nd)
    if n <= 0:
        return np.zeros(0), np.zeros((nd, 0))
    s = 1.0 / np.sqrt(K)
    A = s[:, None] * M * s[None, :]
    if dense if dense is not None else (nd <= DENSE_DOF or n >= nd - 1):
        from scipy.linalg import eigh

        mu, y = eigh(A, subset_by_index=[nd - n, nd - 1])
    else:
        from scipy.sparse.linalg import eigsh

        mu, y = eigsh(A, k=n, which="LA", tol=1e-12, v0=np.ones(nd))
    order = np.argsort(-mu)
    mu, y = mu[order], y[:, order]
    return 1.0 / (2 * np.pi * np.sqrt(mu)), s[:, None] * y


def _first_tree(model: TreeModel, s: slice) -> TreeModel:
    """A view of ``model``'s first tree as a model of its own (the fields the
    modes read)."""
    return _one_tree(model, 0)


def _one_tree(model: TreeModel, t: int) -> TreeModel:
    """A view of ``model``'s tree ``t`` as a model of its own (the fields the
    modes and :func:`point_mechanics` read; branch and leaf indices rebased)."""
    import dataclasses

    if model.n_tree == 1:
        return model
    s = model.tree_branches(t)
    lo, hi = s.start, s.stop
    lv = model.tree_leaves(t)
    par = model.branch_parent[lo:hi]
    lump = model.lump
    if lump is not None:
        lump = Lump(lump.mass[lo:hi], lump.first[lo:hi], lump.second[lo:hi], lump.wood_area[lo:hi])
    return dataclasses.replace(
        model, branch_parent=np.where(par >= 0, par - lo, -1).astype(par.dtype),
        branch_depth=model.branch_depth[lo:hi],
        branch_n_children=model.branch_n_children[lo:hi], branch_base=model.branch_base[lo:hi],
        branch_frame=model.branch_frame[lo:hi], branch_length=model.branch_length[lo:hi],
        branch_mass=model.branch_mass[lo:hi], branch_stiffness=model.branch_stiffness[lo:hi],
        leaf_branch=(model.leaf_branch[lv] - lo).astype(model.leaf_branch.dtype), leaf_offset=model.leaf_offset[lv],
        leaf_length=model.leaf_length[lv], leaf_width=model.leaf_width[lv],
        tree_branch_start=np.array([0, hi - lo], np.int32), lump=lump,
        branch_stiffness_factor=(None if model.branch_stiffness_factor is None
                                 else model.branch_stiffness_factor[lo:hi]))
