"""The static tree model: flat arrays in topological (breadth-first) order.

A tree is a set of straight branch segments. Every branch has a parent (-1 for a
root: the trunk, or each trunk of a forest), and branches are stored so that
``branch_parent[i] < i``. A pass from the trunk to the tips is then
``for i in range(n)`` and a pass from the tips to the trunk is
``for i in reversed(range(n))``.

A model holds one tree or a forest. **Forest layout**: trees are stored one
after another, each tree's branches contiguous
(``tree_branch_start[t]:tree_branch_start[t + 1]``) and breadth-first inside
the tree (depth never decreases within a tree); ``branch_tree`` names each
branch's tree. Leaves and leaf-cluster planes are grouped by tree the same way
(``tree_leaf_start``, ``tree_plane_start``). So per-tree work (a thread per
tree, a skin per tree, a tree's own sub-step) is a contiguous slice, and a
one-tree model is plain breadth-first order. ``level(d)`` gives the branches of
depth ``d`` over all trees.

Each branch has a local frame: origin at its base, +Y along its axis (the tip
is at local ``(0, L, 0)``), X and Z perpendicular to it. ``branch_frame`` is
that frame's rest orientation in the world (columns are the local axes).

All quantities are SI: metres, kilograms, newtons, seconds. Y is up.

The model never changes while the simulation steps (see ``dynamics``).
:func:`build_model` is the one constructor: generators and file loaders
collect plain arrays and call it, and it derives everything else (order,
frames, masses, stiffness) and checks the invariants once.
"""

from __future__ import annotations

from collections.abc import Iterable, Sized
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from . import validate
from .validate import ParameterError

F64 = NDArray[np.float64]
I32 = NDArray[np.int32]

DIAMETER_EXPONENT = 2.5
"""Eq. 1: ``d**a = d1**a + d2**a`` with ``a = 2.5`` at every fork."""


@dataclass(frozen=True)
class Materials:
    """Physical properties used to derive masses and stiffness.

    Attributes:
        elastic_modulus_pa: E of living branches with bark, Pa. Default 1.5e9:
            in the lower half of the 0.7-4.6 GPa measured on living branches
            (Cannell & Morgan 1987), below green clear wood (6-11 GPa, USDA);
            it puts the main limbs of the ``paper`` tree near 1 Hz.
        wood_density_kg_m3: green wood density, kg/m^3. Default 900 (hardwoods
            800-1200).
        leaf_mass_per_area_kg_m2: fresh leaf mass per one-sided area, kg/m^2.
            Default 0.15 (dry 50-100 g/m^2, fresh about 2-2.5x dry; Wright et
            al. 2004).
        damping_ratio: structural damping ratio of each branch, dimensionless.
            Default 0.04 (measured below 0.05, Moore & Maguire 2004).
        twig_elastic_modulus_pa: E of a twig, Pa, when young wood is softer
            than old: a branch of diameter ``d`` then gets ``E(d)``,
            log-interpolated in ``d`` from this value at
            :data:`TWIG_DIAMETER_M` and below to ``elastic_modulus_pa`` at
            :data:`TRUNK_DIAMETER_M` and above (living branches 0.7-4.6 GPa,
            trunks 2.4-7.5 GPa: Cannell & Morgan 1987). Default 0: one E for
            every branch (``elastic_modulus_pa``), as the paper.
    """

    elastic_modulus_pa: float = 1.5e9
    wood_density_kg_m3: float = 900.0
    leaf_mass_per_area_kg_m2: float = 0.15
    damping_ratio: float = 0.04
    twig_elastic_modulus_pa: float = 0.0

    def validated(self) -> Materials:
        from . import validate

        validate.positive("elastic_modulus_pa", self.elastic_modulus_pa, "Pa", max=1e12)
        validate.positive("wood_density_kg_m3", self.wood_density_kg_m3, "kg/m^3", max=3e4)
        validate.non_negative("leaf_mass_per_area_kg_m2", self.leaf_mass_per_area_kg_m2, "kg/m^2", max=10.0)
        validate.number("damping_ratio", self.damping_ratio, min=0.0, max=2.0)
        validate.non_negative("twig_elastic_modulus_pa", self.twig_elastic_modulus_pa, "Pa", max=1e12)
        return self

    def modulus(self, diameter_m):
        """E of branches of these diameters (m), Pa (an array like ``diameter_m``)."""
        d = np.asarray(diameter_m, np.float64)
        if self.twig_elastic_modulus_pa <= 0.0:
            return np.full_like(d, self.elastic_modulus_pa)
        t = np.clip(np.log(np.maximum(d, 1e-12) / TWIG_DIAMETER_M) / np.log(TRUNK_DIAMETER_M / TWIG_DIAMETER_M),
                    0.0, 1.0)
        return self.twig_elastic_modulus_pa * (self.elastic_modulus_pa / self.twig_elastic_modulus_pa) ** t


TWIG_DIAMETER_M = 0.01
"""Diameter at and below which a branch has ``Materials.twig_elastic_modulus_pa``, m."""

TRUNK_DIAMETER_M = 0.2
"""Diameter at and above which a branch has ``Materials.elastic_modulus_pa`` (when
a twig modulus is given), m."""


@dataclass(frozen=True, eq=False)
class Lump:
    """The wood of pruned twigs that each branch of a reduced skeleton
    carries rigidly (:func:`treesway.trees.lod.reduce`): their mass and its
    moments about the branch's base, rest pose, world axes (each twig a thin
    rod, as :func:`treesway.trees.modes.body_moments` takes wood), and their
    bare-wood frontal area, so that the reduced tree has the full tree's
    mass, inertia and wood drag. (The twigs' leaves and leaf-cluster planes
    move to the branch as leaves and planes of its own.)

    Attributes:
        mass: (n_branch,) kg.
        first: (n_branch, 3) first moment ``sum m d``, kg m.
        second: (n_branch, 3, 3) second moment ``sum m d d^T``, kg m^2.
        wood_area: (n_branch,) frontal area ``sum 2 r L`` of their wood, m^2.
    """

    mass: F64
    first: F64
    second: F64
    wood_area: F64


