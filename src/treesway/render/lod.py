"""What the renderer needs to draw a forest, GL-free (numpy only): each tree's
bounds, the level of detail of each tree seen from a camera, the coarse
version of a tree (a bark mesh of its thicker branches with fewer sides, and
one leaf-cluster card per terminal branch), the cluster images the cards are
textured with, and the sky light that reaches the ground under the crowns.

Level of detail. A tree whose centre is farther from the camera than the
switch distance ``D`` (``--lod-distance``) is drawn coarse: the bark of its
branches of radius >= :data:`FAR_MIN_RADIUS` x its trunk's (a leafless
tree's: :data:`FAR_MIN_RADIUS_LEAFLESS`) with :data:`FAR_TRUNK_SIDES`
sides on the trunk and down to :data:`FAR_MIN_SIDES`, and its leaves as
leaf-cluster cards (:func:`leaf_cards`: the clusters of the terminal
branches in a small cell of the crown make one card); beyond
:data:`FAR_CARDS` x ``D`` with cards of cells twice as wide. A switch has
hysteresis (:data:`LOD_HYSTERESIS`), and a tree that crosses it dissolves
from one version into the other over :data:`LOD_FADE_FRAMES` frames, both
drawn and sharing the pixels by a screen-fixed dither (:class:`LodFade`): no
step in any frame of a slow camera move, and no tree left half in each.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from treesway import geometry

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

LOD_DISTANCE_M = 40.0
"""Default distance from the camera to a tree's centre beyond which it is drawn coarse, m."""
LOD_HYSTERESIS = 0.08
"""A tree turns coarse beyond (1 + this) x the switch distance and detailed again within (1 - this) x."""
LOD_FADE_FRAMES = 12
"""Frames a tree takes to dissolve from one version into the other."""
FAR_TRUNK_SIDES = 6
"""Tube sides of a coarse tree's trunk (two fewer per depth level)."""
FAR_MIN_SIDES = 3
"""Fewest tube sides of a coarse tree's branches."""
FAR_MIN_RADIUS = 0.15
"""Thinnest branch a coarse leafy tree draws, as a fraction of its trunk's base radius (its cards hide the twigs)."""
FAR_MIN_RADIUS_LEAFLESS = 0.05
"""Thinnest branch a coarse leafless tree draws, as a fraction of its trunk's base radius."""
SWAY_MARGIN = 0.1
"""Bounding spheres grow by this fraction of the tree's height, for the sway."""


@dataclass(frozen=True)
class TreeBounds:
    """Per tree (``n_tree`` rows), at rest, world m.

    Attributes:
        centre: (n_tree, 3) centre of the tree's bounding box (branches and leaves).
        radius: (n_tree,) radius of a sphere about ``centre`` holding the tree,
            swaying included.
        crown_centre: (n_tree, 3) centre of the leaves (the branch tips of a leafless tree).
        crown_radius: (n_tree,) horizontal reach of the crown from ``crown_centre``.
        trunk: (n_tree, 3) base of each trunk.
        trunk_radius: (n_tree,) base radius of each trunk.
        height: (n_tree,) top of the tree above its base.
        leafy: (n_tree,) bool, the tree has leaves.
        lo, hi: (3,) bounding box of the whole scene, the ground (y = 0) included.
    """

    centre: F64
    radius: F64
    crown_centre: F64
    crown_radius: F64
    trunk: F64
    trunk_radius: F64
    height: F64
    leafy: NDArray[np.bool_]
    lo: F64
    hi: F64


def leaf_points(model) -> F64:
    """(n_leaf, 3) rest world position of each leaf's middle, m."""
    if model.n_leaf == 0:
        return np.zeros((0, 3))
    fr = model.branch_frame[model.leaf_branch]
    mid = model.leaf_offset + 0.5 * geometry.leaf_quad_length(model.leaf_length)[:, None] * model.leaf_rot[:, :, 2]
    return model.branch_base[model.leaf_branch] + np.einsum("nij,nj->ni", fr, mid)


