"""Export meshes from the shared geometry policy (:mod:`treesway.geometry`).

- :func:`skinned_bark`: one tree's bark in the bind pose (the rest pose, in
  world metres) with each vertex's joint; the tube's top rings are bound to
  the joint of the continuing child, so joins stay closed in every pose;
- :func:`skinned_leaves`: one tree's leaves, four corners each, in the bind
  pose, with per-leaf colour and the leaf's joint;
- :func:`branch_tube`: one branch's tube in its own frame, for the
  node-per-branch rig (its top ring at the child's rest pose);
- the species look (:func:`looks`): per species present, the bark colour
  and the leaf outline of the renderer (:class:`treesway.trees.species.SpeciesLook`)
  baked into a bark texture and a leaf texture (:func:`bark_pngs`,
  :func:`leaf_png`), shared by the trees of that species; each leaf's colour
  variation as a vertex colour relative to its species' texture
  (:func:`leaf_colors`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from treesway import geometry

from .images import png_bytes

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]


@dataclass
class SubMesh:
    """Vertex arrays of one primitive (bind pose or a branch frame).

    Attributes: ``position``, ``normal`` (V, 3); ``tangent`` (V, 4) or None;
    ``uv`` (V, 2) texture coordinates (glTF's: v grows down the image); ``color``
    (V, 3) linear or None; ``joint`` (V,) index into the skin's joints (or
    the branch for unskinned meshes); ``indices`` (T, 3).
    """

    position: F64
    normal: F64
    uv: F64
    joint: I64
    indices: I64
    tangent: F64 | None = None
    color: F64 | None = None

    @property
    def n_vertex(self) -> int:
        return int(self.position.shape[0])


def _select(mask: NDArray[np.bool_], indices: I64) -> tuple[I64, I64]:
    """Vertex ids kept by ``mask`` and the triangles among them, renumbered."""
    keep = np.flatnonzero(mask)
    new = np.full(mask.size, -1, np.int64)
    new[keep] = np.arange(keep.size)
    tri = new[indices]
    return keep, tri[(tri >= 0).all(axis=1)]


Bind = tuple[int, F64, F64]
"""A bind pose other than the rest pose: the first branch ``b0`` of a tree
(one range of branches) and its branches' bind frames (n, 3, 3) and bases
(n, 3) in order (:meth:`treesway.export.skin.Skeleton.bind_pose`)."""


def bind_frames(model, idx: NDArray[np.integer], bind: Bind | None) -> tuple[F64, F64]:
    """The bind frames and bases of branches ``idx``: the rest pose, or ``bind``'s."""
    if bind is None:
        return model.branch_frame[idx], model.branch_base[idx]
    b0, fr, base = bind
    k = np.asarray(idx) - b0
    return fr[k], base[k]


def skinned_bark(model, bark: geometry.BarkMesh, branches: I64, owner: I64, bind: Bind | None = None) -> SubMesh:
    """The bark of ``branches`` (one tree) in the bind pose (the rest pose, or
    ``bind``); ``owner`` maps each branch to its joint (index into the skin's
    joints)."""
    inside = np.zeros(model.n_branch, bool)
    inside[branches] = True
    keep, tri = _select(inside[bark.branch], bark.indices)
    if bind is None:
        pos, nrm, tan = bark.rest_world(model)
    else:
        pos = np.zeros((bark.n_vertex, 3))
        nrm = np.zeros((bark.n_vertex, 3))
        tan = np.zeros((bark.n_vertex, 3))
        fr, base = bind_frames(model, bark.bone[keep], bind)
        pos[keep] = base + np.einsum("vij,vj->vi", fr, bark.local[keep])
        nrm[keep] = np.einsum("vij,vj->vi", fr, bark.normal[keep])
        tan[keep] = np.einsum("vij,vj->vi", fr, bark.tangent[keep])
    tangent = np.concatenate([tan[keep], np.ones((keep.size, 1))], axis=1)
    return SubMesh(position=pos[keep], normal=nrm[keep], uv=bark.uv[keep], joint=owner[bark.bone[keep]], indices=tri,
                   tangent=tangent)


def leaf_albedo(model, seed: int = 0, draws: tuple[F64, F64, F64] | None = None) -> F64:
    """(n_leaf, 3) linear albedo of every leaf: the renderer's per-leaf colour
    with its crown occlusion folded in (``draws``: as
    :func:`treesway.geometry.leaf_tints`)."""
    tint, occl = geometry.leaf_tints(model, seed, draws=draws)
    return np.clip(tint * (0.55 + 0.45 * occl)[:, None], 0.0, 1.0)