@dataclass(frozen=True, eq=False)
class TreeModel:
    """Static description of one tree or a forest (several roots).

    Branch arrays (``n_branch`` rows, topological order, ``branch_parent[i] < i``):

    Attributes:
        branch_parent: (n_branch,) int32, index of the parent, -1 for a root.
        branch_depth: (n_branch,) int32, 0 for a root.
        level_start: (n_level + 1,) int32, branches of depth ``d`` are
            ``level_order[level_start[d]:level_start[d + 1]]`` (for one tree,
            ``level_order`` is ``arange(n_branch)``).
        branch_n_children: (n_branch,) int32.
        branch_base: (n_branch, 3) float64, rest position of the base, m.
        branch_frame: (n_branch, 3, 3) float64, rest world orientation; column
            1 is the unit axis (base to tip).
        branch_rel_rot: (n_branch, 3, 3) float64, rest orientation in the
            parent's frame (``frame[parent].T @ frame[i]``; the world
            orientation for a root).
        branch_attach: (n_branch, 3) float64, base position in the parent's
            local frame, m (the world base for a root).
        branch_length: (n_branch,) float64, m.
        branch_radius: (n_branch,) float64, radius at the base, m.
        branch_mass: (n_branch,) float64, wood mass of the segment, kg.
        branch_leaf_mass: (n_branch,) float64, mass of the leaves it bears, kg.
        branch_stiffness: (n_branch,) float64, Eq. 4 tip stiffness
            ``k = E b T^3 / (4 L^3)`` with ``b = T = sqrt(pi) r`` (Eq. 5), N/m.
        branch_eff_mass: (n_branch,) float64, effective tip mass: rotational
            inertia about the base of the segment and everything it carries
            (wood and leaves of its subtree), divided by ``L^2``, kg.
        branch_damping: (n_branch,) float64, structural damping
            ``c = 2 zeta sqrt(k m)``, N s/m.
        branch_stiffness_factor: (n_branch,) float64, what each branch's
            ``branch_stiffness`` is of Eq. 4's (a link of a straight stem split
            into several: :func:`hinge_factor`), or None: 1 for every branch
            (the paper's law).

    Leaf-cluster planes (``n_plane`` rows; one or more per leaf-bearing branch):

    Attributes:
        plane_branch: (n_plane,) int32, branch the plane is fixed to.
        plane_area: (n_plane,) float64, m^2.
        plane_normal: (n_plane, 3) float64, unit upper-surface normal in the
            branch's local frame.

    Trees (``n_tree`` rows; see the forest layout in the module docstring):

    Attributes:
        tree_branch_start: (n_tree + 1,) int32, tree ``t``'s branches are
            ``tree_branch_start[t]:tree_branch_start[t + 1]``; its root (trunk)
            is the first of them.
        tree_leaf_start: (n_tree + 1,) int32, the same for leaves.
        tree_plane_start: (n_tree + 1,) int32, the same for planes.
        branch_tree: (n_branch,) int32, the tree each branch belongs to.
        tree_position: (n_tree, 3) float64, where the tree stands: the origin of
            its own frame in the world, m (the trunk's base for a generated tree).
        tree_yaw: (n_tree,) float64, rotation of the tree about +Y (world from
            tree frame), radians.
        tree_name: per-tree kind (preset or species name, or file stem).
        tree_key: per-tree identity of its geometry in its own frame: trees with
            the same key are the same tree placed elsewhere (exporters share
            their mesh).
        level_order: (n_branch,) int32, branch indices sorted by depth (stable),
            so that ``level(d)`` is a contiguous run of it.

    Leaves (``n_leaf`` rows):

    Attributes:
        leaf_branch: (n_leaf,) int32, terminal branch the leaf rides on.
        leaf_offset: (n_leaf, 3) float64, petiole base in the branch's local
            frame, m.
        leaf_rot: (n_leaf, 3, 3) float64, rest orientation in the branch's
            local frame; columns: leaf X (in the blade plane), leaf Y (blade
            normal), leaf Z (along the petiole and midrib).
        leaf_length: (n_leaf,) float64, blade length along the midrib, m.
        leaf_width: (n_leaf,) float64, blade width, m.

    Attributes:
        lump: what a reduced skeleton's branches carry of the twigs pruned
            from them (:class:`Lump`; :mod:`treesway.trees.lod`), None for a
            tree as grown.
    """

    branch_parent: I32
    branch_depth: I32
    level_start: I32
    branch_n_children: I32
    branch_base: F64
    branch_frame: F64
    branch_rel_rot: F64
    branch_attach: F64
    branch_length: F64
    branch_radius: F64
    branch_mass: F64
    branch_leaf_mass: F64
    branch_stiffness: F64
    branch_eff_mass: F64
    branch_damping: F64
    plane_branch: I32
    plane_area: F64
    plane_normal: F64
    leaf_branch: I32
    leaf_offset: F64
    leaf_rot: F64
    leaf_length: F64
    leaf_width: F64
    tree_branch_start: I32
    tree_leaf_start: I32
    tree_plane_start: I32
    branch_tree: I32
    tree_position: F64
    tree_yaw: F64
    tree_name: tuple[str, ...]
    tree_key: tuple[str, ...]
    level_order: I32
    materials: Materials = field(default_factory=Materials)
    name: str = "tree"
    lump: Lump | None = None
    branch_stiffness_factor: F64 | None = None

    def __repr__(self) -> str:
        # a summary: the dataclass's own repr prints every array (37,000 characters for the small tree)
        trees = f"{self.n_tree} trees, " if self.n_tree > 1 else ""
        return (f"TreeModel({self.name!r}, {trees}{self.n_branch} branches, {self.n_leaf} leaves, "
                f"{self.n_plane} planes)")

    # ---- sizes -------------------------------------------------------------
    @property
    def n_branch(self) -> int:
        return int(self.branch_parent.shape[0])

    @property
    def n_leaf(self) -> int:
        return int(self.leaf_branch.shape[0])

    @property
    def n_plane(self) -> int:
        return int(self.plane_branch.shape[0])

    @property
    def n_tree(self) -> int:
        return int(self.tree_branch_start.shape[0] - 1)

    def tree_branches(self, t: int) -> slice:
        """The branches of tree ``t``, a slice."""
        return slice(int(self.tree_branch_start[t]), int(self.tree_branch_start[t + 1]))

    def tree_leaves(self, t: int) -> slice:
        """The leaves of tree ``t``, a slice."""
        return slice(int(self.tree_leaf_start[t]), int(self.tree_leaf_start[t + 1]))

    def tree_planes(self, t: int) -> slice:
        """The leaf-cluster planes of tree ``t``, a slice."""
        return slice(int(self.tree_plane_start[t]), int(self.tree_plane_start[t + 1]))

    def tree_placement(self, t: int) -> F64:
        """(4, 4) world-from-tree-frame transform of tree ``t`` (yaw about +Y, then the position)."""
        c, s = np.cos(self.tree_yaw[t]), np.sin(self.tree_yaw[t])
        m = np.eye(4)
        m[:3, :3] = [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
        m[:3, 3] = self.tree_position[t]
        return m

    @property
    def n_level(self) -> int:
        return int(self.level_start.shape[0] - 1)

    @property
    def roots(self) -> I32:
        """Indices of the root branches (trunks), int32."""
        return np.flatnonzero(self.branch_parent < 0).astype(np.int32)

    @property
    def terminal(self) -> I32:
        """Indices of branches with no children, int32."""
        return np.flatnonzero(self.branch_n_children == 0).astype(np.int32)

    @property
    def leaf_area(self) -> F64:
        """(n_leaf,) one-sided blade area, m^2 (an ellipse: pi/4 L W)."""
        return np.pi / 4.0 * self.leaf_length * self.leaf_width

    @property
    def branch_tip(self) -> F64:
        """(n_branch, 3) rest tip positions, m."""
        return self.branch_base + self.branch_length[:, None] * self.branch_frame[:, :, 1]

    @property
    def stiffness_factor(self) -> F64:
        """(n_branch,) ``branch_stiffness_factor``, ones where it is None."""
        if self.branch_stiffness_factor is None:
            return np.ones(self.n_branch)
        return self.branch_stiffness_factor

    @property
    def branch_frequency_hz(self) -> F64:
        """(n_branch,) natural frequency of each branch on its own spring,
        ``sqrt(k / m_eff) / (2 pi)``, Hz."""
        return np.sqrt(self.branch_stiffness / self.branch_eff_mass) / (2.0 * np.pi)

    def level(self, d: int) -> I32:
        """Indices of the branches of depth ``d`` (all trees), increasing."""
        return self.level_order[int(self.level_start[d]):int(self.level_start[d + 1])]

    @property
    def has_leaves(self) -> bool:
        return self.n_leaf > 0


# ---------------------------------------------------------------------------
# construction
# ---------------------------------------------------------------------------


def _unit(v: F64) -> F64:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def frames_from_axes(parent: I32, axis: F64) -> F64:
    """Rest frames with +Y along ``axis`` (n, 3), rolled by parallel transport
    of the parent's X axis so a straight limb has no twist. Any order that
    forms a forest works: frames are built parents first, one depth level at a
    time."""
    parent = np.asarray(parent)
    n = parent.shape[0]
    depth = _check_topology(parent)
    frames = np.zeros((n, 3, 3))
    y = _unit(np.asarray(axis, np.float64))
    order = np.argsort(depth, kind="stable")
    starts = np.searchsorted(depth[order], np.arange(int(depth.max()) + 2))
    for d in range(int(depth.max()) + 1):  # build-time only: a loop over depth levels
        idx = order[starts[d]:starts[d + 1]]
        p = parent[idx]
        yi = y[idx]
        ref = np.where((p >= 0)[:, None], frames[np.maximum(p, 0), :, 0], np.array([1.0, 0.0, 0.0]))
        x = ref - np.sum(ref * yi, axis=1, keepdims=True) * yi
        bad = np.linalg.norm(x, axis=1) < 1e-6
        if bad.any():  # axis along the reference: pick another
            alt = np.where((np.abs(yi[bad, 2]) < 0.9)[:, None], np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]))
            x[bad] = alt - np.sum(alt * yi[bad], axis=1, keepdims=True) * yi[bad]
        x /= np.linalg.norm(x, axis=1, keepdims=True)
        frames[idx] = np.stack([x, yi, np.cross(x, yi)], axis=2)
    return frames


