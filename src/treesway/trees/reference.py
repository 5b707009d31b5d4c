"""The tree generator as first written, which the tests compare the fast one with.

(The dynamics' plain versions -- recursion over children, numpy 3x3 algebra,
one aero frame branch by branch -- are :mod:`treesway.dynamics.reference`.)

A loop over forks, one over leaves: the vectorised
:mod:`treesway.trees.generate` must grow the
same trees from the same random draws, and ``benchmarks/bench_generate.py``
times the two.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from treesway import validate
from treesway.model import DIAMETER_EXPONENT, TreeModel, build_model, frames_from_axes
from treesway.trees.generate import GOLDEN_ANGLE, UP, TreeParams, separate_branches, tree_key

F64 = NDArray[np.float64]


# ---------------------------------------------------------------------------
# the tree generator, loop by loop
# ---------------------------------------------------------------------------


def _rotate(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues rotation of ``v`` about unit ``axis``."""
    c, s = np.cos(angle), np.sin(angle)
    return v * c + np.cross(axis, v) * s + axis * np.dot(axis, v) * (1.0 - c)


def _perp(v: np.ndarray) -> np.ndarray:
    ref = np.array([1.0, 0.0, 0.0]) if abs(v[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    p = np.cross(v, ref)
    return p / np.linalg.norm(p)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def generate_tree_reference(params: TreeParams | None = None, seed: int = 0, name: str = "tree") -> TreeModel:
    """The generator as first written: a loop over forks, one over leaves,
    scalar numpy per branch and per leaf. The same tree as
    :func:`treesway.trees.generate.generate_tree` for decurrent parameters (the tests
    check it; the benchmark times both)."""
    p = (params or TreeParams()).validated()
    seed = validate.integer("seed", seed, min=0, max=validate.MAX_SEED)
    rng = np.random.default_rng(seed)
    jit = np.radians(p.angle_jitter_deg)

    # ---- 1. skeleton by tip budgets (directions and relative lengths) -------
    parent: list[int] = [-1]
    budget: list[int] = [p.n_terminal]
    direction: list[np.ndarray] = [_unit(UP + 0.03 * rng.standard_normal(3))]
    roll: list[float] = [rng.uniform(0, 2 * np.pi)]
    stack = [0]
    while stack:
        i = stack.pop()
        b = budget[i]
        if b == 1:
            continue
        share = rng.uniform(p.split_min, p.split_max)
        b_minor = int(np.clip(round(b * share), 1, b // 2))
        b_major = b - b_minor
        d = direction[i]
        side = _rotate(_perp(d), d, roll[i])
        for child_budget, ang, sgn in ((b_major, p.major_angle_deg, -1.0), (b_minor, p.minor_angle_deg, 1.0)):
            a = np.radians(ang) + jit * rng.standard_normal()
            nd = _rotate(d, np.cross(d, side) * sgn / np.linalg.norm(np.cross(d, side)), a)
            frac = 1.0 - child_budget / p.n_terminal
            nd = _unit(nd + p.phototropism * UP)
            horiz = nd - np.dot(nd, UP) * UP
            if np.linalg.norm(horiz) > 1e-6:
                nd = _unit(nd + p.droop * frac**3 * (_unit(horiz) - nd))
            parent.append(i)
            budget.append(child_budget)
            direction.append(nd)
            roll.append(roll[i] + GOLDEN_ANGLE + 0.3 * rng.standard_normal())
            stack.append(len(parent) - 1)
    par = np.array(parent, np.int64)
    bud = np.array(budget, np.float64)
    axis = np.array(direction)
    length: np.ndarray = bud ** p.length_exponent
    length *= rng.uniform(0.85, 1.15, size=length.shape)

    # ---- 2. continuation segments: split the longest non-trunk limbs -------
    n_extra = p.n_branch - par.size
    if n_extra > 0:
        par, axis, length, bud = _insert_continuations_reference(par, axis, length, bud, n_extra, rng)

    # ---- 3. positions, trunk length, scale to height ----------------------
    n = par.size
    children: list[list[int]] = [[] for _ in range(n)]
    for i in range(1, n):
        children[par[i]].append(i)
    # Trunk length relative to the crown: place, measure the crown, then fix
    # the trunk so that it is trunk_fraction of the total.
    base = np.zeros((n, 3))
    order = _topo(par)
    for _ in range(2):
        for i in order:
            if par[i] >= 0:
                base[i] = base[par[i]] + length[par[i]] * axis[par[i]]
        tips = base + length[:, None] * axis
        crown_top = tips[:, 1].max() - tips[0, 1]
        length[0] = p.trunk_fraction / (1.0 - p.trunk_fraction) * crown_top
    for i in order:
        if par[i] >= 0:
            base[i] = base[par[i]] + length[par[i]] * axis[par[i]]
    tips = base + length[:, None] * axis
    scale = p.height_m / tips[:, 1].max()
    base *= scale
    length *= scale

    # ---- 4. diameters by Eq. 1 from the tips down --------------------------
    a = DIAMETER_EXPONENT
    diam = np.zeros(n)
    n_child = np.bincount(par[par >= 0], minlength=n)
    diam[n_child == 0] = p.tip_diameter_m * rng.uniform(0.9, 1.1, size=int((n_child == 0).sum()))
    for i in order[::-1]:
        if n_child[i] > 0:
            diam[i] = np.sum(diam[children[i]] ** a) ** (1.0 / a)

    # ---- 5. no two branches overlapping at rest (the same post-pass) -------
    base, axis, _ = separate_branches(par, base, axis, length, diam / 2.0, p.branch_clearance_m)

    # ---- 6. leaves and cluster planes ------------------------------------
    terminals = np.flatnonzero(n_child == 0)
    model_kwargs = _foliage_reference(p, par, base, axis, length, diam / 2.0, terminals, rng)
    return build_model(par, base, axis, length, diam / 2.0, materials=p.materials, name=name,
                       tree_key=(tree_key(name, p, seed),), tree_position=np.zeros((1, 3)), **model_kwargs)


def _topo(par: np.ndarray) -> list[int]:
    """Indices so that every parent comes before its children."""
    n = par.size
    children: list[list[int]] = [[] for _ in range(n)]
    roots: list[int] = []
    for i in range(n):
        if par[i] < 0:
            roots.append(i)
        else:
            children[par[i]].append(i)
    out: list[int] = []
    stack = roots[::-1]
    while stack:
        i = stack.pop()
        out.append(i)
        stack.extend(children[i][::-1])
    return out


def _insert_continuations_reference(par, axis, length, bud, n_extra, rng):
    """Split ``n_extra`` segments (longest first, never the trunk) in two, the
    outer half bent a little upward so that the limb curves."""
    par = list(par)
    axis = list(axis)
    length = list(length)
    bud = list(bud)
    for _ in range(n_extra):
        cand = np.array(length)
        cand[0] = -1.0
        i = int(np.argmax(cand))
        half = length[i] / 2.0
        length[i] = half
        j = len(par)
        # new segment j continues i; i's children now hang from j
        for c in range(len(par)):
            if par[c] == i:
                par[c] = j
        par.append(i)
        bend = _unit(axis[i] + 0.12 * UP + 0.05 * rng.standard_normal(3))
        axis.append(bend)
        length.append(half)
        bud.append(bud[i])
    return np.array(par), np.array(axis), np.array(length), np.array(bud)


def _foliage_reference(p: TreeParams, par, base, axis, length, radius, terminals, rng, frames=None) -> dict:
    """Leaves along the outer part of each terminal branch, and the cluster
    plane(s) fitted to them: normal = mean leaf normal, area = shelter x sum of
    leaf areas. Everything local to the branch frames that build_model derives
    (parallel transport), so compute those frames here the same way."""
    n_leaf_per = p.leaves_per_terminal
    if n_leaf_per == 0 or terminals.size == 0:
        return {}
    if frames is None:
        frames = frames_from_axes(par, axis)
    lb, lo, lr, ll, lw = [], [], [], [], []
    pb, pa, pn = [], [], []
    k = p.planes_per_cluster
    for t in terminals:
        f = frames[t]
        normals_world = []
        areas = []
        groups = []
        for j in range(n_leaf_per):
            s = length[t] * (0.3 + 0.7 * (j + 0.5) / n_leaf_per)
            az = j * GOLDEN_ANGLE + rng.uniform(-0.3, 0.3)
            radial_local = np.array([np.cos(az), 0.0, np.sin(az)])
            radial = f @ radial_local
            # petiole: outward from the branch, a little forward along it
            pet = _unit(radial + 0.5 * axis[t] + 0.3 * rng.standard_normal(3))
            # blade normal: mostly up (leaves face the sky), tilted with the petiole
            nrm = UP - np.dot(UP, pet) * pet
            if np.linalg.norm(nrm) < 1e-3:
                nrm = _perp(pet)
            nrm = _unit(nrm)
            tilt = rng.normal(0.0, 0.35)
            nrm = _rotate(nrm, pet, tilt)
            lx = np.cross(nrm, pet)
            rot_world = np.stack([lx, nrm, pet], axis=1)
            off_world = s * axis[t] + radius[t] * 0.5 * radial + p.petiole_m * pet
            lb.append(t)
            lo.append(f.T @ off_world)
            lr.append(f.T @ rot_world)
            size = 1.0 + p.leaf_size_jitter * rng.uniform(-1.0, 1.0)
            ll.append(p.leaf_length_m * size)
            lw.append(p.leaf_width_m * size)
            normals_world.append(nrm * ll[-1] * lw[-1])
            areas.append(np.pi / 4.0 * ll[-1] * lw[-1])
            groups.append(int(k * ((az % (2 * np.pi)) / (2 * np.pi))) % k)
        nw = np.array(normals_world)
        ar = np.array(areas)
        gr = np.array(groups)
        for g in range(k):
            sel = gr == g
            if not sel.any():
                continue
            nm = nw[sel].sum(axis=0)
            nm = nm / np.linalg.norm(nm)
            pb.append(t)
            pa.append(p.cluster_shelter * ar[sel].sum())
            pn.append(f.T @ nm)
    return dict(
        leaf_branch=np.array(lb), leaf_offset=np.array(lo), leaf_rot=np.array(lr),
        leaf_length=np.array(ll), leaf_width=np.array(lw),
        plane_branch=np.array(pb), plane_area=np.array(pa), plane_normal=np.array(pn),
    )
