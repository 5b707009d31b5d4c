"""The geometry policy: how a :class:`~treesway.model.TreeModel` becomes
surfaces. GL-free (numpy only); the renderer (:mod:`treesway.render.mesh`)
and the exporters (:mod:`treesway.export`) both build their meshes here, so
an exported tree has the shape of the rendered one.

Bark (:func:`bark_mesh`):

- **tubes**: one tube per branch. A branch tapers from its own base radius to
  the base radius of its *continuing child* (the thickest child attached at
  its tip, :func:`continuing_child`); a terminal branch ends at
  :data:`TERMINAL_TAPER` x its base radius (:func:`tip_radii`).
- **sides** per depth (:func:`sides_for_depth`): 16 on a trunk, two fewer per
  depth level, at least 5.
- **closed joins**: a branch's top ring *is* its continuing child's bottom
  ring: the same number of vertices at the same angles and radius, in the
  child's frame and bound to the child ("skinned" to the child's bone). The
  band between a branch's base ring and its top ring is stitched by angle
  when the two rings have different counts. Parent and child therefore share
  the ring position in every pose: the join never opens.
- **root flare**: trunks widen toward the ground (:data:`ROOT_FLARE`).
- **split stems**: the links of a straight stem split into several (a trunk
  of ``TreeParams.trunk_segments``: :func:`treesway.model.straight_continuation`)
  are drawn as the one tube it was (:func:`stem_runs`): one taper from the
  lowest link's radius to the top link's continuing child, the root flare
  over the whole stem's height, and the sides (and those of everything
  above) counted as if the stem were one link, so a split tree looks the
  same at rest.
- **bark UVs** (:data:`BARK_REPEAT_AROUND`): ``u`` goes around, ``v`` along,
  in units of the local circumference / ``BARK_REPEAT_AROUND`` so the texture
  keeps its aspect on thick and thin branches; both are continuous across
  joins (the shared ring has one ``u`` per angle, ``v`` is integrated from the
  root). ``u`` has a seam at angle 0 (a duplicated vertex column).
- **tangents** along ``+u`` with handedness +1: glTF's bitangent
  ``cross(N, T) * w`` then points down the branch, along ``-v``, which is
  the image's up when ``(u, v)`` are used as glTF texture coordinates (``v``
  down the image): the image's top points toward the tree's base.

Leaves (:func:`leaf_corners`, :func:`flutter_rotation`, :func:`leaf_tints`):
one quad per leaf from the petiole base along the leaf's Z; the lower
:data:`LEAF_PETIOLE` of the quad is the stalk. :func:`leaf_outline` is the
outline (broad, ovate, needle shoot), serration and veins the renderer's leaf
shader draws; the exporters bake it into a texture per species
(:func:`treesway.export.mesh.leaf_texture`).

Every vertex lives in the local frame of one branch (its *bone*): the
renderer places it with that branch's animated transform, an exporter with
the transform of the joint that the branch is bound to.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]
F32 = NDArray[np.float32]
I64 = NDArray[np.int64]

TRUNK_SIDES = 16
"""Tube sides of a trunk (depth 0)."""
MIN_SIDES = 5
"""Fewest tube sides (fine twigs)."""
TERMINAL_TAPER = 0.35
"""Tip radius of a terminal branch as a fraction of its base radius."""
ROOT_FLARE = ((0.0, 1.9), (0.015, 1.45), (0.05, 1.12), (0.12, 1.02))
"""(fraction of the trunk's length, radius factor) of the extra rings at a trunk's foot."""
BARK_REPEAT_AROUND = 2
"""Bark texture repeats around every branch (an integer, so the seam matches)."""
LEAF_PETIOLE = 0.14
"""Share of a leaf quad's length taken by the stalk (the blade is the rest)."""
AT_TIP = 1e-3
"""A child is attached at its parent's tip when it is within this fraction of the parent's length."""


def sides_for_depth(depth: int | NDArray[np.integer], trunk_sides: int = TRUNK_SIDES,
                    min_sides: int = MIN_SIDES) -> NDArray[np.int64]:
    """Tube sides: ``trunk_sides`` for a trunk, two fewer per depth level, at
    least ``min(min_sides, trunk_sides)`` (``min_sides`` >= 3)."""
    lo = min(max(int(min_sides), 3), int(trunk_sides))
    return np.maximum(lo, int(trunk_sides) - 2 * np.asarray(depth, np.int64))


def _by_level(model):
    """Branch index arrays of each depth, trunks first: a pass over them in
    order sees every parent before its children."""
    return [model.level(d) for d in range(model.n_level)]


def continuing_child(model) -> I64:
    """(n_branch,) the thickest child attached at each branch's tip, -1 for none."""
    n = model.n_branch
    par = model.branch_parent
    cont = np.full(n, -1, np.int64)
    has = np.flatnonzero(par >= 0)
    if has.size == 0:
        return cont
    p = par[has]
    tip = np.zeros((has.size, 3))
    tip[:, 1] = model.branch_length[p]
    at_tip = np.linalg.norm(model.branch_attach[has] - tip, axis=1) < AT_TIP * np.maximum(model.branch_length[p], 1e-3)
    cand = has[at_tip]
    # per parent the thickest child; ties to the lowest index
    order = np.lexsort((cand, -model.branch_radius[cand], par[cand]))
    parents, first = np.unique(par[cand[order]], return_index=True)
    cont[parents] = cand[order][first]
    return cont


def stem_runs(model, cont: I64 | None = None) -> tuple[F64, F64, F64, I64]:
    """How the tubes draw straight stems split into links
    (:func:`treesway.model.straight_continuation`) as the one tube each was:
    each branch's drawn base and top radii (m; a link's on its stem's one
    taper, from the lowest link's radius to the top link's :func:`tip_radii`),
    the length its root flare spans (m: the whole stem's for a root, kept on
    the lowest link) and the depth its sides are counted at (links of a
    stem above the first not counted). A tree of one-link stems: the model's
    radii, :func:`tip_radii`, the branch lengths and depths."""
    from treesway.model import straight_continuation

    r0 = model.branch_radius
    r1 = tip_radii(model, cont)
    length = model.branch_length
    depth = np.asarray(model.branch_depth, np.int64)
    link = straight_continuation(model)
    if not link.any():
        return r0, r1, length, depth
    par = model.branch_parent
    n = model.n_branch
    first = np.arange(n)
    y = np.zeros(n)  # each link's base above its stem's lowest link's base, m
    extra = np.zeros(n, np.int64)
    for lv in _by_level(model)[1:]:  # a loop over depth levels
        p = par[lv]
        c = link[lv]
        first[lv] = np.where(c, first[p], lv)
        y[lv] = np.where(c, y[p] + length[p], 0.0)
        extra[lv] = extra[p] + c
    total = np.zeros(n)
    np.maximum.at(total, first, y + length)
    has_link_child = np.zeros(n, bool)
    has_link_child[par[link]] = True
    top = np.flatnonzero(~has_link_child)  # the top link of each stem (or a branch of one link)
    r_end = r1.copy()
    r_end[first[top]] = r1[top]
    f = first
    lo = r0[f] + (r_end[f] - r0[f]) * y / total[f]
    hi = r0[f] + (r_end[f] - r0[f]) * (y + length) / total[f]
    flare = np.where(par < 0, np.minimum(total, length / ROOT_FLARE[-1][0]), length)
    return lo, hi, flare, depth - extra


def tip_radii(model, cont: I64 | None = None) -> F64:
    """(n_branch,) radius of each tube's top ring, m: its continuing child's
    base radius, or :data:`TERMINAL_TAPER` x its own for a terminal branch."""
    cont = continuing_child(model) if cont is None else cont
    r = model.branch_radius
    return np.where(cont >= 0, r[np.maximum(cont, 0)], TERMINAL_TAPER * r)


def _ring_phase(model) -> F64:
    """(n_branch,) angle offset of each branch's rings in its own frame, rad,
    so that a continuing child's rings start at the same physical angle as its
    parent's (zero when frames are parallel-transported)."""
    par = model.branch_parent
    step = np.zeros(model.n_branch)
    has = np.flatnonzero(par >= 0)
    xp = model.branch_frame[par[has], :, 0]
    f = model.branch_frame[has]
    step[has] = np.arctan2(np.einsum("nk,nk->n", xp, f[:, :, 2]), np.einsum("nk,nk->n", xp, f[:, :, 0]))
    return _accumulate(model, step)


def _accumulate(model, step: F64) -> F64:
    """``x[i] = x[parent] + step[i]`` from the trunks out (``x = step`` at a
    trunk), one depth level at a time."""
    par = model.branch_parent
    out = np.zeros(model.n_branch)
    for idx in _by_level(model):
        p = par[idx]
        out[idx] = np.where(p >= 0, out[np.maximum(p, 0)], 0.0) + step[idx]
    return out


def _v_integral(r0: F64, r1: F64, length: F64, y: F64) -> F64:
    """``integral_0^y dy' / r(y')`` along tubes tapering linearly from ``r0``
    to ``r1`` over ``length``, element by element."""
    d = r1 - r0
    flat = np.abs(d) < 1e-9 * r0
    ry = r0 + d * y / length
    with np.errstate(divide="ignore", invalid="ignore"):
        tapered = length / np.where(flat, 1.0, d) * np.log(ry / r0)
    return np.where(flat, y / r0, tapered)


def _bark_v(model, r1: F64, r0: F64 | None = None) -> tuple[F64, F64]:
    """Bark ``v`` at each branch's base and top ring: ``BARK_REPEAT_AROUND /
    (2 pi) * integral dy / r(y)`` from the root, continuous along the tree
    (tubes from ``r0``, default the model's radii, to ``r1``)."""
    par = model.branch_parent
    k = BARK_REPEAT_AROUND / (2.0 * np.pi)
    r0 = model.branch_radius if r0 is None else r0
    length = model.branch_length
    has = np.flatnonzero(par >= 0)
    p = par[has]
    y = np.clip(model.branch_attach[has, 1], 0.0, length[p])
    step = np.zeros(model.n_branch)
    step[has] = k * _v_integral(r0[p], r1[p], length[p], y)
    v0 = _accumulate(model, step)
    v1 = v0 + k * _v_integral(r0, r1, length, length)
    return v0, v1


@dataclass
class BarkMesh:
    """Bark tubes of a whole model. Vertex arrays (``n_vertex`` rows):

    Attributes:
        bone: (V,) int64, the branch whose frame the vertex lives in.
        local: (V, 3) float64, position in the bone's local frame, m.
        normal: (V, 3) float64, unit normal in the bone's frame.
        tangent: (V, 3) float64, unit tangent along ``+u`` in the bone's frame.
        uv: (V, 2) float64, bark texture coordinates (see the module docstring).
        around_m: (V,) float64, arc length around the ring from the seam, m
            (the renderer's procedural bark coordinate).
        along_m: (V,) float64, metres from the root along the branch chain.
        branch: (V,) int64, the branch whose tube the vertex belongs to.
        indices: (T, 3) int64, triangles, counter-clockwise seen from outside.
        bottom_ring, top_ring: (n_branch, 2) int64, ``[start, stop)`` vertex
            ranges of each tube's base ring (a trunk: the lowest flare ring)
            and top ring (seam vertex included).
        continuing: (n_branch,) int64, :func:`continuing_child`.
    """

    bone: I64
    local: F64
    normal: F64
    tangent: F64
    uv: F64
    around_m: F64
    along_m: F64
    branch: I64
    indices: I64
    bottom_ring: I64
    top_ring: I64
    continuing: I64

    @property
    def n_vertex(self) -> int:
        return int(self.bone.shape[0])

    def rest_world(self, model) -> tuple[F64, F64, F64]:
        """Rest (bind-pose) world positions, normals and tangents (V, 3)."""
        fr = model.branch_frame[self.bone]
        pos = model.branch_base[self.bone] + np.einsum("vij,vj->vi", fr, self.local)
        return pos, np.einsum("vij,vj->vi", fr, self.normal), np.einsum("vij,vj->vi", fr, self.tangent)


def bark_mesh(model, trunk_sides: int = TRUNK_SIDES, *, keep: NDArray[np.bool_] | None = None,
              min_sides: int = MIN_SIDES) -> BarkMesh:
    """The bark tubes of ``model`` (see the module docstring).

    Args:
        model: the tree or forest.
        trunk_sides: tube sides of a trunk (:func:`sides_for_depth`). Default 16.
        keep: (n_branch,) bool, the branches that get a tube (default all). A
            kept branch whose continuing child is not kept ends in a ring of
            its own, still tapered to the child's radius. Rows of
            ``bottom_ring`` / ``top_ring`` of other branches are (0, 0).
        min_sides: fewest tube sides, >= 3. Default 5.
    """
    n = model.n_branch
    par = model.branch_parent
    length = model.branch_length
    kept = np.ones(n, bool) if keep is None else np.asarray(keep, bool)
    cont_all = continuing_child(model)
    radius, r1, flare_len, drawn_depth = stem_runs(model, cont_all)
    cont = np.where((cont_all >= 0) & kept[np.maximum(cont_all, 0)], cont_all, -1)
    sides = sides_for_depth(drawn_depth, trunk_sides, min_sides)
    phase = _ring_phase(model)
    v0, v1 = _bark_v(model, r1, radius)
    has = np.flatnonzero(par >= 0)
    step = np.zeros(n)
    step[has] = model.branch_attach[has, 1]
    along0 = _accumulate(model, step)

    # ---- rings: a trunk has its flare rings, any other branch one base ring; then the top ring
    idx = np.flatnonzero(kept)
    root = par[idx] < 0
    n_flare = len(ROOT_FLARE)
    per = np.where(root, n_flare, 1) + 1
    rb = np.repeat(idx, per)                                  # ring -> branch
    first = np.concatenate([[0], np.cumsum(per)[:-1]])
    rk = np.arange(rb.size) - np.repeat(first, per)          # ring index inside its branch
    last = rk == np.repeat(per - 1, per)
    is_root = par[rb] < 0
    c = cont[rb]
    joined = last & (c >= 0)
    r0b, rtb, Lb = radius[rb], r1[rb], length[rb]
    slope = (r0b - rtb) / Lb
    flare = np.asarray(ROOT_FLARE, np.float64)
    fk = np.minimum(rk, n_flare - 1)
    f_frac = np.where(is_root & ~last, flare[fk, 0], 0.0)
    f_gain = flare[fk, 1]
    ring_bone = np.where(joined, c, rb)
    ring_sides = np.where(joined, sides[np.maximum(c, 0)], sides[rb])
    f_frac = f_frac * (flare_len[rb] / Lb)  # a split stem's flare spans the stem (1 for a trunk of one link)
    ring_y = np.where(last, np.where(joined, 0.0, Lb), f_frac * Lb)
    ring_r = np.where(last, rtb, np.where(is_root, (r0b + (rtb - r0b) * f_frac) * f_gain, r0b))
    ring_v = np.where(last, v1[rb], np.where(is_root, v0[rb] + (v1[rb] - v0[rb]) * f_frac, v0[rb]))
    ring_along = np.where(last, along0[rb] + Lb, along0[rb] + ring_y)
    ring_phase = phase[ring_bone]

    # ---- vertices: s + 1 per ring (the seam duplicated)
    nv = ring_sides + 1
    ring_start = np.concatenate([[0], np.cumsum(nv)[:-1]]).astype(np.int64)
    rv = np.repeat(np.arange(rb.size), nv)                    # vertex -> ring
    j = np.arange(rv.size) - ring_start[rv]
    s_v = ring_sides[rv]
    frac = j / s_v
    ang = 2.0 * np.pi * frac + ring_phase[rv]
    cs, sn = np.cos(ang), np.sin(ang)
    r_v = ring_r[rv]
    sl = slope[rv]
    local = np.stack([r_v * cs, ring_y[rv], r_v * sn], 1)
    normal = np.stack([cs, sl, sn], 1) / np.sqrt(1.0 + sl * sl)[:, None]
    tangent = np.stack([-sn, np.zeros(rv.size), cs], 1)
    uv = np.stack([BARK_REPEAT_AROUND * frac, ring_v[rv]], 1)
    around = 2.0 * np.pi * frac * np.maximum(r_v, 1e-3)

    # ---- triangles: each ring stitched to the next ring of its branch (which follows it in the vertex order)
    pair = np.flatnonzero(~last)
    sa, sb = ring_sides[pair], ring_sides[pair + 1]
    n_tri = sa + sb
    tri_start = np.concatenate([[0], np.cumsum(n_tri)[:-1]]).astype(np.int64)
    tris = np.empty((int(n_tri.sum()), 3), np.int64)
    for a_s, b_s in set(zip(sa.tolist(), sb.tolist())):
        grp = np.flatnonzero((sa == a_s) & (sb == b_s))
        pattern = stitch_rings(0, a_s, a_s + 1, b_s)
        rows = tri_start[grp][:, None] + np.arange(a_s + b_s)[None, :]
        tris[rows] = ring_start[pair[grp]][:, None, None] + pattern[None]

    bottom = np.zeros((n, 2), np.int64)
    top = np.zeros((n, 2), np.int64)
    head = ring_start[first]
    bottom[idx] = np.stack([head, head + nv[first]], 1)
    tail = first + per - 1
    top[idx] = np.stack([ring_start[tail], ring_start[tail] + nv[tail]], 1)
    return BarkMesh(bone=ring_bone[rv].astype(np.int64), local=local, normal=normal, tangent=tangent, uv=uv,
                    around_m=around, along_m=ring_along[rv], branch=rb[rv].astype(np.int64), indices=tris,
                    bottom_ring=bottom, top_ring=top, continuing=cont)


def stitch_rings(a0: int, na: int, b0: int, nb: int) -> I64:
    """(na + nb, 3) triangles joining ring A (``na`` sides, vertices ``a0 ..
    a0 + na``, seam duplicated) below ring B (``nb`` sides from ``b0``),
    counter-clockwise seen from outside. Equal counts give the usual quads."""
    out = np.empty((na + nb, 3), np.int64)
    i = j = 0
    for k in range(na + nb):
        if j >= nb or (i < na and (i + 1) * nb <= (j + 1) * na):
            out[k] = (a0 + i, b0 + j, a0 + i + 1)
            i += 1
        else:
            out[k] = (a0 + i, b0 + j, b0 + j + 1)
            j += 1
    return out


# ---------------------------------------------------------------------------
# leaves
# ---------------------------------------------------------------------------

LEAF_QUAD = np.array([[-0.5, 0.0], [0.5, 0.0], [0.5, 1.0], [-0.5, 1.0]])
"""Quad corners as (across in widths, along in quad lengths)."""
LEAF_UV = np.array([[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]])
"""Texture coordinates of the corners: the stalk at the image's bottom, the tip at its top."""
LEAF_TRIANGLES = np.array([[0, 2, 1], [0, 3, 2]])
"""Two triangles whose front face is the blade's upper side (+Y of the leaf)."""


def leaf_quad_length(length: F64) -> F64:
    """Quad length (stalk + blade) of leaves whose blade is ``length`` long, m."""
    return np.asarray(length, np.float64) / (1.0 - LEAF_PETIOLE)


def leaf_corners(length: F64, width: F64) -> F64:
    """(n_leaf, 4, 3) quad corners in each leaf's own frame (X across, Z along), m."""
    out = np.zeros((len(length), 4, 3))
    out[:, :, 0] = LEAF_QUAD[None, :, 0] * np.asarray(width)[:, None]
    out[:, :, 2] = LEAF_QUAD[None, :, 1] * leaf_quad_length(length)[:, None]
    return out


def flutter_rotation(angles: F64) -> F64:
    """(..., 3, 3) ``R_Y(theta_X) R_X(theta_Y) R_Z(theta_R)`` of flutter angles
    (..., 3) (see :mod:`treesway.leaves`): a leaf's orientation on its branch
    is ``leaf_rot @ flutter_rotation(angles)``."""
    tx, ty, tr = angles[..., 0], angles[..., 1], angles[..., 2]
    cx, sx = np.cos(tx), np.sin(tx)
    cy, sy = np.cos(ty), np.sin(ty)
    cr, sr = np.cos(tr), np.sin(tr)
    f = np.empty(angles.shape[:-1] + (3, 3))
    f[..., 0, 0] = cx * cr + sx * sy * sr
    f[..., 0, 1] = -cx * sr + sx * sy * cr
    f[..., 0, 2] = sx * cy
    f[..., 1, 0] = cy * sr
    f[..., 1, 1] = cy * cr
    f[..., 1, 2] = -sy
    f[..., 2, 0] = -sx * cr + cx * sy * sr
    f[..., 2, 1] = sx * sr + cx * sy * cr
    f[..., 2, 2] = cx * cy
    return f


def leaf_positions(model, leaves: NDArray[np.integer], angles: F64 | None = None) -> F64:
    """(..., k, 4, 3) corners of the leaves ``leaves`` in their branch's local
    frame, at rest or under flutter ``angles`` (..., k, 3)."""
    corners = leaf_corners(model.leaf_length[leaves], model.leaf_width[leaves])
    rot = model.leaf_rot[leaves]
    if angles is not None:
        rot = np.matmul(rot, flutter_rotation(np.asarray(angles, np.float64)))
    return model.leaf_offset[leaves][:, None, :] + np.swapaxes(np.matmul(rot, np.swapaxes(corners, -1, -2)), -1, -2)


def crown_occlusion(model, points: F64, tree: NDArray[np.integer] | None = None) -> F64:
    """Cheap ambient occlusion 0..1 (1 = open) of world points: how far a point
    is from its crown's centre toward the crown's surface, and how high it
    sits. ``tree`` (len(points),) names each point's tree, whose crown it is
    measured in; None measures every point in the whole model's crown."""
    points = np.asarray(points, np.float64)
    out = np.empty(len(points))
    if tree is None or model.n_tree == 1:
        return _occlusion_in(model, slice(None), slice(None), points)
    tree = np.asarray(tree)
    order = np.argsort(tree, kind="stable")
    bounds = np.searchsorted(tree[order], np.arange(model.n_tree + 1))
    for t in range(model.n_tree):
        sel = order[bounds[t]:bounds[t + 1]]
        if sel.size:
            out[sel] = _occlusion_in(model, model.tree_leaves(t), model.tree_branches(t), points[sel])
    return out


def _occlusion_in(model, leaves: slice, branches: slice, points: F64) -> F64:
    """:func:`crown_occlusion` of ``points`` in the crown of the given leaves
    (their terminal branches' tips where there are none)."""
    lb = model.leaf_branch[leaves]
    if lb.size:
        ref = model.branch_base[lb] + np.einsum("nij,nj->ni", model.branch_frame[lb], model.leaf_offset[leaves])
    else:
        ref = model.branch_tip[branches]
    centre = ref.mean(axis=0)
    half = np.maximum(np.percentile(np.abs(ref - centre), 97, axis=0), 0.3)
    r = np.linalg.norm((points - centre) / half, axis=1)
    occl = np.clip(0.25 + 0.85 * r ** 1.5, 0.0, 1.0)
    top = np.clip((points[:, 1] - (centre[1] - half[1])) / (2 * half[1]), 0.0, 1.0)
    return np.clip(occl * (0.75 + 0.35 * top), 0.0, 1.0)


LEAF_TINT = (0.10, 0.24, 0.035)
"""The default leaf albedo (linear), the paper's broad green leaf."""


def leaf_base_tints(model) -> F64:
    """(n_leaf, 3) each leaf's species albedo (linear; :func:`treesway.trees.species.species_look`
    of its tree), the default green where a tree is no species."""
    names = getattr(model, "tree_name", None)
    if not names or model.n_leaf == 0:
        return np.tile(np.array(LEAF_TINT), (model.n_leaf, 1))
    from treesway.trees.species import species_look

    tints = np.array([species_look(n).leaf_tint for n in names], np.float64)
    return tints[model.branch_tree[model.leaf_branch]]


TINT_DRAWS = ((0.0, 1.0, "leaf"), (0.0, 0.18, "leaf"), (0.0, 0.08, "branch"))
"""The normal draws of :func:`leaf_tints`, in order: (mean, deviation, one a leaf or one a branch)."""


def tint_rng(seed: int = 0) -> np.random.Generator:
    """The generator of :func:`leaf_tints`' draws."""
    return np.random.default_rng(np.random.SeedSequence([seed, 0x5449_4E54]))


def leaf_tints(model, seed: int = 0, draws: tuple[F64, F64, F64] | None = None) -> tuple[F64, F64]:
    """Per-leaf colour variation: linear-light albedo (n_leaf, 3) (mostly the
    species' green, some yellower and darker leaves, whole clusters a shade
    apart) and ambient occlusion (n_leaf,) 0..1 in the leaf's own tree's
    crown (:func:`crown_occlusion`). ``draws``: the model's rows of a larger
    forest's :data:`TINT_DRAWS` (each leaf's two, each branch's one), so its
    leaves get that forest's colours; default its own."""
    nl = model.n_leaf
    if nl == 0:
        return np.zeros((0, 3)), np.zeros(0)
    base = leaf_base_tints(model)
    if draws is None:
        rng = tint_rng(seed)
        draws = tuple(rng.normal(mu, sd, nl if per == "leaf" else model.n_branch) for mu, sd, per in TINT_DRAWS)
    hue = draws[0]
    val = np.exp(draws[1])
    yellow = np.clip(hue * 0.35, -0.3, 0.8)
    tint = base * val[:, None]
    tint[:, 0] *= 1.0 + yellow
    tint[:, 1] *= 1.0 + 0.25 * yellow
    tint[:, 2] *= 1.0 - 0.3 * np.clip(yellow, 0, None)
    branch_shift = draws[2]
    tint *= (1.0 + branch_shift[model.leaf_branch])[:, None]
    world = model.branch_base[model.leaf_branch] + np.einsum(
        "nij,nj->ni", model.branch_frame[model.leaf_branch], model.leaf_offset)
    return np.clip(tint, 0.0, 1.0), crown_occlusion(model, world, model.branch_tree[model.leaf_branch])


LEAF_SHAPES = ("broad", "ovate", "needle")
"""Leaf outlines (``TreeParams.leaf_shape``) the renderer's leaf shader draws."""
LEAF_STALK_ALBEDO = np.array([0.35, 0.38, 0.16])
"""Linear albedo of a leaf's stalk in the renderer's leaf shader."""
NEEDLE_TWIG_ALBEDO = np.array([0.16, 0.11, 0.06])
"""Linear albedo of a needle shoot's twig in the renderer's leaf shader."""


def leaf_outline(across: F64, along: F64, shape: str = "broad") -> tuple[NDArray[np.bool_], F64]:
    """Inside test and vein strength of a leaf outline, the renderer's leaf
    shader's formulas: ``across`` is ``|x|`` (0 on the midrib, 1 at the quad's
    edge), ``along`` the blade coordinate (0 at the blade's base, 1 at its tip,
    negative on the stalk). ``shape``: ``broad`` (lobed, finely serrate),
    ``ovate`` (widest low, drawn to a point, toothed) or ``needle`` (a flat
    conifer shoot: rows of needles slanting forward from a twig, shorter to
    the tip; no veins; :func:`needle_twig` tells the twig). Returns (inside,
    vein 0..1)."""
    a, t = np.asarray(across, np.float64), np.asarray(along, np.float64)
    if shape == "needle":
        reach = 1.0 - 0.55 * t
        row = np.mod(t * 16.0 - a * 2.2, 1.0)
        inside = np.where(t < 0.0, a <= 0.07, ~((a > reach) | ((a > 0.06) & (row > 0.42))) & (t <= 1.0))
        return inside, np.zeros(np.broadcast(a, t).shape)
    if shape == "ovate":
        w = np.sin(np.pi * np.clip(t, 0.0, 1.0) ** 0.62) ** 0.9
        w = w * (1.0 - 0.07 * (1.0 - np.abs(np.sin(t * 30.0))))
    else:
        w = np.sin(np.pi * np.clip(t, 0.0, 1.0) ** 0.72) ** 0.85
        w = w * (1.0 - 0.025 * (1.0 - np.abs(np.sin(t * 46.0))))  # fine serration
    inside = np.where(t < 0.0, a <= 0.07, (a <= w) & (t <= 1.0))
    ridge = 1.0 - np.abs(np.mod(t * 5.0 - a * 1.4, 1.0) - 0.5) * 2.0
    smooth = np.clip((ridge - 0.9) / 0.1, 0.0, 1.0)
    smooth = smooth * smooth * (3.0 - 2.0 * smooth)
    vein = np.maximum(1.0 - a / 0.06, 0.0) * (t >= 0.0) + 0.5 * smooth * (1.0 - a)
    return inside, np.clip(vein, 0.0, 1.0)


def needle_twig(across: F64, along: F64) -> NDArray[np.bool_]:
    """Where a needle shoot's outline (:func:`leaf_outline`) is its twig, not a needle."""
    return (np.asarray(along) >= 0.0) & (np.asarray(across) < 0.06)


def linear_to_srgb(c: F64) -> F64:
    """The sRGB transfer function (IEC 61966-2-1), 0..1."""
    c = np.asarray(c, np.float64)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(np.maximum(c, 0.0031308), 1.0 / 2.4) - 0.055)