def _tree_roots(parent: NDArray[np.integer], depth: NDArray[np.int64]) -> NDArray[np.int64]:
    """(n,) index of the root (trunk) of each branch's tree."""
    root = np.arange(parent.shape[0], dtype=np.int64)
    order = np.argsort(depth, kind="stable")
    starts = np.searchsorted(depth[order], np.arange(int(depth.max()) + 2))
    for d in range(1, int(depth.max()) + 1):
        idx = order[starts[d]:starts[d + 1]]
        root[idx] = root[parent[idx]]
    return root


def _check_topology(parent: NDArray[np.integer]) -> NDArray[np.int64]:
    """Check that ``parent`` forms a forest; return each branch's depth."""
    n = parent.shape[0]
    if n == 0:
        raise ParameterError("tree: no branches (expected at least one)")
    bad = np.flatnonzero((parent < -1) | (parent >= n))
    if bad.size:
        i = int(bad[0])
        raise ParameterError(
            f"branch parent: branch {i} has parent {int(parent[i])}, out of range "
            f"(expected -1 for a root or an index in 0..{n - 1})"
        )
    self_loop = np.flatnonzero(parent == np.arange(n))
    if self_loop.size:
        raise ParameterError(f"branch parent: branch {int(self_loop[0])} is its own parent (a cycle)")
    # Walk down from the roots; a node that is never reached lies on a cycle.
    depth = np.full(n, -1, dtype=np.int64)
    depth[parent < 0] = 0
    while True:
        todo = depth < 0
        if not todo.any():
            return depth
        ready = todo & (depth[np.maximum(parent, 0)] >= 0)
        if not ready.any():
            i = int(np.flatnonzero(todo)[0])
            raise ParameterError(
                f"branch parent: branch {i} is on a cycle (following parents never reaches a root)"
            )
        depth[ready] = depth[parent[ready]] + 1


ROW_CHUNK = 1 << 18
"""Rows (leaves, rotations) a per-row numpy pass over a forest's leaves takes
at a time -- the rotation check here, the leaves' inertia of
:func:`build_model`, :func:`treesway.trees.modes.body_moments`, the
reduction's leaves (:func:`treesway.trees.lod.reduce`): their (n, 3, 3)
temporaries, 72 bytes a row each, stay a few tens of MB for a forest's 23 M
leaves instead of gigabytes; row by row the arithmetic is the same."""