def tree_bounds(model) -> TreeBounds:
    """The :class:`TreeBounds` of every tree of ``model``."""
    nt = model.n_tree
    tips = model.branch_tip
    leaves = leaf_points(model)
    centre = np.zeros((nt, 3))
    radius = np.zeros(nt)
    crown_c = np.zeros((nt, 3))
    crown_r = np.zeros(nt)
    height = np.zeros(nt)
    leafy = np.zeros(nt, bool)
    trunk = np.zeros((nt, 3))
    trunk_r = np.zeros(nt)
    for t in range(nt):
        b = model.tree_branches(t)
        lv = model.tree_leaves(t)
        pts = [model.branch_base[b], tips[b]]
        crown = leaves[lv] if lv.stop > lv.start else tips[b]
        leafy[t] = lv.stop > lv.start
        if leafy[t]:
            pts.append(crown)
        p = np.concatenate(pts)
        lo, hi = p.min(0), p.max(0)
        height[t] = hi[1] - model.branch_base[b.start, 1]
        centre[t] = 0.5 * (lo + hi)
        radius[t] = np.sqrt(((p - centre[t]) ** 2).sum(1).max()) + SWAY_MARGIN * height[t]
        crown_c[t] = crown.mean(0)
        crown_r[t] = np.sqrt(((crown[:, [0, 2]] - crown_c[t][[0, 2]]) ** 2).sum(1)).max()
        trunk[t] = model.branch_base[b.start]
        trunk_r[t] = model.branch_radius[b.start]
    lo = np.minimum(np.min(centre - radius[:, None], 0), [np.inf, 0.0, np.inf])
    hi = np.max(centre + radius[:, None], 0)
    return TreeBounds(centre, radius, crown_c, crown_r, trunk, trunk_r, height, leafy, lo, hi)


def far_trees(model, eye, distance: float, keep_full=None) -> NDArray[np.bool_]:
    """(n_tree,) the trees whose centre (:func:`tree_bounds`) is farther than
    ``distance`` m from ``eye``: those a render starts coarse, and steps on
    their reduced skeletons (motion level of detail, ``--motion-lod``), less
    those of ``keep_full`` (one bool per tree: a scene file's ``lod = false``,
    stepped in full wherever they stand)."""
    b = tree_bounds(model)
    far = np.linalg.norm(b.centre - np.asarray(eye, np.float64), axis=1) > distance
    return far if keep_full is None else far & ~np.asarray(keep_full, np.bool_)


class LodFade:
    """Each tree's level of detail, 0 (detailed) .. 1 (coarse), for one switch
    distance. A tree's target flips to coarse beyond ``distance`` x (1 +
    ``hysteresis``) and back to detailed within ``distance`` x (1 -
    ``hysteresis``); in between it keeps its target. Its fade then moves
    toward the target by 1 / ``frames`` a frame: a tree that crosses the
    switch dissolves from one version into the other over ``frames`` frames,
    and a tree that stays put is drawn in one version only. The first frame
    starts at the targets. ``distance`` None keeps every tree detailed; ``frames``
    1 switches at once.

    Args:
        n_tree: number of trees.
        distance: switch distance, m, or None.
        hysteresis: half the width of the band where a tree keeps its
            version, as a fraction of ``distance``. Default :data:`LOD_HYSTERESIS`.
        frames: frames a dissolve takes. Default :data:`LOD_FADE_FRAMES`.
    """

    def __init__(self, n_tree: int, distance: float | None, hysteresis: float = 0.0, frames: int = 1):
        self.distance = distance
        self.hysteresis = float(hysteresis)
        self.frames = max(int(frames), 1)
        self.target = np.zeros(n_tree)
        self.fade = np.zeros(n_tree)
        self._started = False

    def update(self, dist: F64) -> F64:
        """This frame's fades for the trees' distances from the camera ``dist`` (m)."""
        d = np.asarray(dist, np.float64)
        if self.distance is None:
            return self.fade
        self.target = np.where(d > self.distance * (1.0 + self.hysteresis), 1.0,
                               np.where(d < self.distance * (1.0 - self.hysteresis), 0.0, self.target))
        if not self._started:
            self.target = np.where(d > self.distance, 1.0, 0.0)
            self.fade = self.target.copy()
            self._started = True
        else:
            step = 1.0 / self.frames
            self.fade = np.clip(self.target, self.fade - step, self.fade + step)
        return self.fade