# ---------------------------------------------------------------------------
# bark texture
# ---------------------------------------------------------------------------

BARK_ALBEDO = np.array([0.33, 0.23, 0.15])
"""The bark's base colour, linear (the renderer's default bark colour)."""


def _tile_noise(size: int, cells: tuple[int, int], rng: np.random.Generator) -> F64:
    """Value noise on a (rows, cols) grid of ``cells`` that tiles seamlessly."""
    cy, cx = cells
    grid = rng.random((cy, cx))
    y = (np.arange(size) + 0.5) / size * cy
    x = (np.arange(size) + 0.5) / size * cx
    y0 = np.floor(y).astype(int)
    x0 = np.floor(x).astype(int)
    fy = y - y0
    fx = x - x0
    fy = fy * fy * (3 - 2 * fy)
    fx = fx * fx * (3 - 2 * fx)
    y1, x1 = (y0 + 1) % cy, (x0 + 1) % cx
    y0, x0 = y0 % cy, x0 % cx
    a = grid[np.ix_(y0, x0)]
    b = grid[np.ix_(y0, x1)]
    c = grid[np.ix_(y1, x0)]
    d = grid[np.ix_(y1, x1)]
    top = a + (b - a) * fx[None, :]
    bot = c + (d - c) * fx[None, :]
    return top + (bot - top) * fy[:, None]