def _check_rotations(name: str, rots: F64, n: int) -> None:
    """Each (3, 3) entry must be a proper rotation (orthonormal, det +1)."""
    if rots.shape != (n, 3, 3):
        raise ParameterError(f"{name}: expected shape {(n, 3, 3)}, got {rots.shape}")
    for a in range(0, n, ROW_CHUNK):
        _check_rotation_rows(name, rots[a:a + ROW_CHUNK], a)


def _check_rotation_rows(name: str, rots: F64, first: int) -> None:
    """:func:`_check_rotations` of the rows ``rots``, entry ``first`` the first of them."""
    n = rots.shape[0]
    finite = np.isfinite(rots.reshape(n, 9)).all(axis=1)
    if not finite.all():  # (the message of _check_finite_positive, the entry counted from the first row)
        raise ParameterError(f"{name}: entry {first + int(np.flatnonzero(~finite)[0])} is not finite (NaN or "
                             "infinity)")
    big = np.flatnonzero(np.abs(rots.reshape(n, 9)).max(axis=1) > 1.0 + 1e-6)
    if big.size:  # checked first: products of huge entries would overflow below
        raise ParameterError(f"{name}: entry {first + int(big[0])} is not a rotation matrix (expected orthonormal "
                             "columns with determinant +1; a rotation's entries lie in [-1, 1])")
    c = [rots[:, :, k] for k in range(3)]  # columns; row-wise dot products are much faster than einsum here
    err = np.zeros(n)
    for i in range(3):
        for k in range(i, 3):
            err = np.maximum(err, np.abs(np.sum(c[i] * c[k], axis=1) - (1.0 if i == k else 0.0)))
    det = np.sum(c[0] * np.cross(c[1], c[2]), axis=1)
    bad = np.flatnonzero((err > 1e-6) | (det < 0))
    if bad.size:
        raise ParameterError(f"{name}: entry {first + int(bad[0])} is not a rotation matrix (expected orthonormal "
                             "columns with determinant +1)")


def _check_finite_positive(name: str, values: F64, positive: bool = True) -> None:
    if not np.all(np.isfinite(values)):
        i = int(np.flatnonzero(~np.isfinite(values).reshape(len(values), -1).all(axis=1))[0])
        raise ParameterError(f"{name}: entry {i} is not finite (NaN or infinity)")
    if positive:
        bad = np.flatnonzero(values <= 0)
        if bad.size:
            i = int(bad[0])
            raise ParameterError(f"{name}: entry {i} is {float(values[i]):g}, expected a positive number")


def hinge_factor(length: F64, reach: F64) -> F64:
    """The hinge law of a straight stem split into links: each link's
    stiffness over Eq. 4's, for links ``length`` (m) whose base lies
    ``reach`` (m) below the top of the stem they belong to (``reach >=
    length``; the top link has ``reach == length``).

    A link of the chain is rigid and turns on a spring at its base, so its
    joint must carry the flexibility of its whole stretch of stem. Under a
    force ``F`` at the stem's top, an Euler-Bernoulli segment of bending
    stiffness ``E I``, from ``a`` to ``a - L`` below the top, adds
    ``F (a^2 L - a L^2 + L^3 / 3) / (E I)`` to the top's deflection; a joint
    at its base with rotational stiffness ``kappa`` adds ``F a^2 / kappa``.
    Equal for ``kappa = E I / (L (1 - lam + lam^2 / 3))``, ``lam = L / a``:
    ``3 E I / L`` for the top link (Eq. 4's cantilever, which a stem of one
    link keeps exactly) down to ``E I / L`` far below it (the hinge of a
    bending beam). Over Eq. 4's ``3 E I / L``, the factor is
    ``1 / (3 - 3 lam + lam^2)``, from 1/3 to 1. A chain of such links has the
    stem's tip deflection under a tip load exactly where its sections are
    uniform, and converges to the beam for any load as the links shorten
    (docs/physics.md, section 1)."""
    lam = np.clip(np.asarray(length, np.float64) / np.asarray(reach, np.float64), 0.0, 1.0)
    return 1.0 / (3.0 - 3.0 * lam + lam * lam)


def straight_continuation(model: TreeModel) -> NDArray[np.bool_]:
    """(n_branch,) the links that continue a straight stem split into
    several: a branch that is its parent's only child, starts at its
    parent's tip and has its parent's direction and radius (within 1e-9).
    A tree as grown in one link per stem has none; a split trunk's links
    above the first are these."""
    par = model.branch_parent
    out = np.zeros(model.n_branch, np.bool_)
    has = np.flatnonzero(par >= 0)
    if has.size == 0:
        return out
    p = par[has]
    only = model.branch_n_children[p] == 1
    tip = np.zeros((has.size, 3))
    tip[:, 1] = model.branch_length[p]
    at_tip = np.linalg.norm(model.branch_attach[has] - tip, axis=1) <= 1e-9 * np.maximum(model.branch_length[p], 1.0)
    same_axis = np.sum(model.branch_frame[has, :, 1] * model.branch_frame[p, :, 1], axis=1) >= 1.0 - 1e-9
    same_r = np.abs(model.branch_radius[has] - model.branch_radius[p]) <= 1e-9 * model.branch_radius[p]
    out[has] = only & at_tip & same_axis & same_r
    return out


def stem_links(model: TreeModel) -> NDArray[np.bool_]:
    """(n_branch,) each root and the links of its straight stem above it
    (:func:`straight_continuation`): what a tree has for a trunk."""
    par = model.branch_parent
    out = par < 0
    cont = straight_continuation(model) & (par >= 0)
    up = np.maximum(par, 0)
    while True:  # one link further up the stems each round (a split trunk has a few)
        more = out | (cont & out[up])
        if (more == out).all():
            return out
        out = more


