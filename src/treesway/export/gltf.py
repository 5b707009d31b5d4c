"""Binary glTF 2.0 (.glb) of a baked clip, written with pygltflib.

Two layouts (see ``docs/export.md``):

- **skinned** (``rig="skin"``, the default): per tree one skin, one bark mesh
  and one leaf mesh (one primitive each), a joint node per kept branch
  (``--max-joints``, :mod:`treesway.export.skin`) with LINEAR rotation
  keyframes (and translation keyframes where the parent branch was merged
  away); leaf flutter as morph targets on the leaf mesh
  (:mod:`treesway.export.flutter`);
- **node per branch** (``rig="nodes"``): node ``i + 1`` is branch ``i`` with
  its own tube mesh and rotation keyframes, each leaf cluster a child node
  with its own mesh and morph targets.

Both use the geometry policy of :mod:`treesway.geometry` (taper, tube sides,
root flare, leaf shape), bark UVs, tangents, a procedural bark texture and
normal map, and the renderer's leaf look baked into the leaf texture with
the per-leaf colour as ``COLOR_0``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np
import pygltflib as g
from numpy.typing import NDArray

from treesway import __version__, geometry

from . import mesh as meshes
from .flutter import FlutterTargets, cluster_targets, flutter_targets
from .motion import BakedMotion
from .skin import DEFAULT_MAX_JOINTS, Skeleton, default_max_joints
from .winddata import wind_data

F64 = NDArray[np.float64]

RIGS = ("skin", "nodes")
DEFAULT_KEYFRAME_TOLERANCE_M = 5e-4
"""Default keyframe reduction tolerance of the skinned layout, m."""


@dataclass(frozen=True)
class GltfOptions:
    """What goes into the .glb.

    Attributes:
        leaves: include the leaves. Default True.
        flutter_targets: morph targets for the leaf flutter (per tree leaf
            mesh, or per cluster with ``rig="nodes"``), 0 for rigid leaves.
            Default 4.
        tube_sides: vertices per ring of a trunk's tube; two fewer per depth
            level, at least 5 (the renderer's rule). Default 16.
        rig: ``"skin"`` (one skinned mesh per tree and material) or
            ``"nodes"`` (a node and a mesh per branch). Default ``"skin"``.
        max_joints: joint budget per tree (skin, VAT pieces, USD joints).
            Default None: 256 for a model of one tree, 128 per tree in a
            forest (:data:`~treesway.export.skin.DEFAULT_FOREST_MAX_JOINTS`).
        quantize: the skinned layout's compact form (``KHR_mesh_quantization``
            positions and morph targets, byte normals and tangents, 16-bit
            rotations; see :mod:`treesway.export.quantize`). Default True.
        keyframe_tolerance_m: keyframe reduction of the skinned layout: a
            joint's track keeps every ``r``-th frame, the largest ``r`` that
            moves no tip it carries by more than this from the simulation,
            or no keyframes when the joint holds still to within it, m (>=
            0; 0 keeps every frame). Default 5e-4 (0.5 mm).
    """

    leaves: bool = True
    flutter_targets: int = 4
    tube_sides: int = geometry.TRUNK_SIDES
    rig: str = "skin"
    max_joints: int | None = None
    quantize: bool = True
    keyframe_tolerance_m: float = DEFAULT_KEYFRAME_TOLERANCE_M

    def for_model(self, model) -> GltfOptions:
        """These options with the joint budget resolved for ``model`` (see ``max_joints``)."""
        from dataclasses import replace

        return self if self.max_joints is not None else replace(self, max_joints=default_max_joints(model))

    @property
    def joints(self) -> int:
        """The joint budget (after :meth:`for_model`)."""
        return DEFAULT_MAX_JOINTS if self.max_joints is None else int(self.max_joints)


@dataclass
class GltfStats:
    """What was written: counts, the joint budget's error, the flutter's fidelity."""

    rig: str = "skin"
    n_nodes: int = 0
    n_meshes: int = 0
    n_trees: int = 0
    n_joints: list[int] = field(default_factory=list)
    n_branch_nodes: int = 0
    n_leaf_nodes: int = 0
    n_leaves: int = 0
    n_frames: int = 0
    flutter_targets: int = 0
    flutter_variance_captured: float = float("nan")
    flutter_rms_error_m: float = float("nan")
    tip_error_rms_cm: float = 0.0
    tip_error_max_cm: float = 0.0
    joint_budget_error_rms_cm: float = 0.0
    joint_budget_error_max_cm: float = 0.0
    keyframes_kept: int = 0
    keyframes_total: int = 0


class _Builder:
    """One binary buffer, its buffer views and accessors."""

    CTYPE = {np.dtype(np.float32): g.FLOAT, np.dtype(np.uint8): g.UNSIGNED_BYTE, np.dtype(np.int8): g.BYTE,
             np.dtype(np.uint16): g.UNSIGNED_SHORT, np.dtype(np.int16): g.SHORT, np.dtype(np.uint32): g.UNSIGNED_INT}

    def __init__(self, doc: g.GLTF2):
        self.doc = doc
        self.chunks: list[bytes] = []
        self.size = 0

    def view(self, data: bytes, target: int | None = None, stride: int | None = None) -> int:
        pad = -self.size % 4
        if pad:
            self.chunks.append(b"\0" * pad)
            self.size += pad
        self.doc.bufferViews.append(g.BufferView(buffer=0, byteOffset=self.size, byteLength=len(data), target=target,
                                                  byteStride=stride))
        self.chunks.append(data)
        self.size += len(data)
        return len(self.doc.bufferViews) - 1

    def accessor(self, view: int, arr: NDArray, kind: str, *, offset: int = 0, minmax: bool = False,
                 normalized: bool = False) -> int:
        """Accessor of ``arr`` (count, components) or (count,) stored at ``offset``
        in ``view`` (the bytes must already be there)."""
        count = int(arr.shape[0])
        acc = g.Accessor(bufferView=view, byteOffset=offset, componentType=self.CTYPE[arr.dtype], count=count,
                         type=kind, normalized=True if normalized else None)
        if minmax:
            a2 = arr.reshape(count, -1)
            acc.min = [float(v) for v in a2.min(axis=0)]
            acc.max = [float(v) for v in a2.max(axis=0)]
        self.doc.accessors.append(acc)
        return len(self.doc.accessors) - 1

    def array(self, arr: NDArray, kind: str, target: int | None = None, minmax: bool = False,
              normalized: bool = False) -> int:
        """A new view holding ``arr`` and an accessor of it."""
        arr = np.ascontiguousarray(arr)
        return self.accessor(self.view(arr.tobytes(), target), arr, kind, minmax=minmax, normalized=normalized)

    def attribute(self, arr: NDArray, kind: str, minmax: bool = False, normalized: bool = False) -> int:
        """A vertex attribute (V, c) in a view of its own; elements of 1- or
        2-byte components are padded to a 4-byte aligned stride."""
        arr = np.ascontiguousarray(arr)
        size = arr.shape[1] * arr.itemsize
        stride = None
        data = arr
        if size % 4:
            width = (size + 3) // 4 * 4 // arr.itemsize
            from .quantize import padded

            data = padded(arr, width)
            stride = width * arr.itemsize
        return self.accessor(self.view(data.tobytes(), g.ARRAY_BUFFER, stride), arr, kind, minmax=minmax,
                             normalized=normalized)

    def image(self, name: str, png: bytes) -> int:
        self.doc.images.append(g.Image(name=name, mimeType="image/png", bufferView=self.view(png)))
        return len(self.doc.images) - 1

    def blob(self) -> bytes:
        data = b"".join(self.chunks)
        return data + b"\0" * (-len(data) % 4)


@dataclass
class Materials:
    """The materials of a file: per species present (:func:`treesway.export.mesh.looks`)
    a bark material and a leaf material, shared by the trees of that species.

    Attributes:
        bark: (n_tree,) the bark material of each tree.
        leaf: (n_tree,) the leaf material of each tree (-1 without leaves).
        colors: (n_leaf, 3) each leaf's vertex colour (relative to its
            species' leaf texture), or None without leaves.
    """

    bark: NDArray[np.int64]
    leaf: NDArray[np.int64]
    colors: F64 | None


def _materials(doc: g.GLTF2, b: _Builder, model, leaves: bool) -> Materials:
    """The bark and leaf materials of every species in ``model`` (textures
    embedded: a bark colour texture per species, one shared bark normal map,
    a leaf texture per species)."""
    lks, of_tree = meshes.looks(model)
    doc.samplers.append(g.Sampler(magFilter=g.LINEAR, minFilter=g.LINEAR_MIPMAP_LINEAR, wrapS=g.REPEAT, wrapT=g.REPEAT))
    normal = None
    bark_of_look = []
    for lk in lks:
        colour, normal_png = meshes.bark_pngs(albedo=lk.bark)
        if normal is None:
            doc.textures.append(g.Texture(name="bark_normal", sampler=0, source=b.image("bark_normal", normal_png)))
            normal = len(doc.textures) - 1
        doc.textures.append(g.Texture(name=f"{lk.bark_name}_color", sampler=0,
                                      source=b.image(f"{lk.bark_name}_color", colour)))
        doc.materials.append(g.Material(
            name=lk.bark_name, doubleSided=False, normalTexture=g.NormalMaterialTexture(index=normal),
            pbrMetallicRoughness=g.PbrMetallicRoughness(baseColorTexture=g.TextureInfo(index=len(doc.textures) - 1),
                                                        metallicFactor=0.0, roughnessFactor=0.9)))
        bark_of_look.append(len(doc.materials) - 1)
    bark = np.array(bark_of_look, np.int64)[of_tree]
    if not leaves:
        return Materials(bark=bark, leaf=np.full(len(of_tree), -1, np.int64), colors=None)
    doc.samplers.append(g.Sampler(magFilter=g.LINEAR, minFilter=g.LINEAR_MIPMAP_LINEAR,
                                  wrapS=g.CLAMP_TO_EDGE, wrapT=g.CLAMP_TO_EDGE))
    leaf_of_look = []
    has_leaves = np.diff(np.asarray(model.tree_leaf_start)) > 0
    for i, lk in enumerate(lks):
        if not has_leaves[of_tree == i].any():
            leaf_of_look.append(-1)
            continue
        png = meshes.leaf_png(lk, 256 if lk.leaf_shape == "needle" else 128)
        doc.textures.append(g.Texture(name=lk.leaf_name, sampler=1, source=b.image(lk.leaf_name, png)))
        doc.materials.append(g.Material(
            name=lk.leaf_name, doubleSided=True, alphaMode=g.MASK, alphaCutoff=0.5,
            pbrMetallicRoughness=g.PbrMetallicRoughness(baseColorTexture=g.TextureInfo(index=len(doc.textures) - 1),
                                                        metallicFactor=0.0, roughnessFactor=0.7)))
        leaf_of_look.append(len(doc.materials) - 1)
    return Materials(bark=bark, leaf=np.array(leaf_of_look, np.int64)[of_tree], colors=meshes.leaf_colors(model))


def _primitive(b: _Builder, sm: meshes.SubMesh, material: int, joints: bool, n_joints: int = 0,
               targets: F64 | None = None, weights: int | None = None) -> g.Primitive:
    """A primitive of ``sm``; ``joints``: JOINTS_0/WEIGHTS_0 from ``sm.joint``
    (one joint per vertex, weight 1; ``weights``: a WEIGHTS_0 accessor to use);
    ``targets`` (K, V, 3) morph targets."""
    va = g.ARRAY_BUFFER
    attrs = g.Attributes(POSITION=b.array(sm.position.astype(np.float32), g.VEC3, va, minmax=True),
                         NORMAL=b.array(_unit(sm.normal).astype(np.float32), g.VEC3, va),
                         TEXCOORD_0=b.array(sm.uv.astype(np.float32), g.VEC2, va))
    if sm.tangent is not None:
        t = sm.tangent.copy()
        t[:, :3] = _unit(t[:, :3])
        attrs.TANGENT = b.array(t.astype(np.float32), g.VEC4, va)
    if sm.color is not None:
        c = np.ones((sm.n_vertex, 4))
        c[:, :3] = np.clip(sm.color, 0.0, 1.0)
        attrs.COLOR_0 = b.array(np.round(c * 65535).astype(np.uint16), g.VEC4, va, normalized=True)
    if joints:
        jt = np.uint8 if n_joints <= 256 else np.uint16
        jj = np.zeros((sm.n_vertex, 4), jt)
        jj[:, 0] = sm.joint
        attrs.JOINTS_0 = b.array(jj, g.VEC4, va)
        if weights is None:
            ww = np.zeros((sm.n_vertex, 4), np.uint8)
            ww[:, 0] = 255
            weights = b.array(ww, g.VEC4, va, normalized=True)
        attrs.WEIGHTS_0 = weights
    idx = sm.indices.reshape(-1)
    itype = np.uint16 if sm.n_vertex <= 65535 else np.uint32
    prim = g.Primitive(attributes=attrs, indices=b.array(idx.astype(itype), g.SCALAR, g.ELEMENT_ARRAY_BUFFER),
                       material=material)
    if targets is not None:
        prim.targets = [g.Attributes(POSITION=b.array(tk.astype(np.float32), g.VEC3, va, minmax=True))
                        for tk in targets]
    return prim


def _unit(v: F64) -> F64:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


def glb_bytes(motion: BakedMotion, options: GltfOptions | None = None,
              progress: bool = False) -> tuple[bytes, GltfStats]:
    """The .glb file of ``motion`` as bytes, and what it holds."""
    opt = (options or GltfOptions()).for_model(motion.model)
    m = motion.model
    stats = GltfStats(rig=opt.rig, n_frames=motion.n_frames)
    doc = g.GLTF2(asset=g.Asset(generator=f"treesway {__version__} (pygltflib)", version="2.0"))
    b = _Builder(doc)
    settings = dict(motion.settings, fps=motion.fps, duration_s=motion.duration_s, loop=motion.loop,
                    loop_fade_s=motion.loop_fade_s, start_time_s=motion.start_time_s, rig=opt.rig)
    doc.scenes = [g.Scene(name=m.name, nodes=[])]
    doc.scene = 0
    with_leaves = opt.leaves and m.n_leaf > 0
    mats = _materials(doc, b, m, with_leaves)
    anim = g.Animation(name="sway")
    t_acc = b.array(motion.times.astype(np.float32), g.SCALAR, minmax=True)
    if opt.rig == "nodes":
        _nodes_rig(doc, b, anim, motion, opt, stats, t_acc, mats, progress)
    else:
        from .skinned import skin_rig

        extra = skin_rig(doc, b, anim, motion, opt, stats, t_acc, mats, progress)
        settings.update(extra)
    doc.scenes[0].extras = {"treesway": json.loads(json.dumps(settings))}
    doc.animations.append(anim)
    stats.n_nodes = len(doc.nodes)
    stats.n_meshes = len(doc.meshes)
    blob = b.blob()
    doc.buffers = [g.Buffer(byteLength=len(blob))]
    doc.set_binary_blob(blob)
    return b"".join(doc.save_to_bytes()), stats


def _channel(anim: g.Animation, t_acc: int, out: int, node: int, path: str) -> None:
    anim.samplers.append(g.AnimationSampler(input=t_acc, output=out, interpolation=g.ANIM_LINEAR))
    anim.channels.append(g.AnimationChannel(sampler=len(anim.samplers) - 1,
                                            target=g.AnimationChannelTarget(node=node, path=path)))


def _track_view(b: _Builder, tracks: F64) -> tuple[int, NDArray]:
    """One view holding per-joint tracks (J, F, c) float32 contiguous; returns (view, array)."""
    arr = np.ascontiguousarray(tracks.astype(np.float32))
    return b.view(arr.tobytes()), arr


def _flutter_for(motion: BakedMotion, leaves: NDArray, k: int, cluster: bool = False) -> FlutterTargets | None:
    if k <= 0 or motion.leaf_angles is None or leaves.size == 0:
        return None
    if cluster:
        return cluster_targets(motion.model, leaves, motion.leaf_angles[:, leaves].astype(np.float64), k)
    lo, hi = int(leaves[0]), int(leaves[-1]) + 1
    contiguous = hi - lo == leaves.size and bool(np.all(np.diff(leaves) == 1))
    angles = motion.leaf_angles[:, lo:hi] if contiguous else motion.leaf_angles[:, leaves]  # a view when it can
    return flutter_targets(motion.model, leaves, angles, k)


def skeletons(motion: BakedMotion, max_joints: int) -> list[Skeleton]:
    """One skeleton per tree (see :func:`treesway.export.skinned.skeletons`)."""
    from .skinned import skeletons as _skeletons

    return _skeletons(motion, max_joints)


# ---------------------------------------------------------------------------
# node per branch
# ---------------------------------------------------------------------------


def _nodes_rig(doc, b: _Builder, anim, motion: BakedMotion, opt: GltfOptions, stats: GltfStats, t_acc: int,
               mats: Materials, progress: bool) -> None:
    from tqdm import tqdm

    m = motion.model
    nf = motion.n_frames
    root = g.Node(name=m.name, children=[])
    doc.nodes.append(root)
    doc.scenes[0].nodes.append(0)
    bark = geometry.bark_mesh(m, opt.tube_sides)
    for i in range(m.n_branch):
        sm = meshes.branch_tube(m, bark, i)
        doc.meshes.append(g.Mesh(name=f"branch_{i}",
                                 primitives=[_primitive(b, sm, int(mats.bark[m.branch_tree[i]]), False)]))
    q = motion.local_quat.astype(np.float32)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    for i in range(m.n_branch):
        node = g.Node(name=f"branch_{i}", mesh=i, translation=[float(v) for v in m.branch_attach[i]],
                      rotation=[float(v) for v in q[0, i]], children=[])
        doc.nodes.append(node)
        par = int(m.branch_parent[i])
        (doc.nodes[par + 1] if par >= 0 else root).children.append(i + 1)
    stats.n_branch_nodes = m.n_branch
    vrot, rq = _track_view(b, np.swapaxes(q, 0, 1))
    for i in range(m.n_branch):
        _channel(anim, t_acc, b.accessor(vrot, rq[i], g.VEC4, offset=i * nf * 16), i + 1, "rotation")
    root.extras = {"treesway_wind": wind_data(m, np.arange(m.n_branch))}
    if mats.colors is None:
        return
    colors = mats.colors
    order = np.argsort(m.leaf_branch, kind="stable")
    branches, starts = np.unique(m.leaf_branch[order], return_index=True)
    ends = np.append(starts[1:], order.size)
    total = kept = 0.0
    identity = np.arange(m.n_branch)
    for bi, s, e in tqdm(list(zip(branches, starts, ends)), desc="leaf meshes", unit="cluster",
                         disable=not progress, leave=False):
        leaves = order[s:e]
        ft = _flutter_for(motion, leaves, opt.flutter_targets, cluster=True)
        corners = ft.base if ft is not None else geometry.leaf_positions(m, leaves)
        k = leaves.size
        tri = (geometry.LEAF_TRIANGLES[None] + 4 * np.arange(k)[:, None, None]).reshape(-1, 3)
        nrm = np.repeat(m.leaf_rot[leaves][:, :, 1], 4, axis=0)
        sm = meshes.SubMesh(position=corners.reshape(-1, 3), normal=nrm, uv=np.tile(geometry.LEAF_UV, (k, 1)),
                            joint=identity[np.repeat(m.leaf_branch[leaves], 4)], indices=tri,
                            color=np.repeat(colors[leaves], 4, axis=0))
        targets = ft.targets.reshape(opt.flutter_targets, -1, 3) if ft is not None else None
        leaf_mat = int(mats.leaf[m.branch_tree[bi]])
        mesh = g.Mesh(name=f"leaves_{bi}", primitives=[_primitive(b, sm, leaf_mat, False, targets=targets)])
        if ft is not None:
            mesh.weights = [float(v) for v in ft.weights[0]]
            total += ft.total
            kept += ft.kept
        doc.meshes.append(mesh)
        node_index = len(doc.nodes)
        doc.nodes.append(g.Node(name=f"leaves_{bi}", mesh=len(doc.meshes) - 1))
        doc.nodes[int(bi) + 1].children.append(node_index)
        if ft is not None:
            _channel(anim, t_acc, b.array(ft.weights.astype(np.float32).reshape(-1), g.SCALAR), node_index, "weights")
        stats.n_leaf_nodes += 1
        stats.n_leaves += int(k)
    stats.flutter_targets = opt.flutter_targets if motion.leaf_angles is not None else 0
    if total > 0:
        stats.flutter_variance_captured = kept / total
        stats.flutter_rms_error_m = float(np.sqrt(max(total - kept, 0.0) / (nf * m.n_leaf * 4)))


# ---------------------------------------------------------------------------
# static mesh of a VAT set
# ---------------------------------------------------------------------------


def vat_mesh_glb(model, opt: GltfOptions, piece_of: NDArray, address: F64, pivot: F64) -> bytes:
    """The static rest-pose mesh of a VAT set (see :mod:`treesway.export.vat`):
    one mesh with a bark and a leaf primitive per species (material);
    ``piece_of`` (n_branch,) the
    piece of each branch, ``address`` (P, 2) the Labs ``(u, v)`` of each piece's
    texel, ``pivot`` (P, 3) its rest pivot."""
    doc = g.GLTF2(asset=g.Asset(generator=f"treesway {__version__} (pygltflib)", version="2.0"))
    b = _Builder(doc)
    with_leaves = opt.leaves and model.n_leaf > 0
    mats = _materials(doc, b, model, with_leaves)
    bark = geometry.bark_mesh(model, opt.tube_sides)
    subs = []  # a bark primitive per bark material, then a leaf primitive per leaf material
    for mat in dict.fromkeys(mats.bark.tolist()):
        br = np.flatnonzero(mats.bark[model.branch_tree] == mat)
        subs.append((meshes.skinned_bark(model, bark, br, piece_of), mat))
    if with_leaves:
        leaf_mat = mats.leaf[model.branch_tree[model.leaf_branch]]
        for mat in dict.fromkeys(leaf_mat.tolist()):
            lv = np.flatnonzero(leaf_mat == mat)
            subs.append((meshes.skinned_leaves(model, lv, piece_of, colors=mats.colors), mat))
    prims = []
    for sm, mat in subs:
        prim = _primitive(b, sm, mat, False)
        piece = sm.joint
        a = address[piece]
        pv = pivot[piece]
        va = g.ARRAY_BUFFER
        # glTF stores 1 - v: an engine's importer turns these back into the Labs values
        prim.attributes.TEXCOORD_1 = b.array(np.stack([a[:, 0], 1.0 - a[:, 1]], 1).astype(np.float32), g.VEC2, va)
        prim.attributes.TEXCOORD_2 = b.array(np.stack([pv[:, 0], np.ones(len(pv))], 1).astype(np.float32), g.VEC2, va)
        prim.attributes.TEXCOORD_3 = b.array(np.stack([pv[:, 1], pv[:, 2]], 1).astype(np.float32), g.VEC2, va)
        prims.append(prim)
    doc.meshes.append(g.Mesh(name=f"{model.name}_vat", primitives=prims))
    doc.nodes.append(g.Node(name=f"{model.name}_vat", mesh=0))
    doc.scenes = [g.Scene(name=model.name, nodes=[0])]
    doc.scene = 0
    blob = b.blob()
    doc.buffers = [g.Buffer(byteLength=len(blob))]
    doc.set_binary_blob(blob)
    return b"".join(doc.save_to_bytes())