def bark_height(size: int = 256, seed: int = 7) -> F64:
    """(size, size) tileable bark height field 0..1: vertical furrows
    (noise stretched along the branch) and some blotches, like the renderer's
    procedural bark. Rows run along the branch, columns around it."""
    rng = np.random.default_rng(seed)
    ridge = 0.65 * _tile_noise(size, (3, 22), rng) + 0.35 * _tile_noise(size, (7, 50), rng)
    furrow = np.clip((ridge - 0.25) / 0.35, 0.0, 1.0)
    furrow = furrow * furrow * (3 - 2 * furrow)
    return 0.8 * furrow + 0.2 * _tile_noise(size, (16, 16), rng)


def bark_textures(size: int = 256, seed: int = 7, strength: float = 3.0,
                  albedo: F64 | None = None) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """Tileable bark base colour (size, size, 3) sRGB and tangent-space normal
    map (size, size, 3) (glTF convention: +X along +u, +Y toward the image's
    top, i.e. ``-v``). ``albedo``: the bark's linear colour (a species'),
    default :data:`BARK_ALBEDO`."""
    h = bark_height(size, seed)
    rng = np.random.default_rng(seed + 1)
    blotch = _tile_noise(size, (4, 9), rng)
    furrow = np.clip((h - 0.1) / 0.7, 0.0, 1.0)
    base = BARK_ALBEDO if albedo is None else np.asarray(albedo, np.float64)
    albedo = base[None, None, :] * (0.55 + 0.55 * furrow[..., None]) * (0.85 + 0.3 * blotch[..., None])
    lichen = 0.25 * np.clip((blotch - 0.6) / 0.3, 0.0, 1.0)[..., None]
    albedo = albedo * (1 - lichen) + np.array([0.33, 0.36, 0.24]) * lichen
    colour = np.round(255.0 * linear_to_srgb(np.clip(albedo, 0.0, 1.0))).astype(np.uint8)
    # normals from the height field: n ~ (-k dh/du, +k dh/dv, 1) per pixel, v down the rows
    k = strength * size / 64.0
    gu = 0.5 * (np.roll(h, -1, axis=1) - np.roll(h, 1, axis=1))
    gv = 0.5 * (np.roll(h, -1, axis=0) - np.roll(h, 1, axis=0))
    n = np.stack([-k * gu, k * gv, np.ones_like(h)], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    normal = np.round(255.0 * (0.5 * n + 0.5)).astype(np.uint8)
    return colour, normal