def build_model(
    parent: NDArray[np.integer],
    base: F64,
    axis: F64,
    length: F64,
    radius: F64,
    *,
    leaf_branch: NDArray[np.integer] | None = None,
    leaf_offset: F64 | None = None,
    leaf_rot: F64 | None = None,
    leaf_length: F64 | None = None,
    leaf_width: F64 | None = None,
    plane_branch: NDArray[np.integer] | None = None,
    plane_area: F64 | None = None,
    plane_normal: F64 | None = None,
    frames: F64 | None = None,
    materials: Materials | None = None,
    name: str = "tree",
    tree_name: tuple[str, ...] | None = None,
    tree_key: tuple[str, ...] | None = None,
    tree_position: F64 | None = None,
    tree_yaw: F64 | None = None,
    lump: Lump | None = None,
    stiffness_factor: F64 | None = None,
) -> TreeModel:
    """Build a :class:`TreeModel` from plain per-branch arrays.

    Branches may come in any order that forms a forest; they are reordered
    tree by tree (trees in the order of their roots in the input), breadth-first
    inside each tree (the forest layout of the module docstring). Leaf and plane
    arrays refer to the *input* branch indices; leaves and planes are grouped by
    tree, keeping their input order within a tree.
    ``tree_name``, ``tree_key`` (one string per tree), ``tree_position``
    ((n_tree, 3), m) and ``tree_yaw`` ((n_tree,), radians) describe the trees;
    by default each tree is called ``name``, stands at its root's base and has
    no yaw.
    ``base`` is in world metres; ``leaf_offset``, ``leaf_rot`` and
    ``plane_normal`` are in the branch's local frame (see module docstring).
    ``frames`` (n, 3, 3) optionally fixes each branch's roll; by default the
    roll follows the parent (parallel transport). ``lump`` (rows in input
    order): pruned wood each branch carries (:class:`Lump`), counted in the
    effective masses. ``stiffness_factor`` (n,): each branch's stiffness
    over Eq. 4's (the links of a split stem: :func:`hinge_factor`); None
    (the default) keeps Eq. 4's everywhere, bit for bit.

    Raises :class:`ParameterError` naming the first bad entry.
    """
    mat = (materials or Materials()).validated()
    parent = np.asarray(parent)
    n = parent.shape[0]
    if parent.ndim != 1 or not np.issubdtype(parent.dtype, np.integer):
        raise ParameterError(f"branch parent: expected a 1-D array of integers, got shape {parent.shape}")
    depth = _check_topology(parent)
    for nm, arr, shape in (("branch base", base, (n, 3)), ("branch direction", axis, (n, 3)),
                           ("branch length", length, (n,)), ("branch radius", radius, (n,))):
        arr = np.asarray(arr, dtype=np.float64)
        if arr.shape != shape:
            raise ParameterError(f"{nm}: expected shape {shape}, got {arr.shape}")
        _check_finite_positive(nm, arr, positive=nm in ("branch length", "branch radius"))
    base = np.asarray(base, np.float64)
    axis = np.asarray(axis, np.float64)
    length = np.asarray(length, np.float64)
    radius = np.asarray(radius, np.float64)
    zero_axis = np.flatnonzero(np.linalg.norm(axis, axis=1) < 1e-12)
    if zero_axis.size:
        raise ParameterError(f"branch direction: entry {int(zero_axis[0])} is a zero vector")

    # ---- forest layout: tree by tree, breadth-first inside each tree -----------
    root = _tree_roots(parent, depth)
    root_ids = np.flatnonzero(parent < 0)
    tree_of_input = np.searchsorted(root_ids, root)  # tree rank by the root's input index
    order = np.lexsort((np.arange(n), depth, tree_of_input))
    new_index = np.empty(n, dtype=np.int64)
    new_index[order] = np.arange(n)
    par = np.where(parent[order] >= 0, new_index[np.maximum(parent[order], 0)], -1).astype(np.int32)
    depth_sorted = depth[order].astype(np.int32)
    base, axis, length, radius = base[order], _unit(axis[order]), length[order], radius[order]
    if frames is not None:
        frames = np.asarray(frames, np.float64)
        _check_rotations("branch frame", frames, n)
        frames = frames[order]
        along = np.abs(np.sum(frames[:, :, 1] * axis, axis=1) - 1.0)  # axis: already reordered, unit
        bad = np.flatnonzero(along > 1e-6)
        if bad.size:
            raise ParameterError(f"branch frame: entry {int(order[bad[0]])}'s column 1 is not the branch "
                                 "direction")
    else:
        frames = frames_from_axes(par, axis)
    n_level = int(depth_sorted.max()) + 1
    level_order = np.argsort(depth_sorted, kind="stable").astype(np.int32)
    level_start = np.searchsorted(depth_sorted[level_order], np.arange(n_level + 1)).astype(np.int32)
    branch_tree = tree_of_input[order].astype(np.int32)
    n_tree = int(root_ids.size)
    tree_branch_start = np.searchsorted(branch_tree, np.arange(n_tree + 1)).astype(np.int32)
    n_children = np.bincount(par[par >= 0], minlength=n).astype(np.int32)

    rel = frames.copy()
    attach = base.copy()
    has_p = par >= 0
    pf = frames[par[has_p]]
    rel[has_p] = np.einsum("nji,njk->nik", pf, frames[has_p])
    attach[has_p] = np.einsum("nji,nj->ni", pf, base[has_p] - base[par[has_p]])

    # ---- leaves and planes -------------------------------------------------
    if leaf_branch is None:
        leaf_branch = np.zeros(0, np.int32)
        leaf_offset = np.zeros((0, 3))
        leaf_rot = np.zeros((0, 3, 3))
        leaf_length = np.zeros(0)
        leaf_width = np.zeros(0)
    leaf_branch = np.asarray(leaf_branch)
    nl = leaf_branch.shape[0]
    assert leaf_offset is not None and leaf_rot is not None
    assert leaf_length is not None and leaf_width is not None
    if nl:
        if leaf_branch.min() < 0 or leaf_branch.max() >= n:
            raise ParameterError(f"leaf branch: indices must lie in 0..{n - 1}")
        shapes: tuple[tuple[str, object, tuple[int, ...]], ...] = (
            ("leaf offset", leaf_offset, (nl, 3)), ("leaf rotation", leaf_rot, (nl, 3, 3)),
            ("leaf length", leaf_length, (nl,)), ("leaf width", leaf_width, (nl,)))
        for leaf_field, leaf_arr, leaf_shape in shapes:
            if np.asarray(leaf_arr).shape != leaf_shape:
                raise ParameterError(f"{leaf_field}: expected shape {leaf_shape}, got {np.asarray(leaf_arr).shape}")
        _check_finite_positive("leaf length", np.asarray(leaf_length, np.float64))
        _check_finite_positive("leaf width", np.asarray(leaf_width, np.float64))
        _check_finite_positive("leaf offset", np.asarray(leaf_offset, np.float64), positive=False)
        _check_rotations("leaf rotation", np.asarray(leaf_rot, np.float64), nl)
    lb = new_index[leaf_branch].astype(np.int32) if nl else np.zeros(0, np.int32)
    leaf_offset = np.asarray(leaf_offset, np.float64).reshape(nl, 3)
    leaf_rot = np.asarray(leaf_rot, np.float64).reshape(nl, 3, 3)
    leaf_length = np.asarray(leaf_length, np.float64).reshape(nl)
    leaf_width = np.asarray(leaf_width, np.float64).reshape(nl)

    if plane_branch is None:
        plane_branch = np.zeros(0, np.int32)
        plane_area = np.zeros(0)
        plane_normal = np.zeros((0, 3))
    plane_branch = np.asarray(plane_branch)
    npl = plane_branch.shape[0]
    assert plane_area is not None and plane_normal is not None
    if npl:
        if plane_branch.min() < 0 or plane_branch.max() >= n:
            raise ParameterError(f"plane branch: indices must lie in 0..{n - 1}")
        _check_finite_positive("plane area", np.asarray(plane_area, np.float64))
        pn = np.asarray(plane_normal, np.float64)
        if pn.shape != (npl, 3):
            raise ParameterError(f"plane normal: expected shape {(npl, 3)}, got {pn.shape}")
        _check_finite_positive("plane normal", pn, positive=False)
        zero = np.flatnonzero(np.linalg.norm(pn, axis=1) < 1e-9)
        if zero.size:
            raise ParameterError(f"plane normal: entry {int(zero[0])} is a zero vector, expected a direction")
    pb = new_index[plane_branch].astype(np.int32) if npl else np.zeros(0, np.int32)
    plane_area = np.asarray(plane_area, np.float64).reshape(npl)
    plane_normal = _unit(np.asarray(plane_normal, np.float64).reshape(npl, 3)) if npl else np.zeros((0, 3))

    validate.tree_limits(base, length, radius, leaf_offset, leaf_length, leaf_width, plane_area)
    # ---- leaves and planes grouped by tree (stable) ---------------------------
    leaf_tree = branch_tree[lb]
    if nl and (np.diff(leaf_tree) < 0).any():
        lo_ = np.argsort(leaf_tree, kind="stable")
        lb, leaf_offset, leaf_rot = lb[lo_], leaf_offset[lo_], leaf_rot[lo_]
        leaf_length, leaf_width, leaf_tree = leaf_length[lo_], leaf_width[lo_], leaf_tree[lo_]
    plane_tree = branch_tree[pb]
    if npl and (np.diff(plane_tree) < 0).any():
        po_ = np.argsort(plane_tree, kind="stable")
        pb, plane_area, plane_normal, plane_tree = pb[po_], plane_area[po_], plane_normal[po_], plane_tree[po_]
    tree_leaf_start = np.searchsorted(leaf_tree, np.arange(n_tree + 1)).astype(np.int32)
    tree_plane_start = np.searchsorted(plane_tree, np.arange(n_tree + 1)).astype(np.int32)
    trees = _tree_metadata(n_tree, name, tree_name, tree_key, tree_position, tree_yaw,
                           base[tree_branch_start[:-1]])

    # ---- masses, stiffness, effective inertia --------------------------------
    wood_mass = mat.wood_density_kg_m3 * np.pi * radius**2 * length
    leaf_area = np.pi / 4.0 * leaf_length * leaf_width
    leaf_mass = mat.leaf_mass_per_area_kg_m2 * leaf_area
    branch_leaf_mass = (np.bincount(lb, weights=leaf_mass, minlength=n) if nl else np.zeros(n)).astype(np.float64)
    # Eq. 4 + 5: k = E b T^3 / (4 L^3), b = T = sqrt(pi) r  ->  E pi^2 r^4 / (4 L^3)
    stiffness = mat.modulus(2.0 * radius) * np.pi**2 * radius**4 / (4.0 * length**3)
    factor = None
    if stiffness_factor is not None:
        factor = np.asarray(stiffness_factor, np.float64)
        if factor.shape != (n,):
            raise ParameterError(f"stiffness factor: expected shape {(n,)}, got {factor.shape}")
        _check_finite_positive("stiffness factor", factor)
        big = np.flatnonzero(factor > 1e6)
        if big.size:
            raise ParameterError(f"stiffness factor: entry {int(big[0])} is {factor[big[0]]!r}, expected at most 1e6")
        factor = factor[order]
        stiffness = stiffness * factor

    centre = base + 0.5 * length[:, None] * axis
    # Rotational inertia about each branch's base of everything it carries
    # (isotropic point/rod approximation), walking each element's ancestors.
    inertia = wood_mass * length**2 / 3.0  # the segment itself, a rod about its end
    anc = par.astype(np.int64).copy()
    rod_self = wood_mass * length**2 / 12.0
    while (anc >= 0).any():
        m = anc >= 0
        a = anc[m]
        d2 = np.sum((centre[m] - base[a]) ** 2, axis=1)
        np.add.at(inertia, a, wood_mass[m] * d2 + rod_self[m])
        anc[m] = par[a]
    if nl:
        # Leaves as point masses, summed per bearing branch first (mass, first
        # and second moments about its base), so the walk up the ancestors is
        # per branch, not per leaf: about an ancestor's base b_a, with
        # e = b_i - b_a and x the leaf offsets from b_i,
        # sum m |x + e|^2 = Q + 2 e . S + M |e|^2.
        rel_leaf = np.empty((nl, 3))  # world offset from the branch base (a chunk at a time: no (nl, 3, 3) gather)
        for c0 in range(0, nl, ROW_CHUNK):
            c1 = c0 + ROW_CHUNK
            rel_leaf[c0:c1] = np.einsum("nij,nj->ni", frames[lb[c0:c1]], leaf_offset[c0:c1])
        lm_sum: F64 = np.bincount(lb, weights=leaf_mass, minlength=n).astype(np.float64)
        lm_first: F64 = np.stack([np.bincount(lb, weights=leaf_mass * rel_leaf[:, k], minlength=n)
                                  for k in range(3)], 1).astype(np.float64)
        lm_second: F64 = np.bincount(lb, weights=leaf_mass * np.sum(rel_leaf**2, axis=1),
                                     minlength=n).astype(np.float64)
        _carry_up(inertia, par, base, lm_sum, lm_first, lm_second)
    if lump is not None:
        lump = Lump(*(np.asarray(a, np.float64)[order] for a in (lump.mass, lump.first, lump.second,
                                                                  lump.wood_area)))
        _carry_up(inertia, par, base, lump.mass, lump.first, np.trace(lump.second, axis1=1, axis2=2))
    eff_mass = inertia / length**2
    damping = 2.0 * mat.damping_ratio * np.sqrt(stiffness * eff_mass)

    model = TreeModel(
        branch_parent=par,
        branch_depth=depth_sorted,
        level_start=level_start,
        branch_n_children=n_children,
        branch_base=base,
        branch_frame=frames,
        branch_rel_rot=rel,
        branch_attach=attach,
        branch_length=length,
        branch_radius=radius,
        branch_mass=wood_mass,
        branch_leaf_mass=branch_leaf_mass,
        branch_stiffness=stiffness,
        branch_eff_mass=eff_mass,
        branch_damping=damping,
        plane_branch=pb,
        plane_area=plane_area,
        plane_normal=plane_normal,
        leaf_branch=lb,
        leaf_offset=leaf_offset,
        leaf_rot=leaf_rot,
        leaf_length=leaf_length,
        leaf_width=leaf_width,
        tree_branch_start=tree_branch_start,
        tree_leaf_start=tree_leaf_start,
        tree_plane_start=tree_plane_start,
        branch_tree=branch_tree,
        level_order=level_order,
        materials=mat,
        name=name,
        lump=lump,
        branch_stiffness_factor=factor,
        **trees,
    )
    if factor is None:
        return model
    return _stem_damping(model)