@dataclass
class Look:
    """How the trees of one species (or of no species: the paper's broad
    green leaf and the default bark) look in an export.

    Attributes:
        name: ``""`` for the default look, else the species name (material
            names: ``bark`` / ``leaf``, or ``bark_<name>`` / ``leaf_<name>``).
        bark: (3,) linear bark albedo.
        leaf_shape: the leaf outline (:data:`treesway.geometry.LEAF_SHAPES`).
        leaf_tint: (3,) the species' leaf albedo, linear.
        leaf_scale: (3,) the brightest leaf albedo of the species in the model
            (per channel): its leaf texture holds the blade at this colour and
            each leaf's vertex colour is its albedo divided by it (0..1).
    """

    name: str
    bark: F64
    leaf_shape: str
    leaf_tint: F64
    leaf_scale: F64

    @property
    def bark_name(self) -> str:
        return f"bark_{self.name}" if self.name else "bark"

    @property
    def leaf_name(self) -> str:
        return f"leaf_{self.name}" if self.name else "leaf"


def look_keys(names) -> list[str]:
    """The look of each tree named ``names``: its species, or ``""`` (the default look)."""
    from treesway.trees.species import SPECIES

    return [n.removesuffix("-leafless") if n.removesuffix("-leafless") in SPECIES else "" for n in names]


def _look_order(model) -> tuple[dict[str, int], I64]:
    """The looks of ``model``'s trees, numbered in the order of their first
    tree, and each tree's number (n_tree,)."""
    order: dict[str, int] = {}
    names = getattr(model, "tree_name", None) or (model.name,)
    of_tree = np.array([order.setdefault(k, len(order)) for k in look_keys(names)], np.int64)
    return order, of_tree


def leaf_scales(model, albedo: F64) -> dict[str, F64]:
    """The brightest leaf albedo (3,) of each look of ``model`` that has
    leaves (``albedo``: its leaves', :func:`leaf_albedo`), by look."""
    order, of_tree = _look_order(model)
    leaf_look = of_tree[model.branch_tree[model.leaf_branch]] if model.n_leaf else np.zeros(0, np.int64)
    out = {}
    for key, i in order.items():
        mine = albedo[leaf_look == i]
        if len(mine):
            out[key] = mine.max(axis=0)
    return out


def looks(model, albedo: F64 | None = None, scales: dict[str, F64] | None = None) -> tuple[list[Look], I64]:
    """The distinct looks of ``model``'s trees (in the order of their first
    tree) and the look of each tree (n_tree,). ``scales``: each look's
    brightest leaf albedo (:func:`leaf_scales`, for a model not held whole:
    a :class:`treesway.export.recipe.ForestSummary`) instead of ``albedo``'s."""
    from treesway.trees.species import species_look

    if scales is None:
        scales = leaf_scales(model, leaf_albedo(model) if albedo is None else albedo)
    order, of_tree = _look_order(model)
    out = []
    for key in order:
        lk = species_look(key) if key else species_look("")
        scale = scales[key] if key in scales else np.asarray(lk.leaf_tint, np.float64)
        out.append(Look(name=key, bark=np.asarray(lk.bark if lk.bark is not None else geometry.BARK_ALBEDO, np.float64),
                        leaf_shape=lk.leaf_shape, leaf_tint=np.asarray(lk.leaf_tint, np.float64),
                        leaf_scale=np.maximum(scale, 1e-4)))
    return out, of_tree


def leaf_colors(model, seed: int = 0, albedo: F64 | None = None) -> F64:
    """(n_leaf, 3) linear vertex colour of every leaf: its albedo
    (:func:`leaf_albedo`, or ``albedo`` when given: its value for ``model``
    and ``seed``) divided by its species' ``leaf_scale`` (0..1): times the
    species' leaf texture it gives the renderer's colour."""
    albedo = leaf_albedo(model, seed) if albedo is None else albedo
    lks, of_tree = looks(model, albedo)
    if model.n_leaf == 0:
        return albedo
    scale = np.stack([lk.leaf_scale for lk in lks])[of_tree[model.branch_tree[model.leaf_branch]]]
    return np.clip(albedo / scale, 0.0, 1.0)