def frustum_planes(view_proj: F64) -> F64:
    """(6, 4) planes ``(n, d)`` of a view-projection matrix's clip volume, with
    unit normals pointing inside (``n . p + d >= 0`` inside)."""
    m = np.asarray(view_proj, np.float64)
    planes = np.array([m[3] + m[0], m[3] - m[0], m[3] + m[1], m[3] - m[1], m[3] + m[2], m[3] - m[2]])
    return planes / np.linalg.norm(planes[:, :3], axis=1, keepdims=True)


def spheres_visible(planes: F64, centre: F64, radius: F64) -> NDArray[np.bool_]:
    """Which spheres are at least partly inside all ``planes``."""
    dist = centre @ planes[:, :3].T + planes[:, 3]
    return np.all(dist >= -radius[:, None], axis=1)


def far_branches(model) -> NDArray[np.bool_]:
    """(n_branch,) the branches a coarse tree draws: trunks, and branches of
    base radius >= :data:`FAR_MIN_RADIUS` x their trunk's (a leafless tree's:
    :data:`FAR_MIN_RADIUS_LEAFLESS`)."""
    leafy_tree = np.diff(model.tree_leaf_start) > 0
    trunk_r = model.branch_radius[model.tree_branch_start[:-1]]
    r_min = (np.where(leafy_tree, FAR_MIN_RADIUS, FAR_MIN_RADIUS_LEAFLESS) * trunk_r)[model.branch_tree]
    return (model.branch_parent < 0) | (model.branch_radius >= r_min)


# ---------------------------------------------------------------------------
# leaf-cluster cards
# ---------------------------------------------------------------------------

CARD_DTYPE = np.dtype([("bone", "<f4"), ("centre", "<f4", 3), ("radius", "<f4"), ("tint", "<f4", 4),
                       ("shape", "<f4"), ("turn", "<f4", 2), ("rest_axis", "<f4", 3), ("crown_normal", "<f4", 3),
                       ("sun", "<f4")])
CARD_VERTEX = "1f 3f 1f 4f 1f 2f 3f 3f 1f"
"""Per-card vertex layout (:data:`CARD_DTYPE`): the branch that carries it,
its centre in that branch's frame (m), radius (m), mean leaf albedo +
occlusion, outline code, (cos, sin) of the image's turn, the branch's rest
axis (world), the card's normal for lighting (out of the crown's middle,
world) and the share of sunlight its own crown lets through to it
(:func:`crown_transmission`)."""
CARD_ATTRIBUTES = ("in_bone", "in_centre", "in_radius", "in_tint", "in_shape", "in_turn", "in_rest_axis",
                   "in_crown_normal", "in_sun")
LEAF_EXTINCTION = 0.5
"""Shadow cast by a square metre of leaves per square metre of ground under it, seen along the
sun (random leaf angles: 0.5), for the cards' light through their own crown."""
CARD_RADIUS = 1.25
"""Card radius over the RMS distance of a card's leaf middles from its centre,
plus half a leaf; at most the radius of a disc of :data:`CARD_AREA` x the
card's leaf area. Together they make a far tree cover within about 15 % of
the pixels its leaves cover (measured for every species at 45 and 90 m)."""
CARD_AREA = 0.8
"""Largest card disc area over the one-sided area of its leaves."""
CARD_CELL = 0.07
"""Side of the cells that gather leaf clusters into one card, as a fraction of the tree's height."""
CARD_CELLS = (CARD_CELL, 2.2 * CARD_CELL)
"""The cells of the nearer and of the farther cards (about a quarter as many)."""
FAR_CARDS = 2.5
"""Trees beyond this many switch distances draw the farther cards (dithered over a band, as at the switch)."""