def _stem_damping(model: TreeModel) -> TreeModel:
    """The links of each straight stem split into several
    (:func:`straight_continuation`) damped as the stem: ``c_i = 2 zeta k_i /
    omega_s``, ``omega_s = sqrt(k_s / m_s)`` the stem's own frequency as one
    link (Eq. 4 over its length at its lowest link's radius, and the inertia
    about its base of everything it carries over its length squared), where
    ``2 zeta sqrt(k_i m_i)`` would damp each link at its own, higher
    frequency (a short link under the whole crown: the first mode's
    structural damping fell from 0.023 to 0.012 on the broadleaf). For a
    stem of one link the two are the same."""
    link = straight_continuation(model)
    if not link.any():
        return model
    par = model.branch_parent
    n = model.n_branch
    first = np.arange(n)
    for d in range(1, model.n_level):  # a loop over depth levels
        lv = model.level(d)
        first[lv] = np.where(link[lv], first[par[lv]], lv)
    run = np.zeros(n)
    np.add.at(run, first, model.branch_length)
    in_run = link | (np.bincount(first, minlength=n) > 1)
    f = first[in_run]
    r = model.branch_radius[f]
    k_s = model.materials.modulus(2.0 * r) * np.pi**2 * r**4 / (4.0 * run[f] ** 3)
    m_s = model.branch_eff_mass[f] * model.branch_length[f] ** 2 / run[f] ** 2
    damping = model.branch_damping.copy()
    damping[in_run] = 2.0 * model.materials.damping_ratio * model.branch_stiffness[in_run] * np.sqrt(m_s / k_s)
    return replace(model, branch_damping=damping)


