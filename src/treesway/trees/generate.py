"""Seeded procedural trees: the algorithm (the named presets are :mod:`treesway.trees.presets`).

The generator grows trees by *tip budgets*: a branch carrying ``b`` tips
forks into two children that share them (the larger child continues the
limb, the smaller one leaves at a wider angle), and a branch with a budget of
one is a terminal, leaf-bearing branch. A binary subtree with ``t`` tips has
``t - 1`` forks; further branches are single-child continuation segments
inserted into the longest limbs, which also lets limbs curve. Diameters follow
Eq. 1 from the tips down (``d^a = sum d_child^a`` with the exponent
``diameter_exponent``, 2.5 in the paper). Lengths grow with the budget
(``L ~ budget^length_exponent``).

Two architectures (``TreeParams.architecture``):

- ``decurrent`` (the paper's): the trunk carries all ``n_terminal`` tips and
  forks; the whole tree is scaled to ``height_m``.
- ``excurrent`` (conifers): one straight stem to the top, divided into
  internodes ``whorl_spacing_m`` apart; at each node a whorl of
  ``branches_per_whorl`` primary branches, evenly spread round the stem from
  a random start, leaves at an insertion angle that goes from
  ``whorl_angle_base_deg`` at the crown base to ``whorl_angle_top_deg`` at the
  top, and reaches out as far as a cone (``crown_width_ratio``) allows. Each
  primary is a tip-budget subtree (its share of the tips grows with its
  reach squared), flat when ``flat_sprays`` (side branches alternate left and
  right in the horizontal plane, as in spruce and fir).

The defaults of :class:`TreeParams` are the paper's tree; the named presets
(the paper's, ``small`` and the species) are made by
:func:`treesway.trees.presets.make_tree`.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numba import njit

from treesway import validate
from treesway.model import (
    DIAMETER_EXPONENT,
    Materials,
    TreeModel,
    _check_topology,
    build_model,
    frames_from_axes,
    hinge_factor,
)
from treesway.validate import ParameterError

UP = np.array([0.0, 1.0, 0.0])
GOLDEN_ANGLE = np.pi * (3.0 - np.sqrt(5.0))
ARCHITECTURES = ("decurrent", "excurrent")
LEAF_SHAPES = ("broad", "ovate", "needle")


MAX_HEIGHT_M = 1000.0
"""The tallest tree the generator grows, m (``TreeParams.height_m``)."""

MAX_TRUNK_SEGMENTS = 8
"""The most links ``TreeParams.trunk_segments`` splits a trunk into (the
renderer's root flare, 12 % of the trunk's height, stays on the lowest)."""

@dataclass(frozen=True)
class TreeParams:
    """Parameters of the procedural generator (lengths in m, angles in degrees).

    Attributes:
        n_terminal: leaf-bearing terminal branches. Default 546 (the paper).
        n_branch: total branches, at least ``2 * n_terminal - 1``; the extra
            ones are continuation segments. Default 1160 (the paper).
            Excurrent trees have at least their skeleton's count (the stem's
            internodes plus ``2 * n_terminal - 1`` less one per primary branch).
            A trunk split into ``trunk_segments`` links adds its
            ``trunk_segments - 1`` links above the first to the count. A
            preset's ``n_terminal`` overridden alone (``--tree-params``)
            keeps the preset's continuation segments in proportion.
        leaves_per_terminal: leaves on each terminal branch, 0-1000. Default 30.
        height_m: tree height after scaling, m. Default 10.
        trunk_fraction: share of the height below the first fork. Default 0.3.
        tip_diameter_m: diameter of a terminal branch, m. Default 0.012,
            which with Eq. 1 gives a trunk of 0.15 m for 546 tips.
        length_exponent: ``L ~ budget^length_exponent``. Default 0.2.
        major_angle_deg: angle of the continuing (larger) child to its parent.
            Default 22.
        minor_angle_deg: angle of the smaller child. Default 48.
        angle_jitter_deg: random spread of both angles. Default 8.
        split_min, split_max: range of the smaller child's share of the tip
            budget. Default 0.35-0.5.
        phototropism: pull of each new direction toward vertical (0-1).
            Default 0.2.
        droop: pull of thin branches toward the horizontal (0-1), growing as
            the budget falls. Default 0.25.
        leaf_length_m: blade length, m. Default 0.12 (a maple- or sycamore-like leaf).
        leaf_width_m: blade width, m. Default 0.085.
        leaf_size_jitter: relative spread of leaf sizes, 0-0.9. Default 0.2.
        petiole_m: petiole length (offset of the blade from the branch), m.
            Default 0.05.
        cluster_shelter: fraction of the summed leaf area that the cluster
            plane presents to the wind (leaves overlap). Default 0.5.
        planes_per_cluster: leaf-cluster planes per terminal branch (the
            paper uses 1; more is the paper's future work), 1-30. Default 1.
        materials: wood and leaf properties (:class:`Materials`).
        architecture: ``decurrent`` (forking crown, the paper's) or
            ``excurrent`` (one stem with whorls of branches: conifers).
            Default ``decurrent``.
        diameter_exponent: ``a`` of Eq. 1, ``d^a = sum d_child^a``, 1.5-3
            (2: Leonardo's rule, cross-section area kept; measured in trees
            1.8-2.3, Eloy 2011). Default 2.5 (the paper).
        roll_step_deg: turn of the fork plane about the limb from one fork
            to the next, degrees; None: the golden angle (137.5). Default None.
        flat_sprays: side branches alternate left and right in the
            horizontal plane through the limb (spruce and fir) instead of
            turning by ``roll_step_deg``. Default False.
        twig_droop: pendulous twigs: pull of a branch toward straight down,
            ``twig_droop / budget`` (terminal twigs the most), 0-1. Default 0.
        limb_bend: upward bend given to the outer half of each split limb
            segment (negative: arching down), -1 to 1. Default 0.12.
        whorl_spacing_m: excurrent: distance between whorls along the stem
            (a year's height growth), m. Default 0.5.
        branches_per_whorl: excurrent: primary branches per whorl (one more or
            less at random), 1-12. Default 5.
        whorl_angle_base_deg, whorl_angle_top_deg: excurrent: insertion angle
            of the primaries from the upward stem at the crown base and at the
            top, degrees. Default 90 and 55.
        crown_width_ratio: excurrent: crown diameter at its base over the
            crown length (a cone). Default 0.45.
        leaf_shape: how a leaf is drawn: ``broad`` (lobed, serrate),
            ``ovate`` (small, pointed, toothed), ``needle`` (a flat shoot of
            needles). Physics uses only its length and width. Default ``broad``.
        branch_clearance_m: the least gap at rest between two branches that
            share no joint (their surfaces, as capsules of their base radii),
            m: branches that come closer are turned apart after growing
            (:func:`separate_branches`), so that no pair overlaps at rest.
            Default 0.005.
        crown_squeeze: decurrent: horizontal scale of the crown (each branch
            above the trunk keeps its vertical reach, its horizontal reach
            times this), 0.2-2. Default 1 (as grown; the paper). Woodland
            crowns are narrower than open-grown ones: crown spread is about
            20-30 DBH (Hemery, Savill & Pryor 2005).
        trunk_segments: links the trunk is split into along its length (a
            count, 1-8): the decurrent trunk below the first fork, or the
            excurrent stem's bole below the first whorl, as that many equal,
            collinear links of its radius, each on the hinge law of a bending
            stem (:func:`treesway.model.hinge_factor`; docs/physics.md,
            section 1); what the trunk carries hangs from its top link, where
            it hung. With ``stem_hinges`` an excurrent stem's internodes take
            the same law. Default 1: the trunk one link on Eq. 4 (the paper).
        stem_hinges: excurrent: the stem's links (bole and internodes, a
            chain already) on the hinge law of a bending stem instead of each
            on Eq. 4's cantilever, which makes a stem of many links too stiff
            (a trunk split in ``trunk_segments`` always has it). Default False.
    """

    n_terminal: int = 546
    n_branch: int = 1160
    leaves_per_terminal: int = 30
    height_m: float = 10.0
    trunk_fraction: float = 0.3
    tip_diameter_m: float = 0.012
    length_exponent: float = 0.2
    major_angle_deg: float = 22.0
    minor_angle_deg: float = 48.0
    angle_jitter_deg: float = 8.0
    split_min: float = 0.35
    split_max: float = 0.5
    phototropism: float = 0.2
    droop: float = 0.25
    leaf_length_m: float = 0.12
    leaf_width_m: float = 0.085
    leaf_size_jitter: float = 0.2
    petiole_m: float = 0.05
    cluster_shelter: float = 0.5
    planes_per_cluster: int = 1
    materials: Materials = Materials()
    architecture: str = "decurrent"
    diameter_exponent: float = DIAMETER_EXPONENT
    roll_step_deg: float | None = None
    flat_sprays: bool = False
    twig_droop: float = 0.0
    limb_bend: float = 0.12
    whorl_spacing_m: float = 0.5
    branches_per_whorl: int = 5
    whorl_angle_base_deg: float = 90.0
    whorl_angle_top_deg: float = 55.0
    crown_width_ratio: float = 0.45
    leaf_shape: str = "broad"
    branch_clearance_m: float = 0.005
    crown_squeeze: float = 1.0
    trunk_segments: int = 1
    stem_hinges: bool = False

    def validated(self) -> TreeParams:
        validate.choice("architecture", self.architecture, ARCHITECTURES)
        validate.integer("n_terminal", self.n_terminal, min=1, max=validate.MAX_BRANCHES)
        if self.architecture == "decurrent" and self.n_terminal < 2:  # the generator splits the crown in two
            raise ParameterError(f"n_terminal: got {self.n_terminal}, expected at least 2 for a decurrent (forking) "
                                 "crown; architecture = 'excurrent' grows a single stem")
        validate.integer("n_branch", self.n_branch, min=1, max=validate.MAX_BRANCHES)
        if self.architecture == "decurrent" and self.n_branch < 2 * self.n_terminal - 1:
            raise ParameterError(
                f"n_branch: got {self.n_branch}, expected at least 2 * n_terminal - 1 = "
                f"{2 * self.n_terminal - 1} (a binary tree with {self.n_terminal} tips has "
                f"{self.n_terminal - 1} forks)"
            )
        validate.integer("leaves_per_terminal", self.leaves_per_terminal, min=0, max=1000)
        # upper bounds well beyond any tree (the tallest stand about 116 m), so no size overflows the geometry
        validate.number("height_m", self.height_m, min=0.0, min_inclusive=False, max=MAX_HEIGHT_M, unit="m")
        validate.number("trunk_fraction", self.trunk_fraction, min=0.01, max=0.9)
        validate.number("tip_diameter_m", self.tip_diameter_m, min=0.0, min_inclusive=False, max=1.0, unit="m")
        validate.number("split_min", self.split_min, min=0.0, max=0.5)
        validate.number("split_max", self.split_max, min=self.split_min, max=0.5)
        for key in ("leaf_length_m", "leaf_width_m"):
            validate.number(key, getattr(self, key), min=0.0, min_inclusive=False, max=validate.MAX_LEAF_SIZE_M,
                            unit="m")
        validate.number("cluster_shelter", self.cluster_shelter, min=0.0, min_inclusive=False, max=1.0)
        validate.integer("planes_per_cluster", self.planes_per_cluster, min=1, max=30)
        validate.number("length_exponent", self.length_exponent, min=0.0, max=2.0)
        validate.number("crown_squeeze", self.crown_squeeze, min=0.2, max=2.0)
        validate.number("major_angle_deg", self.major_angle_deg, min=0.0, max=180.0, unit="degrees")
        validate.number("minor_angle_deg", self.minor_angle_deg, min=0.0, max=180.0, unit="degrees")
        validate.number("angle_jitter_deg", self.angle_jitter_deg, min=0.0, max=90.0, unit="degrees")
        validate.number("phototropism", self.phototropism, min=0.0, max=1.0)
        validate.number("droop", self.droop, min=0.0, max=1.0)
        validate.number("leaf_size_jitter", self.leaf_size_jitter, min=0.0, max=0.9)
        validate.number("petiole_m", self.petiole_m, min=0.0, max=validate.MAX_LEAF_SIZE_M, unit="m")
        if not isinstance(self.materials, Materials):
            raise ParameterError(f"materials: got {self.materials!r}, expected a Materials")
        self.materials.validated()
        validate.choice("architecture", self.architecture, ARCHITECTURES)
        validate.number("diameter_exponent", self.diameter_exponent, min=1.5, max=3.0)
        if self.roll_step_deg is not None:
            validate.number("roll_step_deg", self.roll_step_deg, min=0.0, max=360.0, unit="degrees")
        for switch in ("flat_sprays", "stem_hinges"):  # a numpy bool kept as Python's (frozen: set in place)
            object.__setattr__(self, switch, validate.boolean(switch, getattr(self, switch), "true or false"))
        validate.number("twig_droop", self.twig_droop, min=0.0, max=1.0)
        validate.number("limb_bend", self.limb_bend, min=-1.0, max=1.0)
        validate.number("whorl_spacing_m", self.whorl_spacing_m, min=0.01, max=self.height_m, unit="m")
        validate.integer("branches_per_whorl", self.branches_per_whorl, min=1, max=12)
        validate.number("whorl_angle_base_deg", self.whorl_angle_base_deg, min=0.0, max=150.0, unit="degrees")
        validate.number("whorl_angle_top_deg", self.whorl_angle_top_deg, min=0.0, max=150.0, unit="degrees")
        validate.number("crown_width_ratio", self.crown_width_ratio, min=0.01, max=3.0)
        validate.choice("leaf_shape", self.leaf_shape, LEAF_SHAPES)
        validate.number("branch_clearance_m", self.branch_clearance_m, min=0.0, max=1.0, unit="m")
        validate.integer("trunk_segments", self.trunk_segments, min=1, max=MAX_TRUNK_SEGMENTS)
        self._check_size()
        return self

    def estimated_counts(self) -> tuple[int, int]:
        """The branches and leaves the generator will make, from the
        parameters alone (before anything is generated; an excurrent tree's
        whorls vary by one branch, so its count is rounded up)."""
        if self.architecture == "excurrent":
            n_whorl = max(1, int((1.0 - self.trunk_fraction) * self.height_m / self.whorl_spacing_m))
            n_prim = n_whorl * (self.branches_per_whorl + 1)
            n_tip = max(self.n_terminal - 1, n_prim)
            n_branch = max(self.n_branch, n_whorl + 1 + 2 * n_tip)
            n_terminal = n_tip + 1
        else:
            n_branch = max(self.n_branch, 2 * self.n_terminal - 1)
            n_terminal = self.n_terminal
        return int(n_branch) + self.trunk_segments - 1, int(n_terminal * self.leaves_per_terminal)

    def estimated_seconds(self) -> float:
        """Rough computing time of :func:`generate_tree` for these parameters,
        s, from :meth:`estimated_counts` (before anything is generated):
        :data:`GENERATE_S_PER_BRANCH` and :data:`GENERATE_S_PER_LEAF`, and for a
        stem with whorls :data:`GENERATE_S_PER_BRANCH_PAIR` times the branches
        squared (its close pairs grow faster than its branches: 100 m with
        whorls 0.01 m apart has 2.7 million)."""
        n_branch, n_leaf = self.estimated_counts()
        t = GENERATE_S_PER_BRANCH * n_branch + GENERATE_S_PER_LEAF * n_leaf
        if self.architecture == "excurrent":
            t += GENERATE_S_PER_BRANCH_PAIR * float(n_branch) ** 2
        return t

    def _check_size(self) -> None:
        """Refuse a tree larger than the documented counts or than the memory
        the machine has now, before it is generated (a generator run out of
        memory is killed without a word)."""
        n_branch, n_leaf = self.estimated_counts()
        keys = ("whorl_spacing_m, branches_per_whorl, height_m and n_terminal" if self.architecture == "excurrent"
                else "n_terminal and n_branch")
        if n_branch > validate.MAX_BRANCHES:
            raise ParameterError(f"{keys}: the tree would have about {n_branch} branches, expected at most "
                                 f"{validate.MAX_BRANCHES}")
        if n_leaf > validate.MAX_LEAVES:
            raise ParameterError(f"leaves_per_terminal and {keys}: the tree would have about {n_leaf} leaves, "
                                 f"expected at most {validate.MAX_LEAVES}")
        need = GENERATE_BYTES_PER_BRANCH * n_branch + GENERATE_BYTES_PER_LEAF * n_leaf
        avail = validate.available_memory_bytes()
        if avail is not None and need > avail:
            raise ParameterError(f"{keys}: generating a tree of about {n_branch} branches and {n_leaf} leaves "
                                 f"needs about {need / 2**30:.3g} GiB of memory, and {avail / 2**30:.3g} GiB is "
                                 "available; make it smaller")


# ---------------------------------------------------------------------------
# vector helpers: rows of 3-vectors
# ---------------------------------------------------------------------------


GENERATE_BYTES_PER_BRANCH = 4000
"""Peak memory of the generator per branch, bytes (rough; see :meth:`TreeParams.estimated_counts`)."""
GENERATE_BYTES_PER_LEAF = 500
"""Peak memory of the generator per leaf, bytes (measured, rough: 0.3 GB for 40,000 branches and 600,000 leaves)."""


GENERATE_S_PER_BRANCH = 1e-4
"""Generator time per branch, s (measured, rough: a broadleaf of 60,000 branches and 900,000 leaves in 5 s)."""
GENERATE_S_PER_LEAF = 1e-6
"""Generator time per leaf, s (rough)."""
GENERATE_S_PER_BRANCH_PAIR = 7e-9
"""Generator time of a stem with whorls per (estimated) branch squared, s
(measured on one core of a loaded 2-core machine, 100 m tall: 0.6 s with
whorls 0.1 m apart, 12 s at 0.02 m, 53 s at 0.01 m; 150 m at 0.01 m, 132 s)."""


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product (``np.cross`` without its per-call overhead)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product, (n, 1)."""
    return (a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2])[:, None]


def _local(frames: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``frames[i].T @ v[i]`` for each row: world vectors into branch-local coordinates."""
    return frames[:, 0, :] * v[:, 0:1] + frames[:, 1, :] * v[:, 1:2] + frames[:, 2, :] * v[:, 2:3]


def _rotate(v: np.ndarray, axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues rotation of the rows ``v`` about the unit rows ``axis`` by ``angle`` (one per row)."""
    c = np.cos(angle)[:, None]
    s = np.sin(angle)[:, None]
    return v * c + _cross(axis, v) * s + axis * _dot(axis, v) * (1.0 - c)


def _perp(v: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to each row of ``v``."""
    ref = np.where(np.abs(v[:, :1]) < 0.9, np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]))
    return _unit(_cross(v, ref))


def _levels(depth: np.ndarray) -> list[np.ndarray]:
    """Indices of each depth level, increasing within a level."""
    order = np.argsort(depth, kind="stable")
    starts = np.searchsorted(depth[order], np.arange(int(depth.max()) + 2))
    return [order[starts[d]:starts[d + 1]] for d in range(int(depth.max()) + 1)]


# ---------------------------------------------------------------------------
# random draws
# ---------------------------------------------------------------------------

UNIFORM, NORMAL = 0, 1


@njit(cache=True)
def _draw_table(rng, n_rows, kinds):  # pragma: no cover - compiled
    """(n_rows, len(kinds)) draws made row by row, in the order a loop of
    scalar ``rng.random()`` (kind 0) and ``rng.standard_normal()`` (kind 1)
    calls would make them: the stream of the per-branch and per-leaf loops,
    in one call. ``low + (high - low) * u`` then equals ``rng.uniform(low, high)``."""
    out = np.empty((n_rows, kinds.size))
    for i in range(n_rows):
        for k in range(kinds.size):
            out[i, k] = rng.random() if kinds[k] == UNIFORM else rng.standard_normal()
    return out


def _draws(rng: np.random.Generator, n_rows: int, kinds: tuple[int, ...]) -> np.ndarray:
    if n_rows == 0:
        return np.zeros((0, len(kinds)))
    return _draw_table(rng, n_rows, np.array(kinds, np.int64))


# per fork: the smaller child's share; then angle and roll of the major child, of the minor child
_FORK_DRAWS = (UNIFORM, NORMAL, NORMAL, NORMAL, NORMAL)
# per leaf: azimuth jitter, petiole direction (3), blade tilt, size
_LEAF_DRAWS = (UNIFORM, NORMAL, NORMAL, NORMAL, NORMAL, UNIFORM)


# ---------------------------------------------------------------------------
# the generator
# ---------------------------------------------------------------------------


GENERATOR_COMPILE_S = 12
"""About how long the first tree grown after installing waits for numba to
compile the generator's kernels (its own and the capsule queries it keeps
branches apart with), s: 12.4 s measured on a 2-core VM with an empty cache,
0.9 s for the whole tree once they are cached."""

_SAID_COMPILING = [False]


def _announced_kernels() -> tuple[Any, ...]:
    """The kernels whose on-disk cache :func:`_say_compiling` checks: those
    every tree calls (a kernel only some crowns call, ``_boxes_touching``,
    would be missing from the cache of a user who grew none of them, and the
    line would come on every run)."""
    from treesway.contacts import capsules

    return capsules._grid_pairs, capsules._closest_many, _draw_table


def _say_compiling() -> None:
    """Say on stderr, once per process, that the generator's kernels are
    compiling, when numba's on-disk cache lacks them (a notebook's first
    cell otherwise waits silently)."""
    if _SAID_COMPILING[0]:
        return
    _SAID_COMPILING[0] = True
    from treesway.progress import kernels_cached, note

    # (a kernel compiled in this process already: nothing to say of it)
    if kernels_cached(d for d in _announced_kernels() if not d.signatures) is False:
        note(f"growing a tree: compiling the generator's kernels, once, about {GENERATOR_COMPILE_S} s on 2 cores "
             "(numba; later runs load them from its on-disk cache) ...")


def generate_tree(params: TreeParams | None = None, seed: int = 0, name: str = "tree") -> TreeModel:
    """Grow a tree; the same ``params`` and ``seed`` give the same tree."""
    if params is not None and not isinstance(params, TreeParams):
        hint = f" (treesway.preset({params!r}) grows a preset)" if isinstance(params, str) else ""
        raise ParameterError(f"generate_tree: params: got {type(params).__name__}, expected a TreeParams{hint}")
    p = (params or TreeParams()).validated()
    _say_compiling()
    seed = validate.integer("seed", seed, min=0, max=validate.MAX_SEED)
    rng = np.random.default_rng(seed)

    # ---- 1. skeleton: topology, directions, lengths ------------------------
    if p.architecture == "excurrent":
        par, axis, length, bud, n_stem = _excurrent_skeleton(p, rng)
    else:
        direction0 = UP + 0.03 * rng.standard_normal(3)
        direction0 /= np.linalg.norm(direction0)
        roll0 = rng.uniform(0, 2 * np.pi)
        par, axis, bud = _budget_skeleton(p, rng, np.array([p.n_terminal]), direction0[None], np.array([roll0]))
        length = bud ** p.length_exponent
        length *= rng.uniform(0.85, 1.15, size=length.shape)
        n_stem = 1

    # ---- 2. continuation segments: split the longest limbs (not the stem) ---
    n_extra = p.n_branch - par.size
    if n_extra > 0:
        par, axis, length, bud = _insert_continuations(par, axis, length, bud, n_extra, rng, n_stem, p.limb_bend)

    if p.architecture == "decurrent" and p.crown_squeeze != 1.0:
        # a narrower (or wider) crown: every branch above the trunk leans
        # toward (away from) the vertical, its vertical reach kept
        grown = axis[1:] * length[1:, None]
        grown[:, [0, 2]] *= p.crown_squeeze
        length[1:] = np.linalg.norm(grown, axis=1)
        axis[1:] = grown / length[1:, None]

    # ---- 3. positions, trunk length, scale to height ----------------------
    levels = _levels(_check_topology(par))
    base = np.zeros((par.size, 3))

    def place() -> np.ndarray:
        for lv in levels[1:]:  # a loop over depth levels
            q = par[lv]
            base[lv] = base[q] + length[q][:, None] * axis[q]
        return base + length[:, None] * axis

    if p.architecture == "decurrent":
        # Trunk length relative to the crown: place, measure the crown, then
        # fix the trunk so that it is trunk_fraction of the total.
        for _ in range(2):
            tips = place()
            crown_top = tips[:, 1].max() - tips[0, 1]
            length[0] = p.trunk_fraction / (1.0 - p.trunk_fraction) * crown_top
    tips = place()
    scale = p.height_m / tips[:, 1].max()
    base *= scale
    length *= scale

    # ---- 4. diameters by Eq. 1 from the tips down --------------------------
    n_child = np.bincount(par[par >= 0], minlength=par.size)
    terminals = np.flatnonzero(n_child == 0)
    diam = np.zeros(par.size)
    diam[terminals] = p.tip_diameter_m * rng.uniform(0.9, 1.1, size=terminals.size)
    diam = _eq1_diameters(par, levels, diam, p.diameter_exponent)

    # ---- 5. no two branches overlapping at rest ----------------------------
    base, axis, _unresolved = separate_branches(par, base, axis, length, diam / 2.0, p.branch_clearance_m, n_stem)

    # ---- 6. the trunk as a chain of links (the pose as it was) --------------
    stem = np.zeros(1, np.int64)  # the stem's links, base to top
    if p.architecture == "excurrent" and p.stem_hinges:
        stem = np.arange(n_stem)
    factor = None
    if p.trunk_segments > 1:
        par, base, axis, length, diam, links = split_link(par, base, axis, length, diam, 0, p.trunk_segments)
        stem = np.concatenate([links, stem[1:]])
    if stem.size > 1:
        factor = np.ones(par.size)
        reach = np.cumsum(length[stem][::-1])[::-1]  # from each link's base to the stem's top
        factor[stem] = hinge_factor(length[stem], reach)

    # ---- 7. leaves and cluster planes ------------------------------------
    frames = frames_from_axes(par, axis)
    model_kwargs = _foliage(p, par, base, axis, length, diam / 2.0, terminals, rng, frames)
    return build_model(par, base, axis, length, diam / 2.0, frames=frames, materials=p.materials, name=name,
                       tree_key=(tree_key(name, p, seed),), tree_position=np.zeros((1, 3)),
                       stiffness_factor=factor, **model_kwargs)


def split_link(par: np.ndarray, base: np.ndarray, axis: np.ndarray, length: np.ndarray, diam: np.ndarray,
               i: int, n: int) -> tuple[np.ndarray, ...]:
    """Branch ``i`` as ``n`` equal, collinear links of its diameter: ``i``
    keeps the lowest, the others are appended (rows ``size .. size + n - 2``)
    and the last takes over ``i``'s children, which start where they started
    (every branch starts at its parent's tip). Returns the new parent, base,
    axis, length, diameter arrays and the links' indices, base to top."""
    n0 = par.size
    links = np.concatenate([[i], np.arange(n0, n0 + n - 1)]).astype(np.int64)
    step = length[i] / n
    new_par = np.concatenate([par, links[:-1]])
    new_par[np.flatnonzero(par == i)] = links[-1]
    new_len = np.concatenate([length, np.full(n - 1, step)])
    new_len[i] = step
    k = np.arange(1, n)
    new_base = np.concatenate([base, base[i] + (k * step)[:, None] * axis[i]])
    new_axis = np.concatenate([axis, np.repeat(axis[i][None], n - 1, axis=0)])
    new_diam = np.concatenate([diam, np.full(n - 1, diam[i])])
    return new_par, new_base, new_axis, new_len, new_diam, links


def tree_key(name: str, params: TreeParams, seed: int) -> str:
    """Identity of a generated tree's geometry: the same name, parameters and
    seed give the same tree (``TreeModel.tree_key``)."""
    import hashlib

    digest = hashlib.sha1(repr(params).encode()).hexdigest()[:10]
    return f"{name}#{seed}#{digest}"


SEPARATION_ROUNDS = 40
"""Rounds of :func:`separate_branches` before it gives up on a pair."""
SEPARATION_MAX_TURN = 0.3
"""Largest turn of one branch in one round of :func:`separate_branches`, radians."""


def separate_branches(par: np.ndarray, base: np.ndarray, axis: np.ndarray, length: np.ndarray, radius: np.ndarray,
                      clearance: float, n_fixed: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Turn branches apart until no two that share no joint come closer than
    ``r_i + r_j + clearance`` m at rest (their axes as segments).

    For each such pair, one branch of the two chains (either branch, or its
    parent or grandparent) is turned about its base, which carries its
    subtree along, by the overlap plus a fifth: among those that a turn of
    at most :data:`SEPARATION_MAX_TURN` separates, the one turned least often
    so far (a twig wedged between two others then pushes them aside instead
    of swinging from one to the other), then the one with the smallest
    subtree. The first ``n_fixed`` branches (the trunk or stem) never turn.
    Rounds repeat, each on the pose the last one left, until no pair is left,
    a round turns nothing (the next would be the same) or
    :data:`SEPARATION_ROUNDS` have run. The roots keep their ``base``; the
    other bases follow from the axes and lengths, one depth level at a time.

    Returns:
        the new ``base`` and ``axis`` (copies), and the (p, 2) pairs still
        too close (none for every preset).
    """
    from treesway.contacts import capsule_pairs, closest_points

    axis = np.array(axis, np.float64)
    base = np.array(base, np.float64)
    levels = _levels(_check_topology(par))
    size = np.ones(par.size, np.int64)  # branches in each subtree
    for lv in levels[:0:-1]:
        np.add.at(size, par[lv], size[lv])

    def place() -> np.ndarray:
        for lv in levels[1:]:  # a loop over depth levels
            q = par[lv]
            base[lv] = base[q] + length[q][:, None] * axis[q]
        return base + length[:, None] * axis

    par_list = [int(x) for x in par]  # walked up branch by branch: Python ints, not numpy scalars
    turns = np.zeros(par.size, np.int64)  # how often each branch has turned
    pairs = np.zeros((0, 2), np.int64)
    last: tuple[np.ndarray, ...] | None = None  # the last round's pairs and their closest points
    changed = np.zeros(par.size, bool)  # the branches the last round moved (turned, or carried along)
    for _ in range(SEPARATION_ROUNDS):  # a loop over rounds; each round a loop over the (few) pairs
        tip = place()
        def may_turn(pairs, dist, vec, s_i, s_j):
            return _may_turn(pairs, dist, vec, s_i, s_j, par, axis, length, radius, clearance, n_fixed)

        if last is None or np.count_nonzero(changed) > par.size // 4:
            pairs = capsule_pairs(base, tip, radius, par, clearance)
            if pairs.shape[0] == 0:
                break
            dist, vec, s_i, s_j = closest_points(pairs, base, tip)
            keep = may_turn(pairs, dist, vec, s_i, s_j)
        else:  # the same pairs, found again only where a branch moved
            pairs, dist, vec, s_i, s_j, keep = _moved_pairs(last, changed, base, tip, radius, par, clearance,
                                                            may_turn)
            if pairs.shape[0] == 0:
                break
        last = (pairs, dist, vec, s_i, s_j, keep)
        pairs_left, dist, vec, s_i, s_j = pairs[keep], dist[keep], vec[keep], s_i[keep], s_j[keep]
        moved: set[int] = set()
        for (i, j), d, v, si, sj in zip(pairs_left.tolist(), dist, vec, s_i, s_j):
            if _chain_moved(par_list, i, moved, n_fixed) or _chain_moved(par_list, j, moved, n_fixed):
                continue  # stale: a branch it hangs from turned this round
            need = 1.2 * (radius[i] + radius[j] + clearance - d) + 1e-4
            if d > 1e-9:
                n = v / d
            else:
                n = np.cross(axis[i], axis[j])
                n = n / np.linalg.norm(n) if np.linalg.norm(n) > 1e-9 else _perp(axis[i][None])[0]
            best = None
            for b0, away, frac in ((i, n, si), (j, -n, sj)):
                b, lever = b0, frac * length[b0]
                for _up in range(3):  # the branch, its parent, its grandparent
                    if b < n_fixed or b < 0:
                        break
                    perp = away - np.dot(away, axis[b]) * axis[b]
                    reach = lever * np.linalg.norm(perp)
                    if reach > 1e-9 and need / reach <= SEPARATION_MAX_TURN:
                        key = (int(turns[b]), int(size[b]), need / reach)
                        if best is None or key < best[0]:
                            best = (key, b, perp / np.linalg.norm(perp))
                    lever = length[par[b]] if par[b] >= 0 else 0.0
                    b = int(par[b])
            if best is None:
                continue
            (_, _, turn), b, perp = best
            axis[b] = _unit((axis[b] + np.tan(turn) * perp)[None])[0]
            moved.add(b)
            turns[b] += 1
        if not moved:  # nothing turned: every later round would find these pairs again and turn nothing
            break
        changed[:] = False
        changed[list(moved)] = True
        for lv in levels[1:]:  # a turned branch carries its subtree
            changed[lv] |= changed[par[lv]]
    else:
        tip = place()
        pairs = capsule_pairs(base, tip, radius, par, clearance)
    place()
    return base, axis, pairs


def _moved_pairs(last: tuple[np.ndarray, ...], changed: np.ndarray, base: np.ndarray, tip: np.ndarray,
                 radius: np.ndarray, par: np.ndarray, clearance: float, may_turn) -> tuple[np.ndarray, ...]:
    """The pairs of :func:`treesway.contacts.capsule_pairs` in this pose, their
    closest points and :func:`_may_turn`, from the last round's (``last``)
    where only the branches ``changed`` moved: a pair of two unmoved branches
    is as it was (the same pose, and the same ancestors' axes, so the same
    numbers bit for bit); the pairs with a moved branch are found again (a
    box test of each moved branch against all, the same joints left out, then
    the same exact distance test) and merged in, sorted by (i, j) as
    ``capsule_pairs`` sorts them. Far cheaper than a new grid when a round
    turns a few branches of thousands."""
    from treesway.contacts import closest_points

    n = par.size
    pairs, dist, vec, s_i, s_j, turn = last
    stay = ~(changed[pairs[:, 0]] | changed[pairs[:, 1]])
    g = radius + 0.5 * clearance + 1e-6  # each box grown as the grid grows it, and a margin: a superset
    lo = np.minimum(base, tip) - g[:, None]
    hi = np.maximum(base, tip) + g[:, None]
    cand = _boxes_touching(np.flatnonzero(changed), changed, lo, hi, np.ascontiguousarray(par, np.int64))
    d_new, vec_new, si_new, sj_new = closest_points(cand, base, tip)
    near = d_new < radius[cand[:, 0]] + radius[cand[:, 1]] + clearance
    cand, d_new, vec_new, si_new, sj_new = cand[near], d_new[near], vec_new[near], si_new[near], sj_new[near]
    order = np.argsort(cand[:, 0] * n + cand[:, 1])
    new = [a[order] for a in (cand, d_new, vec_new, si_new, sj_new)]
    new.append(may_turn(*new))
    kept = [a[stay] for a in (pairs, dist, vec, s_i, s_j, turn)]
    at = np.searchsorted(kept[0][:, 0] * n + kept[0][:, 1], new[0][:, 0] * n + new[0][:, 1])
    return tuple(np.insert(a, at, b, axis=0) for a, b in zip(kept, new))


@njit(cache=True)
def _boxes_touching(moved, is_moved, lo, hi, parent):  # pragma: no cover - compiled
    """(p, 2) pairs (i < j) of a branch of ``moved`` and any other whose
    boxes overlap, not at a joint (parent and child, or children of one
    fork), each pair once."""
    n = lo.shape[0]
    out = np.empty((max(16, 8 * moved.size), 2), np.int64)
    m = 0
    for c in moved:
        for j in range(n):
            if j == c or (is_moved[j] and j < c):
                continue  # itself, or a pair listed from j
            if (lo[c, 0] > hi[j, 0] or lo[j, 0] > hi[c, 0] or lo[c, 1] > hi[j, 1] or lo[j, 1] > hi[c, 1]
                    or lo[c, 2] > hi[j, 2] or lo[j, 2] > hi[c, 2]):
                continue
            if parent[c] == j or parent[j] == c or (parent[c] == parent[j] and parent[c] >= 0):
                continue
            if m == out.shape[0]:
                grown = np.empty((2 * m, 2), np.int64)
                grown[:m] = out[:m]
                out = grown
            out[m, 0] = min(c, j)
            out[m, 1] = max(c, j)
            m += 1
    return out[:m]


def _may_turn(pairs: np.ndarray, dist: np.ndarray, vec: np.ndarray, s_i: np.ndarray, s_j: np.ndarray,
              par: np.ndarray, axis: np.ndarray, length: np.ndarray, radius: np.ndarray, clearance: float,
              n_fixed: int) -> np.ndarray:
    """(p,) True for the pairs of a round of :func:`separate_branches` that a
    turn may separate: those for which one of the six branches it tries (each
    branch of the pair, its parent or grandparent) needs a turn of at most
    :data:`SEPARATION_MAX_TURN`, computed for all pairs at once from the pose
    at the start of the round. A pair it drops would find no branch to turn
    in the loop (a pair whose branch or ancestor turned earlier in the round
    is skipped there, so the start of the round is the pose the loop would
    use): it changes nothing, and the loop then only walks the pairs that may
    (a tall conifer with whorls centimetres apart has hundreds of thousands
    of pairs that no turn separates, touching at the stem). The test keeps a
    margin of 1e-6 over the loop's own, so rounding never drops a pair the
    loop would turn; pairs at a distance of 1e-9 m or less are always kept."""
    if pairs.shape[0] == 0:
        return np.zeros(0, bool)
    i, j = pairs[:, 0], pairs[:, 1]
    need = 1.2 * (radius[i] + radius[j] + clearance - dist) + 1e-4
    safe = np.where(dist > 1e-9, dist, 1.0)
    n = vec / safe[:, None]
    keep = dist <= 1e-9
    slack = 1.0 + 1e-6
    par_or_self = np.where(par >= 0, par, 0)
    for b0, away, frac in ((i, n, s_i), (j, -n, s_j)):
        b = b0.copy()
        lever = frac * length[b0]
        ok = np.ones(b.size, bool)
        for _up in range(3):
            ok &= (b >= n_fixed) & (b >= 0)
            bb = np.where(ok, b, 0)
            ax = axis[bb]
            perp = away - np.einsum("pk,pk->p", away, ax)[:, None] * ax
            reach = lever * np.sqrt(np.einsum("pk,pk->p", perp, perp))
            keep |= ok & (reach * slack > 1e-9) & (need <= SEPARATION_MAX_TURN * reach * slack)
            up = par[bb]
            lever = np.where(up >= 0, length[par_or_self[bb]], 0.0)
            b = up
    return keep


def _chain_moved(par: list[int], i: int, moved: set[int], n_fixed: int = 0) -> bool:
    """Branch ``i`` or one of its ancestors is in ``moved``. The walk stops at
    the first ``n_fixed`` branches (the stem: they never turn), so a branch on
    a conifer's stem of thousands of internodes costs its own subtree's depth."""
    while i >= n_fixed:
        if i in moved:
            return True
        i = par[i]
    return False


def _horizontal_side(d: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to each row of ``d`` and horizontal (any
    perpendicular for a vertical row)."""
    h = _cross(UP[None, :], d)
    n = np.linalg.norm(h, axis=1)
    out = _perp(d)
    ok = n > 1e-6
    out[ok] = h[ok] / n[ok, None]
    return out


def _budget_skeleton(p: TreeParams, rng: np.random.Generator, root_budget: np.ndarray, root_axis: np.ndarray,
                     root_roll: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Binary forks by tip budgets below one or more roots (parent -1): parent
    index, unit direction and tip budget of each branch; the roots are the
    first rows and children come after their parent. The budgets are split in
    a loop over forks on integers only; the directions are then computed one
    depth level at a time."""
    n_root = root_budget.size
    n_fork = int(root_budget.sum()) - n_root
    draws = _draws(rng, n_fork, _FORK_DRAWS)
    share = (p.split_min + (p.split_max - p.split_min) * draws[:, 0]).tolist()

    parent = [-1] * n_root
    budget = [int(b) for b in root_budget]
    depth = [0] * n_root
    root_of = list(range(n_root))
    # fork f splits branch fork_node[f] into branches n_root + 2f (major) and n_root + 2f + 1 (minor)
    fork_node: list[int] = []
    stack = list(range(n_root))[::-1]
    while stack:
        i = stack.pop()
        b = budget[i]
        if b == 1:
            continue
        b_minor = min(max(round(b * share[len(fork_node)]), 1), b // 2)
        fork_node.append(i)
        parent += [i, i]
        budget += [b - b_minor, b_minor]
        depth += [depth[i] + 1, depth[i] + 1]
        root_of += [root_of[i], root_of[i]]
        stack += [len(parent) - 2, len(parent) - 1]

    par = np.array(parent, np.int64)
    bud = np.array(budget, np.float64)
    total = np.asarray(root_budget, np.float64)[np.array(root_of)]  # the budget of each branch's root
    axis = np.zeros((par.size, 3))
    roll = np.zeros(par.size)
    axis[:n_root], roll[:n_root] = root_axis, root_roll
    forks = np.array(fork_node, np.int64)
    jit = np.radians(p.angle_jitter_deg)
    if p.flat_sprays:
        roll_step = np.pi
    else:
        roll_step = GOLDEN_ANGLE if p.roll_step_deg is None else np.radians(p.roll_step_deg)
    if forks.size == 0:
        return par, axis, bud
    for f in _levels(np.array(depth)[forks]):  # a loop over depth levels
        i = forks[f]
        d = axis[i]
        side = _rotate(_horizontal_side(d) if p.flat_sprays else _perp(d), d, roll[i])
        cross = _cross(d, side)
        cross_norm = np.linalg.norm(cross, axis=1, keepdims=True)
        for k, (ang, sgn) in enumerate(((p.major_angle_deg, -1.0), (p.minor_angle_deg, 1.0))):
            c = n_root + 2 * f + k
            a = np.radians(ang) + jit * draws[f, 1 + 2 * k]
            nd = _rotate(d, cross * sgn / cross_norm, a)
            frac = 1.0 - bud[c] / total[c]
            nd = _unit(nd + p.phototropism * UP)
            horiz = nd - nd[:, 1:2] * UP
            h = np.linalg.norm(horiz, axis=1, keepdims=True)
            ok = h[:, 0] > 1e-6
            nd[ok] = _unit(nd[ok] + p.droop * frac[ok, None] ** 3 * (horiz[ok] / h[ok] - nd[ok]))
            if p.twig_droop > 0.0:  # pendulous: thin twigs hang
                w = (p.twig_droop / bud[c])[:, None]
                nd = _unit((1.0 - w) * nd - w * UP + 1e-3 * _horizontal_side(nd))
            axis[c] = nd
            roll[c] = roll[i] + roll_step + 0.3 * draws[f, 2 + 2 * k]
    return par, axis, bud


def _excurrent_skeleton(p: TreeParams, rng: np.random.Generator):
    """One stem of internodes ``whorl_spacing_m`` long from the crown base
    (``trunk_fraction`` of the height) to the top, a whorl of primary branches
    at each node, each a tip-budget subtree scaled to the reach of a conical
    crown. Returns parent, unit direction, length (m), budget and the number
    of stem segments (the first rows: 0 the bole, the last the leader)."""
    h = p.height_m
    z0 = p.trunk_fraction * h
    n_whorl = max(1, int((h - z0) / p.whorl_spacing_m))
    gaps = p.whorl_spacing_m * rng.uniform(0.85, 1.15, size=n_whorl - 1)
    z = z0 + np.concatenate([[0.0], np.cumsum(gaps)])
    z = z[z < h - 0.3 * p.whorl_spacing_m]
    n_whorl = z.size
    n_stem = n_whorl + 1
    stem_len = np.diff(np.concatenate([[0.0], z, [h]]))
    stem_axis = _unit(UP + 0.01 * rng.standard_normal((n_stem, 3)))

    # primaries: whorl by whorl, evenly round the stem from a random start
    per_whorl = np.clip(p.branches_per_whorl + rng.integers(-1, 2, size=n_whorl), 1, None)
    whorl = np.repeat(np.arange(n_whorl), per_whorl)
    slot = np.concatenate([np.arange(k) for k in per_whorl])
    start = rng.uniform(0.0, 2.0 * np.pi, size=n_whorl)
    az = start[whorl] + 2.0 * np.pi * slot / per_whorl[whorl] + rng.uniform(-0.25, 0.25, size=whorl.size)
    t = (z[whorl] - z0) / max(h - z0, 1e-9)  # 0 at the crown base, 1 at the top
    theta = np.radians(p.whorl_angle_base_deg + (p.whorl_angle_top_deg - p.whorl_angle_base_deg) * t)
    theta += np.radians(p.angle_jitter_deg) * rng.standard_normal(whorl.size)
    prim_axis = np.stack([np.sin(theta) * np.cos(az), np.cos(theta), np.sin(theta) * np.sin(az)], axis=1)
    reach = 0.5 * p.crown_width_ratio * (h - z0) * (1.0 - t) + 0.05 * p.whorl_spacing_m
    # each primary's share of the tips grows with the area it covers (reach^2); the leader keeps one
    weight = reach**2 / np.sum(reach**2)
    n_tip = max(p.n_terminal - 1, whorl.size)
    prim_budget = _apportion(n_tip, weight)

    sub_par, sub_axis, sub_bud = _budget_skeleton(p, rng, prim_budget, prim_axis, np.zeros(whorl.size))
    sub_len = sub_bud ** p.length_exponent * rng.uniform(0.85, 1.15, size=sub_bud.size)
    # scale each primary's subtree to its reach (horizontal distance of its farthest tip)
    levels = _levels(_check_topology(sub_par))
    sub_root = np.arange(sub_par.size)
    rel = np.zeros((sub_par.size, 3))
    for lv in levels[1:]:
        q = sub_par[lv]
        sub_root[lv] = sub_root[q]
        rel[lv] = rel[q] + sub_len[q][:, None] * sub_axis[q]
    tip = rel + sub_len[:, None] * sub_axis
    far = np.zeros(whorl.size)
    np.maximum.at(far, sub_root, np.hypot(tip[:, 0], tip[:, 2]))
    sub_len *= (reach / np.maximum(far, 1e-9))[sub_root]

    # assemble: the stem chain first, then the subtrees (their roots hang from the stem node of their whorl)
    # (stem segment k ends at whorl k's node)
    par = np.concatenate([np.arange(-1, n_stem - 1), np.where(sub_par >= 0, sub_par + n_stem, whorl[sub_root])])
    axis = np.concatenate([stem_axis, sub_axis])
    length = np.concatenate([stem_len, sub_len])
    bud = np.concatenate([n_tip + 1 - np.concatenate([[0], np.cumsum(np.bincount(whorl, weights=prim_budget,
                                                                                minlength=n_whorl))]),
                          sub_bud])
    return par, axis, length, bud, n_stem


def _apportion(total: int, weight: np.ndarray) -> np.ndarray:
    """Integers >= 1 summing to ``total`` (>= len(weight)), in proportion to
    ``weight`` (largest remainders)."""
    n = weight.size
    raw = (total - n) * weight
    out = np.floor(raw).astype(np.int64)
    out[np.argsort(out - raw)[: total - n - int(out.sum())]] += 1
    return out + 1


def _insert_continuations(par, axis, length, bud, n_extra, rng, n_fixed: int = 1, bend: float = 0.12):
    """Split ``n_extra`` segments (longest first, never the first ``n_fixed``:
    the trunk or stem; ties to the lowest index) in two, the outer half bent by
    ``bend`` toward +Y (negative: down) so that the limb curves. The new
    segment takes over the children of the one it continues."""
    bends = rng.standard_normal((n_extra, 3))
    n0 = par.size
    par = np.concatenate([par, np.zeros(n_extra, par.dtype)])
    axis = np.concatenate([axis, np.zeros((n_extra, 3))])
    length = np.concatenate([length, np.zeros(n_extra)])
    bud = np.concatenate([bud, np.zeros(n_extra)])
    heap = [(-float(length[i]), i) for i in range(n_fixed, n0)]
    heapq.heapify(heap)
    for k in range(n_extra):  # a loop over new segments, not over branches
        _, i = heapq.heappop(heap)
        j = n0 + k
        half = length[i] / 2.0
        length[i] = length[j] = half
        par[np.flatnonzero(par[:j] == i)] = j  # j continues i; i's children now hang from j
        par[j] = i
        axis[j] = _unit(axis[i] + bend * UP + 0.05 * bends[k])
        bud[j] = bud[i]
        heapq.heappush(heap, (-float(half), i))
        heapq.heappush(heap, (-float(half), j))
    return par, axis, length, bud


def _eq1_diameters(par: np.ndarray, levels: list[np.ndarray], diam: np.ndarray, a: float) -> np.ndarray:
    """Eq. 1 from the tips down: ``d**a = sum(d_child**a)`` at every branch with
    children (a single-child continuation keeps its diameter); ``diam`` holds
    the terminals' diameters."""
    diam = diam.copy()
    acc = np.zeros(par.size)
    for lv in levels[:0:-1]:  # deepest level first; a level's diameters are final when it is reached
        np.add.at(acc, par[lv], diam[lv] ** a)
        q = np.unique(par[lv])
        diam[q] = acc[q] ** (1.0 / a)
    return diam


def _foliage(p: TreeParams, par, base, axis, length, radius, terminals, rng, frames) -> dict:
    """Leaves along the outer part of each terminal branch, and the cluster
    plane(s) fitted to them: normal = mean leaf normal, area = shelter x sum of
    leaf areas, everything local to the branch ``frames`` (parallel transport,
    handed on to build_model). All leaves at once: one row per leaf, terminal
    by terminal."""
    n_per = p.leaves_per_terminal
    if n_per == 0 or terminals.size == 0:
        return {}
    nt = terminals.size
    draws = _draws(rng, nt * n_per, _LEAF_DRAWS)
    t = np.repeat(terminals, n_per)
    j = np.tile(np.arange(n_per), nt)
    f = frames[t]
    # Worked in each branch's local frame (its axis is +Y): the same vectors
    # as in the world, turned by the frame, without turning each one back.
    s = length[t] * (0.3 + 0.7 * (j + 0.5) / n_per)
    az = j * GOLDEN_ANGLE + (-0.3 + 0.6 * draws[:, 0])
    radial = np.stack([np.cos(az), np.zeros_like(az), np.sin(az)], axis=1)
    up = f[:, 1, :]  # the world's +Y in the branch frame
    # petiole: outward from the branch, a little forward along it (world-space jitter)
    pet = radial + 0.3 * _local(f, draws[:, 1:4])
    pet[:, 1] += 0.5
    pet = _unit(pet)
    # blade normal: mostly up (leaves face the sky), tilted with the petiole
    nrm = up - _dot(up, pet) * pet
    flat = np.linalg.norm(nrm, axis=1) < 1e-3
    if flat.any():  # petiole straight up: any perpendicular, picked in the world as the loop did
        pet_world = np.einsum("nij,nj->ni", f[flat], pet[flat])
        nrm[flat] = _local(f[flat], _perp(pet_world))
    nrm = _rotate(_unit(nrm), pet, 0.35 * draws[:, 4])
    offset = (radius[t] * 0.5)[:, None] * radial + p.petiole_m * pet
    offset[:, 1] += s
    leaf_rot = np.stack([_cross(nrm, pet), nrm, pet], axis=2)
    size = 1.0 + p.leaf_size_jitter * (-1.0 + 2.0 * draws[:, 5])
    ll = p.leaf_length_m * size
    lw = p.leaf_width_m * size

    # cluster planes: leaves grouped by azimuth sector, one plane per non-empty group
    k = p.planes_per_cluster
    sector = np.floor(k * ((az % (2 * np.pi)) / (2 * np.pi))).astype(np.int64) % k
    group = np.repeat(np.arange(nt), n_per) * k + sector
    weighted = nrm * (ll * lw)[:, None]
    nm = np.stack([np.bincount(group, weights=weighted[:, c], minlength=nt * k) for c in range(3)], axis=1)
    area = np.bincount(group, weights=np.pi / 4.0 * ll * lw, minlength=nt * k)
    keep = np.flatnonzero(np.bincount(group, minlength=nt * k) > 0)
    pb = terminals[keep // k]
    pn = _unit(nm[keep])  # already local: a branch's leaves share its frame
    return dict(
        leaf_branch=t, leaf_offset=offset, leaf_rot=leaf_rot, leaf_length=ll, leaf_width=lw,
        plane_branch=pb, plane_area=p.cluster_shelter * area[keep], plane_normal=pn,
    )


def generated_params(n_branch: int) -> TreeParams:
    """Generator parameters for a tree of about ``n_branch`` branches with the
    paper's ratio of terminals to branches (used by the benchmarks)."""
    n_term = max(1, int(round(n_branch * 546 / 1160)))
    return replace(TreeParams(), n_terminal=n_term, n_branch=max(n_branch, 2 * n_term - 1),
                   leaves_per_terminal=0)