def leaf_cards(model, seed: int = 0, shape_codes: F64 | None = None, cell: float = CARD_CELL,
               light_dir=None) -> tuple[NDArray, I64]:
    """The leaf-cluster cards of a coarse tree. A tree's terminal branches
    (each with its cluster of leaves) are gathered by where their leaves sit,
    in cubic cells of ``cell`` x the tree's height; each cell's clusters make
    one card, carried by the branch of the cell whose leaves sit nearest the
    card's centre, so it sways with that branch. Ordered by tree. Returns the
    cards (:data:`CARD_DTYPE`) and (n_tree + 1,) start of each tree's cards.

    ``shape_codes``: (n_tree,) the leaf outline code of each tree (the
    renderer's :data:`treesway.render.mesh.LEAF_SHAPE_CODE`); default 0.
    ``light_dir``: toward the sun, for each card's light through its own
    crown (:func:`crown_transmission`); None: all 1."""
    if model.n_leaf == 0:
        return np.zeros(0, CARD_DTYPE), np.zeros(model.n_tree + 1, np.int64)
    pts = leaf_points(model)
    lb = model.leaf_branch
    term, leaf_term = np.unique(lb, return_inverse=True)       # the leaf-bearing branches
    n_leaf_t = np.bincount(leaf_term).astype(np.float64)
    cen_t = np.stack([np.bincount(leaf_term, pts[:, k]) for k in range(3)], 1) / n_leaf_t[:, None]
    tree_t = model.branch_tree[term].astype(np.int64)
    height = np.maximum(tree_bounds_height(model), 1e-3)
    key = np.floor(cen_t / (cell * height[tree_t])[:, None]).astype(np.int64)
    _, group_t = np.unique(np.column_stack([tree_t, key]), axis=0, return_inverse=True)
    group_t = group_t.reshape(-1)
    n_group = int(group_t.max()) + 1
    group = group_t[leaf_term]                                  # each leaf's card
    n = np.bincount(group, minlength=n_group).astype(np.float64)
    centre = np.stack([np.bincount(group, pts[:, k], n_group) for k in range(3)], 1) / n[:, None]
    rms = np.sqrt(np.bincount(group, ((pts - centre[group]) ** 2).sum(1), n_group) / n)
    half = np.bincount(group, 0.5 * geometry.leaf_quad_length(model.leaf_length), n_group) / n
    area = np.bincount(group, model.leaf_area, n_group)
    # the branch that carries each card: the one whose cluster sits nearest its centre
    d = ((cen_t - centre[group_t]) ** 2).sum(1)
    order = np.lexsort((d, group_t))
    first = np.searchsorted(group_t[order], np.arange(n_group))
    bone = term[order[first]]
    tint, occl = geometry.leaf_tints(model, seed)
    mean_tint = np.stack([np.bincount(group, tint[:, k], n_group) for k in range(3)], 1) / n[:, None]
    mean_ao = np.bincount(group, occl, n_group) / n
    fr = model.branch_frame[bone]
    local = np.einsum("nji,nj->ni", fr, centre - model.branch_base[bone])
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x4341_5244]))
    cards = np.zeros(n_group, CARD_DTYPE)
    cards["bone"] = bone
    cards["centre"] = local
    cards["radius"] = np.maximum(np.minimum(CARD_RADIUS * rms + half, np.sqrt(CARD_AREA * area / np.pi)), half)
    cards["tint"][:, :3] = mean_tint
    cards["tint"][:, 3] = mean_ao
    codes = np.zeros(model.n_tree) if shape_codes is None else np.asarray(shape_codes, np.float64)
    card_tree = model.branch_tree[bone]
    cards["shape"] = codes[card_tree]
    angle = rng.uniform(0.0, 2.0 * np.pi, n_group)
    cards["turn"] = np.stack([np.cos(angle), np.sin(angle)], 1)
    cards["rest_axis"] = fr[:, :, 1]
    # the lighting normal: out of the middle of the crown, tilted up a little
    leaf_tree = model.branch_tree[lb]
    crown_sum = np.stack([np.bincount(leaf_tree, pts[:, k], model.n_tree) for k in range(3)], 1)
    crown = crown_sum / np.maximum(np.bincount(leaf_tree, minlength=model.n_tree), 1)[:, None]
    out = centre - crown[model.branch_tree[bone]]
    out /= np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-6)
    up = out + np.array([0.0, 0.35, 0.0])
    cards["crown_normal"] = up / np.linalg.norm(up, axis=1, keepdims=True)
    cards["sun"] = 1.0 if light_dir is None else crown_transmission(model, centre, card_tree, light_dir)
    order = np.argsort(card_tree, kind="stable")
    cards = cards[order]
    starts = np.searchsorted(card_tree[order], np.arange(model.n_tree + 1)).astype(np.int64)
    return cards, starts