def skinned_leaves(model, leaves: NDArray[np.integer], owner: I64, corners_branch: F64 | None = None,
                   colors: F64 | None = None, bind: Bind | None = None) -> SubMesh:
    """The leaves ``leaves`` in the bind pose (the rest pose, or ``bind``),
    four corners each. ``corners_branch`` (k, 4, 3): corner positions in the
    branch frame (default: the rest pose)."""
    leaves = np.asarray(leaves)
    k = leaves.size
    if corners_branch is None:
        corners_branch = geometry.leaf_positions(model, leaves)
    b = model.leaf_branch[leaves]
    fr, base = bind_frames(model, b, bind)
    pos = base[:, None, :] + np.einsum("lij,lvj->lvi", fr, corners_branch)
    nrm = np.einsum("lij,lj->li", fr, model.leaf_rot[leaves][:, :, 1])
    tri = (geometry.LEAF_TRIANGLES[None] + 4 * np.arange(k)[:, None, None]).reshape(-1, 3)
    col = colors[leaves] if colors is not None else leaf_colors(model)[leaves]
    return SubMesh(position=pos.reshape(-1, 3), normal=np.repeat(nrm, 4, axis=0),
                   uv=np.tile(geometry.LEAF_UV, (k, 1)), joint=np.repeat(owner[b], 4), indices=tri,
                   color=np.repeat(col, 4, axis=0))


def to_bind(model, leaves: NDArray[np.integer], local: F64, bind: Bind | None = None) -> F64:
    """Branch-frame vectors (..., k, 4, 3) of leaf corners into the bind pose's axes."""
    fr, _ = bind_frames(model, model.leaf_branch[np.asarray(leaves)], bind)
    return np.einsum("lij,...lvj->...lvi", fr, local)


def branch_tube(model, bark: geometry.BarkMesh, i: int) -> SubMesh:
    """Branch ``i``'s tube in its own frame (the node-per-branch rig): the top
    ring, which the skinned mesh binds to the continuing child, sits at the
    child's rest pose."""
    sel = np.flatnonzero(bark.branch == i)
    lo = int(sel[0])
    pos, nrm, tan = bark.rest_world(model)
    fr = model.branch_frame[i]
    p = (pos[sel] - model.branch_base[i]) @ fr
    n = nrm[sel] @ fr
    t = tan[sel] @ fr
    tri = bark.indices[(bark.indices >= lo).all(axis=1) & (bark.indices <= sel[-1]).all(axis=1)] - lo
    return SubMesh(position=p, normal=n, uv=bark.uv[sel], joint=np.full(sel.size, i, np.int64), indices=tri,
                   tangent=np.concatenate([t, np.ones((sel.size, 1))], axis=1))


def bark_pngs(size: int = 256, albedo: F64 | None = None) -> tuple[bytes, bytes]:
    """PNG bytes of the bark base colour (of ``albedo``, linear; default the
    default bark) and normal map (see :func:`treesway.geometry.bark_textures`)."""
    colour, normal = geometry.bark_textures(size, albedo=albedo)
    return png_bytes(colour), png_bytes(normal)


def leaf_texture(look: Look, size: int = 128) -> NDArray[np.uint8]:
    """(size, size, 4) RGBA (sRGB) leaf texture of a species: the renderer's
    outline (:func:`treesway.geometry.leaf_outline`: broad, ovate or needle
    shoot), veins, stalk and needle twig, alpha 0 outside. A texel holds the
    renderer's albedo there for a leaf of the species' tint, scaled by
    ``leaf_scale / leaf_tint``, so that times a leaf's vertex colour
    (:func:`leaf_colors`) it is the renderer's colour of that leaf (the stalk
    and twig clipped where that exceeds 1)."""
    rows, cols = np.mgrid[0:size, 0:size]
    x = (cols + 0.5) / size * 2.0 - 1.0            # -1..1 across
    q = 1.0 - (rows + 0.5) / size                  # 0 at the stalk's end (bottom row) .. 1 at the tip
    t = (q - geometry.LEAF_PETIOLE) / (1.0 - geometry.LEAF_PETIOLE)  # the shader's blade coordinate
    a = np.abs(x)
    inside, vein = geometry.leaf_outline(a, t, look.leaf_shape)
    per_tint = look.leaf_scale / look.leaf_tint
    lin = look.leaf_scale * (1.0 + 0.45 * vein[..., None] * (np.array([1.25, 1.3, 0.9]) - 1.0))  # blade and veins
    if look.leaf_shape == "needle":
        lin = np.where(geometry.needle_twig(a, t)[..., None], geometry.NEEDLE_TWIG_ALBEDO * per_tint, lin)
    lin = np.where((t < 0.0)[..., None], geometry.LEAF_STALK_ALBEDO * per_tint, lin)
    rgba = np.zeros((size, size, 4), np.uint8)
    rgba[..., :3] = np.round(255.0 * geometry.linear_to_srgb(np.clip(lin, 0.0, 1.0)))
    rgba[..., 3] = np.where(inside, 255, 0)
    return rgba


def leaf_png(look: Look, size: int = 128) -> bytes:
    """PNG bytes of :func:`leaf_texture`."""
    return png_bytes(leaf_texture(look, size))
