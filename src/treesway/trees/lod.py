"""Motion level of detail: a tree's reduced skeleton (:func:`reduce`).

A tree far from the camera does not need its outermost twigs to move on
their own: the reduced skeleton drops the last ``levels`` generations of
twigs (each pass takes off the branches that carry no other) and each kept
branch carries what was pruned from it, rigidly:

- the pruned twigs' **leaves** and **leaf-cluster planes** move to the kept
  branch they ride on, at the same place and orientation in the world (their
  mass, area and normals unchanged; a plane's force then acts at that
  branch's tip instead of the twig's);
- their **wood** goes into :class:`~treesway.model.Lump`: mass, its first and
  second moments about the kept branch's base (thin rods, as the whole-tree
  mass matrix takes wood) and the frontal area of their bare-wood drag.

So the reduced tree has the full tree's mass, inertia about every kept joint
and wind load; what it lacks is the twigs' own bending.

With ``merge_planes`` a kept branch that carries more than three planes
carries three instead: the eigenvectors of ``A = sum S_j n_j n_j^T`` as
normals and its eigenvalues as areas. For plate-shaped coefficients
(``C_D = a + b sin^2 alpha``, ``C_L = c sin 2 alpha``: the default
:class:`~treesway.dynamics.coefficients.PlateCoefficients`, and the
reconfiguration's ``sin alpha R``) a set of planes' drag is
``q (a sum S + b R^2 w^T A w)`` and its lift ``q c R (A w - (w^T A w) w)``
for the flow direction ``w``: both depend on the planes through ``A`` and
``sum S = trace A`` alone, so the three planes give the same forces in
every wind (to the kernels' table interpolation), at a fraction of the
work (at five generations off a paper tree's kept branches carry up to 32
planes each). Each kept branch keeps
its stiffness and its damping ratio. The full tree's pose is then the reduced
tree's swing on the kept branches and the rest pose on the pruned ones
(:class:`treesway.dynamics.lod.Expander`). How far that is from the full
tree's motion is measured, not assumed (``benchmarks/bench_lod.py``,
docs/physics.md).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from treesway import validate
from treesway.model import ROW_CHUNK, Lump, TreeModel, build_model, stem_links

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

MAX_LEVELS = 8
"""The most twig generations :func:`reduce` takes off."""


@dataclass(frozen=True)
class Reduced:
    """A reduced skeleton and how it maps onto the full model.

    Attributes:
        model: the reduced :class:`~treesway.model.TreeModel` (same trees, in
            the same order and places).
        full: the full model it was reduced from.
        keep: (n_reduced,) the full index of each reduced branch (ascending:
            reduced branch ``r`` is full branch ``keep[r]``).
        owner: (n_full,) the reduced index of the kept branch each full
            branch rides on (itself where kept).
        levels: twig generations taken off (in the trees reduced).
        trees: (n_tree,) bool, the trees reduced.
    """

    model: TreeModel
    full: TreeModel
    keep: I64
    owner: I64
    levels: int
    trees: NDArray[np.bool_]

    @property
    def pruned(self) -> int:
        """Branches taken off."""
        return int(self.full.n_branch - self.keep.shape[0])

    def __repr__(self) -> str:
        return (f"Reduced({self.levels} twig generations off in {int(self.trees.sum())} of {self.trees.shape[0]} "
                f"trees: {self.keep.shape[0]} of {self.full.n_branch} branches stepped)")


def prune_mask(model: TreeModel, levels: int, trees: NDArray[np.bool_] | None = None) -> NDArray[np.bool_]:
    """(n_branch,) the branches :func:`reduce` takes off: ``levels`` passes,
    each taking the branches that carry no branch left, in the trees marked
    in ``trees`` (default all); never a trunk (a root and the links of its
    straight stem, :func:`treesway.model.stem_links`: a split trunk's links
    are not twigs)."""
    par = model.branch_parent
    pruned = np.zeros(model.n_branch, np.bool_)
    allowed = ~stem_links(model)
    if trees is not None:
        allowed &= np.asarray(trees, np.bool_)[model.branch_tree]
    for _ in range(levels):
        carries = np.zeros(model.n_branch, np.bool_)
        live = ~pruned & (par >= 0)
        carries[par[live]] = True
        pruned |= allowed & ~pruned & ~carries
    return pruned


def reduce(model: TreeModel, levels: int = 2, trees: NDArray[np.bool_] | None = None,
           merge_planes: bool = False) -> Reduced:
    """The reduced skeleton of ``model``: the last ``levels`` twig generations
    (1 to :data:`MAX_LEVELS`) taken off the trees marked in ``trees``
    ((n_tree,) bool, default all), their leaves, planes and wood carried by
    the branches they grew on; with ``merge_planes``, at most three planes
    a branch, exact for plate-shaped coefficients (module docstring)."""
    levels = validate.integer("motion LOD levels", levels, min=1, max=MAX_LEVELS)
    if model.lump is not None:
        raise validate.ParameterError("motion LOD: this model is already a reduced skeleton; reduce the full one")
    if trees is not None:
        trees = np.asarray(trees, np.bool_)
        if trees.shape != (model.n_tree,):
            raise validate.ParameterError(f"motion LOD trees: expected ({model.n_tree},) bools, got shape "
                                          f"{trees.shape}")
    n = model.n_branch
    par = model.branch_parent
    pruned = prune_mask(model, levels, trees)
    keep = np.flatnonzero(~pruned).astype(np.int64)
    index = np.full(n, -1, np.int64)
    index[keep] = np.arange(keep.shape[0])
    ride = np.arange(n, dtype=np.int64)  # the kept branch each branch rides on (full index)
    for i in np.flatnonzero(pruned):  # parents come first
        ride[i] = ride[par[i]]
    owner = index[ride]

    frame, base = model.branch_frame, model.branch_base
    # leaves and planes: same place and orientation in the world, on the branch they ride on
    lb = model.leaf_branch.astype(np.int64)
    leaf_offset, leaf_rot = _leaves_on_owners(model, ride, lb)
    pb = model.plane_branch.astype(np.int64)
    po = ride[pb]
    plane_normal = np.einsum("nji,nj->ni", frame[po], np.einsum("nij,nj->ni", frame[pb], model.plane_normal))
    plane_branch, plane_area = owner[pb], model.plane_area
    if merge_planes:
        plane_branch, plane_area, plane_normal = _three_planes(plane_branch, plane_area, plane_normal, keep.size)

    # the pruned wood, each twig a thin rod, about its kept branch's base
    gone = np.flatnonzero(pruned)
    o = ride[gone]
    m = model.branch_mass[gone]
    a = frame[gone, :, 1]
    L = model.branch_length[gone]
    d = base[gone] - base[o]
    mass: F64 = np.bincount(o, weights=m, minlength=n).astype(np.float64)
    first = np.zeros((n, 3))
    np.add.at(first, o, m[:, None] * (d + 0.5 * L[:, None] * a))
    outer = lambda x, y: x[:, :, None] * y[:, None, :]  # noqa: E731
    second = np.zeros((n, 3, 3))
    np.add.at(second, o, m[:, None, None] * (outer(d, d) + 0.5 * L[:, None, None] * (outer(d, a) + outer(a, d))
                                             + (L**2 / 3.0)[:, None, None] * outer(a, a)))
    area: F64 = np.bincount(o, weights=2.0 * model.branch_radius[gone] * L, minlength=n).astype(np.float64)
    lump = Lump(mass[keep], first[keep], second[keep], area[keep])
    red_parent = np.where(par[keep] >= 0, index[np.maximum(par[keep], 0)], -1)
    key = tuple(f"{k}@lod{levels}" if trees is None or trees[t] else k for t, k in enumerate(model.tree_key))
    red = build_model(
        red_parent, base[keep], frame[keep, :, 1], model.branch_length[keep], model.branch_radius[keep],
        leaf_branch=owner[lb], leaf_offset=leaf_offset, leaf_rot=leaf_rot, leaf_length=model.leaf_length,
        leaf_width=model.leaf_width, plane_branch=plane_branch, plane_area=plane_area, plane_normal=plane_normal,
        frames=frame[keep], materials=model.materials, name=model.name, tree_name=model.tree_name, tree_key=key,
        tree_position=model.tree_position, tree_yaw=model.tree_yaw, lump=lump)
    # each kept branch as it was: its wood, stiffness, damping and effective mass (everything it carries is
    # where it was, so the effective mass is the full tree's; build_model would take a forest's first tree's
    # materials for every tree), and the mass of the leaves it now bears
    red = dataclasses.replace(
        red, branch_mass=model.branch_mass[keep], branch_stiffness=model.branch_stiffness[keep],
        branch_stiffness_factor=(None if model.branch_stiffness_factor is None
                                 else model.branch_stiffness_factor[keep]),
        branch_eff_mass=model.branch_eff_mass[keep], branch_damping=model.branch_damping[keep],
        branch_leaf_mass=np.bincount(owner, weights=model.branch_leaf_mass,
                                     minlength=keep.size).astype(np.float64))
    marked = np.ones(model.n_tree, np.bool_) if trees is None else trees.copy()
    return Reduced(model=red, full=model, keep=keep, owner=owner, levels=levels, trees=marked)


def _leaves_on_owners(model: TreeModel, ride: I64, lb: I64) -> tuple[F64, F64]:
    """Each leaf's offset and rotation in the frame of the kept branch it
    rides on (same place and orientation in the world),
    :data:`~treesway.model.ROW_CHUNK` leaves at a time (three 3 x 3 frames a
    leaf: 5 GB at once for a thousand mixed trees)."""
    frame, base = model.branch_frame, model.branch_base
    n = lb.shape[0]
    leaf_offset = np.empty((n, 3))
    leaf_rot = np.empty((n, 3, 3))
    for a in range(0, n, ROW_CHUNK):
        b = min(a + ROW_CHUNK, n)
        own_b, lo = lb[a:b], ride[lb[a:b]]
        to_owner = np.einsum("nji,njk->nik", frame[lo], frame[own_b])  # owner's frame from the leaf branch's
        leaf_world = np.einsum("nij,nj->ni", frame[own_b], model.leaf_offset[a:b]) + base[own_b]
        leaf_offset[a:b] = np.einsum("nji,nj->ni", frame[lo], leaf_world - base[lo])
        leaf_rot[a:b] = np.einsum("nij,njk->nik", to_owner, model.leaf_rot[a:b])
    return leaf_offset, leaf_rot


def _three_planes(branch: I64, area: F64, normal: F64, n: int) -> tuple[I64, F64, F64]:
    """The planes of each branch that carries more than three as three: the
    eigenvectors of ``sum S n n^T`` and its eigenvalues (module docstring);
    the others as they are. Planes stay in branch order."""
    count = np.bincount(branch, minlength=n)
    many = count > 3
    if not many.any():
        return branch, area, normal
    A = np.zeros((n, 3, 3))
    np.add.at(A, branch, area[:, None, None] * normal[:, :, None] * normal[:, None, :])
    rows = np.flatnonzero(many)
    lam, vec = np.linalg.eigh(A[rows])  # ascending eigenvalues, eigenvectors in columns
    lam = np.maximum(lam, 0.0)
    few = ~many[branch]
    new_branch = np.concatenate([branch[few], np.repeat(rows, 3)])
    new_area = np.concatenate([area[few], lam.reshape(-1)])
    new_normal = np.concatenate([normal[few], vec.transpose(0, 2, 1).reshape(-1, 3)])
    # a plane of no area is no plane (a flat set of planes has a zero eigenvalue)
    real = new_area > 1e-12 * max(float(area.sum()), 1e-300)
    new_branch, new_area, new_normal = new_branch[real], new_area[real], new_normal[real]
    order = np.argsort(new_branch, kind="stable")
    return new_branch[order].astype(np.int64), new_area[order], new_normal[order]