def crown_transmission(model, points: F64, tree: NDArray[np.integer], light_dir, cell: float = 0.5,
                       steps: int = 48) -> F64:
    """Share of the sunlight reaching each of ``points`` (world, rest) through
    the leaves of its own tree ``tree``: ``exp(-LEAF_EXTINCTION x leaf area
    per volume x path)`` marched toward the sun through a grid of ``cell`` m
    holding the tree's leaf area. What a tree's shadow map does to its own
    leaves, for the cards, which are too few to shade each other so."""
    pts_all = leaf_points(model)
    area = model.leaf_area
    ld = np.asarray(light_dir, np.float64)
    ld = ld / np.linalg.norm(ld)
    out = np.ones(len(points))
    leaf_tree = model.branch_tree[model.leaf_branch]
    for t in np.unique(tree):
        sel = np.flatnonzero(tree == t)
        lv = model.tree_leaves(int(t))
        lp = pts_all[lv]
        if lp.shape[0] == 0:
            continue
        assert np.all(leaf_tree[lv] == t)
        lo = lp.min(0) - cell
        shape = np.maximum(np.ceil((lp.max(0) + cell - lo) / cell).astype(int), 1)
        grid = np.zeros(shape)
        idx = np.floor((lp - lo) / cell).astype(int)
        np.add.at(grid, tuple(idx.T), area[lv])
        density = grid / cell ** 3
        reach = float(np.linalg.norm(shape * cell))
        h = reach / steps
        s = (np.arange(steps) + 0.5) * h
        ray = points[sel][:, None, :] + s[None, :, None] * ld        # (k, steps, 3)
        ij = np.floor((ray - lo) / cell).astype(int)
        inside = np.all((ij >= 0) & (ij < shape), axis=2)
        ij = np.clip(ij, 0, shape - 1)
        d = np.where(inside, density[ij[..., 0], ij[..., 1], ij[..., 2]], 0.0)
        out[sel] = np.exp(-LEAF_EXTINCTION * d.sum(1) * h)
    return out


def tree_bounds_height(model) -> F64:
    """(n_tree,) height of each tree's highest branch tip above its trunk's base, m."""
    tips = model.branch_tip[:, 1]
    top = np.maximum.reduceat(tips, model.tree_branch_start[:-1])
    return top - model.branch_base[model.tree_branch_start[:-1], 1]


def cluster_images(size: int = 128, seed: int = 5, scale: float = 1.0) -> NDArray[np.uint8]:
    """(3, size, size, 4) uint8 cluster images, one per leaf outline code
    (0 broad, 1 ovate, 2 needle shoots): R shade (1 = a front, lit leaf; 0 the
    back of the cluster), G and B the x and y of the leaf's normal in the
    image (x right, y up) as ``0.5 + 0.5 n``, A coverage (alpha-tested at
    one half). Drawn at twice the size and averaged down. ``scale``: the
    card's cell over :data:`CARD_CELL`: leaves ``1 / scale`` as long,
    ``scale^2`` as many."""
    out = np.zeros((3, size, size, 4), np.uint8)
    for code, (n_leaf, length, width) in enumerate(((48, 0.46, 0.26), (80, 0.34, 0.17), (40, 0.62, 0.2))):
        out[code] = _cluster_image(size, code, int(round(n_leaf * scale * scale)), length / scale, width / scale,
                                   seed + code)
    return out


@functools.lru_cache(maxsize=4)
def cluster_atlas(size: int = 128, share: bool = True) -> list[NDArray[np.uint8]]:
    """The cards' texture: a (2 size, 3 size) atlas of :func:`cluster_images`,
    a column per leaf outline code and a row per card level (the farther
    cards' below, ``scale`` the square root of the cells' ratio: leaves a
    little smaller and more of them, the outline still ragged), with its mip levels
    (:func:`coverage_mips` of each image)."""
    rows = []
    for cell in CARD_CELLS:
        imgs = cluster_images(size, scale=np.sqrt(cell / CARD_CELL))
        rows.append([np.concatenate(tiles, 1) for tiles in zip(*(coverage_mips(img, share) for img in imgs))])
    return [np.concatenate(levels, 0) for levels in zip(*rows)]