def _carry_up(inertia: F64, par: I32, base: F64, mass: F64, first: F64, second: F64) -> None:
    """Add to ``inertia`` (about each branch's base) point masses carried by
    each branch, given per branch as their mass, first moment (n, 3) and
    second moment ``sum m |x|^2`` (n,) about its base: to the branch itself,
    then to each ancestor ``a`` (with ``e = b_i - b_a``,
    ``sum m |x + e|^2 = Q + 2 e . S + M |e|^2``), per branch, not per point."""
    inertia += second
    carry = np.flatnonzero(mass > 0)
    anc = par[carry].astype(np.int64)
    while carry.size:
        m = anc >= 0
        carry, anc = carry[m], anc[m]
        e = base[carry] - base[anc]
        np.add.at(inertia, anc, second[carry] + 2.0 * np.sum(e * first[carry], axis=1)
                  + mass[carry] * np.sum(e * e, axis=1))
        anc = par[anc].astype(np.int64)


def _tree_metadata(n_tree: int, name: str, tree_name, tree_key, tree_position, tree_yaw,
                   root_base: F64) -> dict:
    """Checked per-tree names, keys and placements (defaults: see build_model)."""
    names = tuple(str(x) for x in tree_name) if tree_name is not None else (name,) * n_tree
    if tree_key is not None:
        keys = tuple(str(x) for x in tree_key)
    else:
        keys = (name,) if n_tree == 1 else tuple(f"{name}#{t}" for t in range(n_tree))
    pos = root_base.copy() if tree_position is None else np.asarray(tree_position, np.float64)
    yaw = np.zeros(n_tree) if tree_yaw is None else np.asarray(tree_yaw, np.float64)
    for what, got, want in (("tree names", len(names), n_tree), ("tree keys", len(keys), n_tree)):
        if got != want:
            raise ParameterError(f"{what}: got {got}, expected one per tree ({want})")
    if pos.shape != (n_tree, 3):
        raise ParameterError(f"tree positions: expected shape {(n_tree, 3)}, got {pos.shape}")
    if yaw.shape != (n_tree,):
        raise ParameterError(f"tree yaw: expected shape {(n_tree,)}, got {yaw.shape}")
    _check_finite_positive("tree positions", pos, positive=False)
    _check_finite_positive("tree yaw", yaw, positive=False)
    return dict(tree_name=names, tree_key=keys, tree_position=pos, tree_yaw=yaw)


def without_leaves(model: TreeModel, name: str | None = None) -> TreeModel:
    """The same skeleton with no leaves and no leaf-cluster planes (every tree
    of a forest; tree names and keys get ``-leafless``)."""
    def bare(x: str) -> str:
        return x if x.endswith("-leafless") else f"{x}-leafless"

    return build_model(
        model.branch_parent, model.branch_base, model.branch_frame[:, :, 1], model.branch_length,
        model.branch_radius, frames=model.branch_frame, materials=model.materials,
        name=name or bare(model.name), tree_name=tuple(bare(x) for x in model.tree_name),
        tree_key=tuple(bare(x) for x in model.tree_key), tree_position=model.tree_position,
        tree_yaw=model.tree_yaw, stiffness_factor=model.branch_stiffness_factor,
    )