def _cluster_image(size: int, code: int, n_leaf: int, length: float, width: float, seed: int) -> NDArray[np.uint8]:
    s2 = 2 * size
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:s2, 0:s2]
    px = (xx + 0.5) / s2 * 2.0 - 1.0          # -1..1, x right
    py = 1.0 - (yy + 0.5) / s2 * 2.0          # -1..1, y up
    cover = np.zeros((s2, s2))
    shade = np.zeros((s2, s2))
    nx = np.zeros((s2, s2))
    ny = np.zeros((s2, s2))
    r = 0.5 * np.sqrt(rng.random(n_leaf))
    a = rng.uniform(0, 2 * np.pi, n_leaf)
    base = np.stack([r * np.cos(a), r * np.sin(a)], 1)
    depth = rng.uniform(-1.0, 1.0, n_leaf)
    for k in np.argsort(depth):  # back to front
        # leaves point outward from the cluster's middle, give or take
        turn = np.arctan2(base[k, 1], base[k, 0]) + rng.normal(0.0, 0.6)
        d = np.array([np.cos(turn), np.sin(turn)])
        e = np.array([-d[1], d[0]])
        ln = length * rng.uniform(0.8, 1.15)
        wd = width * rng.uniform(0.8, 1.15)
        b = base[k] - 0.45 * ln * d  # the leaf's middle, not its stalk, at the sampled point
        # only the texels of the leaf's bounding box
        ends = np.array([b, b + ln * d])
        lo = np.clip(np.floor(((ends.min(0) - 0.5 * wd) + 1.0) * 0.5 * s2).astype(int), 0, s2)
        hi = np.clip(np.ceil(((ends.max(0) + 0.5 * wd) + 1.0) * 0.5 * s2).astype(int) + 1, 0, s2)
        rows = slice(s2 - hi[1], s2 - lo[1])  # y up: row 0 is the top
        cols = slice(lo[0], hi[0])
        qx, qy = px[rows, cols], py[rows, cols]
        u = (qx - b[0]) * d[0] + (qy - b[1]) * d[1]
        v = (qx - b[0]) * e[0] + (qy - b[1]) * e[1]
        t = u / ln
        across = np.abs(v) / (0.5 * wd)
        if code == 2:  # a conifer shoot: a tapered spray of needles with a ragged edge
            edge = (1.0 - 0.55 * t) * (0.85 + 0.15 * np.sin(t * 40.0))
            inside = (t >= 0.0) & (t <= 1.0) & (across <= edge)
        else:
            inside, _ = geometry.leaf_outline(across, (t - geometry.LEAF_PETIOLE) / (1.0 - geometry.LEAF_PETIOLE))
            inside &= t >= geometry.LEAF_PETIOLE
        inside &= (qx * qx + qy * qy) < 1.0
        front = 0.5 + 0.5 * depth[k]
        tilt = rng.normal(0.0, 0.35, 2)
        n2 = 0.9 * base[k] + tilt
        cover[rows, cols][inside] = 1.0
        shade[rows, cols][inside] = np.clip(0.15 + 0.7 * front + rng.normal(0.0, 0.08), 0.0, 1.0)
        nx[rows, cols][inside] = np.clip(n2[0], -0.95, 0.95)
        ny[rows, cols][inside] = np.clip(n2[1], -0.95, 0.95)

    def down(x):
        return x.reshape(size, 2, size, 2).mean(axis=(1, 3))

    c = down(cover)
    w = np.maximum(c, 1e-6)
    img = np.zeros((size, size, 4))
    img[..., 0] = down(shade * cover) / w
    img[..., 1] = 0.5 + 0.5 * down(nx * cover) / w
    img[..., 2] = 0.5 + 0.5 * down(ny * cover) / w
    img[..., 3] = c
    return np.round(255.0 * np.clip(img, 0.0, 1.0)).astype(np.uint8)


def _blocks(x: F64) -> F64:
    """Sums of 2 x 2 texel blocks of an (h, w, c) image."""
    h, w = x.shape[0] // 2, x.shape[1] // 2
    return x.reshape(h, 2, w, 2, x.shape[-1]).sum(axis=(1, 3))


def coverage_mips(img: NDArray[np.uint8], share: bool = True) -> list[NDArray[np.uint8]]:
    """Mip levels of a cluster image (size a power of two) down to 1 x 1:
    colour averaged over covered texels, and alpha scaled per level so that
    the share of texels passing the alpha test (>= one half) stays that of
    the full image: a card keeps its coverage however small it is drawn.
    ``share=False``: alpha is the covered share of each texel, unscaled (for
    a hashed alpha test, which passes a texel with that probability: the
    renderer's cards, ``card.glsl``)."""
    levels = [img]
    rgba = img.astype(np.float64) / 255.0
    target = float((rgba[..., 3] >= 0.5).mean())
    while rgba.shape[0] > 1:
        a = rgba[..., 3:4]
        wsum = _blocks(a)
        col = _blocks(rgba[..., :3] * a) / np.maximum(wsum, 1e-9)
        alpha = wsum[..., 0] / 4.0
        if not share:
            rgba = np.concatenate([col, alpha[..., None]], -1)
            levels.append(np.round(255.0 * rgba).astype(np.uint8))
            continue
        lo, hi = 0.0, 64.0
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if (np.clip(alpha * mid, 0, 1) >= 0.5).mean() >= target else (mid, hi)
        rgba = np.concatenate([col, np.clip(alpha * hi, 0.0, 1.0)[..., None]], -1)
        levels.append(np.round(255.0 * rgba).astype(np.uint8))
    return levels


# ---------------------------------------------------------------------------
# the ground
# ---------------------------------------------------------------------------

def ground_occlusion(bounds: TreeBounds, size: int = 512) -> tuple[F32, tuple[float, float, float, float]]:
    """Sky light reaching the ground, (size, size) float32 0..1 (rows along +Z,
    columns along +X), and the rectangle it covers ``(x0, z0, x1, z1)`` m: each
    crown takes up to half of it within its reach (a leafless one a fifth), and
    each trunk darkens its foot."""
    lo, hi = bounds.lo, bounds.hi
    margin = 2.0 + float(np.max(bounds.crown_radius, initial=1.0))
    x0, z0 = float(lo[0] - margin), float(lo[2] - margin)
    side = float(max(hi[0] - lo[0], hi[2] - lo[2])) + 2 * margin
    x1, z1 = x0 + side, z0 + side
    cell = side / size
    centres = (np.arange(size) + 0.5) * cell
    vis = np.ones((size, size))
    for t in range(bounds.centre.shape[0]):
        R = max(float(bounds.crown_radius[t]), 0.3)
        cx, cz = bounds.crown_centre[t, 0], bounds.crown_centre[t, 2]
        tx, tz = bounds.trunk[t, 0], bounds.trunk[t, 2]
        rt = max(float(bounds.trunk_radius[t]), 1e-3)
        reach = max(1.6 * R, 12.0 * rt) + np.hypot(cx - tx, cz - tz)
        i0, i1 = np.searchsorted(centres, [tz - z0 - reach, tz - z0 + reach])
        j0, j1 = np.searchsorted(centres, [tx - x0 - reach, tx - x0 + reach])
        if i1 <= i0 or j1 <= j0:
            continue
        zz = z0 + centres[i0:i1, None]
        xx = x0 + centres[None, j0:j1]
        canopy = (0.5 if bounds.leafy[t] else 0.2) * np.exp(-1.5 * ((xx - cx) ** 2 + (zz - cz) ** 2) / (R * R))
        contact = 0.5 * np.exp(-0.35 * np.hypot(xx - tx, zz - tz) / rt)
        vis[i0:i1, j0:j1] *= (1.0 - canopy) * (1.0 - contact)
    return vis.astype(np.float32), (x0, z0, x1, z1)