def yaw_matrix(yaw: float) -> F64:
    """(3, 3) rotation by ``yaw`` radians about +Y (right-handed: +X toward -Z)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def forest(models: Iterable[TreeModel], offsets: F64, yaw: F64 | None = None, name: str = "forest") -> TreeModel:
    """Several models as one, tree after tree (the forest layout): model ``k``
    turned by ``yaw[k]`` radians about +Y (default 0) and then shifted by
    ``offsets[k]`` (k, 3) m. Rigid placement leaves every derived quantity
    (stiffness, effective mass, local leaf and plane data) as it was, so the
    arrays are concatenated, not rebuilt: fast for thousands of trees.
    ``models`` may be a list or any iterable of one model per row of
    ``offsets`` (a generator that grows them: each model is dropped once its
    arrays are taken, and the forest's arrays are joined one at a time, so
    the peak is the forest and its largest array, not the forest twice)."""
    offsets = np.asarray(offsets, np.float64)
    n = len(models) if isinstance(models, Sized) else (offsets.shape[0] if offsets.ndim == 2 else -1)
    if n == 0:
        raise ParameterError("forest: no trees (expected at least one model)")
    if offsets.shape != (n, 3):
        raise ParameterError(f"forest offsets: expected shape ({n}, 3), got {offsets.shape}")
    yaws = np.zeros(n) if yaw is None else np.asarray(yaw, np.float64)
    if yaws.shape != (n,):
        raise ParameterError(f"forest yaw: expected shape ({n},), got {yaws.shape}")
    _check_finite_positive("forest offsets", offsets, positive=False)
    _check_finite_positive("forest yaw", yaws, positive=False)
    cols: dict[str, list] = {k: [] for k in (
        "branch_parent", "branch_depth", "branch_n_children", "branch_base", "branch_frame", "branch_rel_rot",
        "branch_attach", "branch_length", "branch_radius", "branch_mass", "branch_leaf_mass", "branch_stiffness",
        "branch_eff_mass", "branch_damping", "plane_branch", "plane_area", "plane_normal", "leaf_branch",
        "leaf_offset", "leaf_rot", "leaf_length", "leaf_width", "branch_tree", "tree_position", "tree_yaw")}
    starts = {"branch": [0], "leaf": [0], "plane": [0]}
    names: list[str] = []
    keys: list[str] = []
    b0 = t0 = 0
    lumps: list[tuple[Lump | None, int]] = []  # each model's lump (reduced skeletons) and branch count
    factors: list[tuple[F64 | None, int]] = []  # and its stiffness factor
    materials = None
    count = 0
    for m, off, a in zip(models, offsets, yaws):
        count += 1
        if not isinstance(m, TreeModel):
            hint = f" (treesway.preset({m!r}) grows one)" if isinstance(m, str) else ""
            raise ParameterError(f"forest: tree {count - 1}: got {type(m).__name__}, expected a TreeModel{hint}")
        if materials is None:
            materials = m.materials
        lumps.append((m.lump, m.n_branch))
        factors.append((m.branch_stiffness_factor, m.n_branch))
        q = yaw_matrix(a)
        root = m.branch_parent < 0
        rel = m.branch_rel_rot.copy()
        rel[root] = q @ rel[root]
        attach = m.branch_attach.copy()
        attach[root] = attach[root] @ q.T + off
        cols["branch_parent"].append(np.where(m.branch_parent >= 0, m.branch_parent + b0, -1))
        cols["branch_base"].append(m.branch_base @ q.T + off)
        cols["branch_frame"].append(q @ m.branch_frame)
        cols["branch_rel_rot"].append(rel)
        cols["branch_attach"].append(attach)
        cols["plane_branch"].append(m.plane_branch + b0)
        cols["leaf_branch"].append(m.leaf_branch + b0)
        cols["branch_tree"].append(m.branch_tree + t0)
        cols["tree_position"].append(m.tree_position @ q.T + off)
        cols["tree_yaw"].append(m.tree_yaw + a)
        for k in ("branch_depth", "branch_n_children", "branch_length", "branch_radius", "branch_mass",
                  "branch_leaf_mass", "branch_stiffness", "branch_eff_mass", "branch_damping", "plane_area",
                  "plane_normal", "leaf_offset", "leaf_rot", "leaf_length", "leaf_width"):
            cols[k].append(getattr(m, k))
        for what, arr, base_ in (("branch", m.tree_branch_start, b0), ("leaf", m.tree_leaf_start, starts["leaf"][-1]),
                                 ("plane", m.tree_plane_start, starts["plane"][-1])):
            starts[what].extend((arr[1:] + base_).tolist())
        names.extend(m.tree_name)
        keys.extend(m.tree_key)
        b0 += m.n_branch
        t0 += m.n_tree
    if count != n:
        raise ParameterError(f"forest: {count} models for {n} offsets (expected one model per row)")
    del m  # the last model: only the pieces taken from it are kept
    assert materials is not None
    arrays = {}
    for k in list(cols):  # one array at a time, each one's pieces let go as soon as it is joined
        arrays[k] = np.concatenate(cols.pop(k))
    lump = None
    if any(lk is not None for lk, _ in lumps):  # reduced skeletons (treesway.trees.lod): their lumps, turned
        parts = []
        for (lk, nb), a in zip(lumps, yaws):
            q = yaw_matrix(a)
            lk = lk or Lump(np.zeros(nb), np.zeros((nb, 3)), np.zeros((nb, 3, 3)), np.zeros(nb))
            parts.append((lk.mass, lk.first @ q.T, q @ lk.second @ q.T, lk.wood_area))
        lump = Lump(*(np.concatenate(c) for c in zip(*parts)))
    factor = None
    if any(fa is not None for fa, _ in factors):
        factor = np.concatenate([fa if fa is not None else np.ones(nb) for fa, nb in factors])
    for k in ("branch_parent", "branch_depth", "branch_n_children", "plane_branch", "leaf_branch", "branch_tree"):
        arrays[k] = arrays[k].astype(np.int32)
    depth = arrays["branch_depth"]
    level_order = np.argsort(depth, kind="stable").astype(np.int32)
    level_start = np.searchsorted(depth[level_order], np.arange(int(depth.max()) + 2)).astype(np.int32)
    return TreeModel(
        **arrays, level_start=level_start, level_order=level_order,
        tree_branch_start=np.array(starts["branch"], np.int32), tree_leaf_start=np.array(starts["leaf"], np.int32),
        tree_plane_start=np.array(starts["plane"], np.int32), tree_name=tuple(names), tree_key=tuple(keys),
        materials=materials, name=name, lump=lump, branch_stiffness_factor=factor,
    )
