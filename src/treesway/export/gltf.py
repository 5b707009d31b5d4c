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
from .skin import DEFAULT_MAX_JOINTS, Skeleton, select_shared, shared_groups, tree_ranges
from .winddata import wind_data

F64 = NDArray[np.float64]

RIGS = ("skin", "nodes")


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
        max_joints: joint budget per skin (``rig="skin"``). Default 256.
    """

    leaves: bool = True
    flutter_targets: int = 4
    tube_sides: int = geometry.TRUNK_SIDES
    rig: str = "skin"
    max_joints: int = DEFAULT_MAX_JOINTS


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


class _Builder:
    """One binary buffer, its buffer views and accessors."""

    CTYPE = {np.dtype(np.float32): g.FLOAT, np.dtype(np.uint8): g.UNSIGNED_BYTE,
             np.dtype(np.uint16): g.UNSIGNED_SHORT, np.dtype(np.uint32): g.UNSIGNED_INT}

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

    def image(self, name: str, png: bytes) -> int:
        self.doc.images.append(g.Image(name=name, mimeType="image/png", bufferView=self.view(png)))
        return len(self.doc.images) - 1

    def blob(self) -> bytes:
        data = b"".join(self.chunks)
        return data + b"\0" * (-len(data) % 4)


def _materials(doc: g.GLTF2, b: _Builder, leaves: bool) -> tuple[int, int]:
    """The bark and leaf materials (textures embedded); returns their indices
    (leaf: -1 without leaves)."""
    colour, normal = meshes.bark_pngs()
    doc.samplers.append(g.Sampler(magFilter=g.LINEAR, minFilter=g.LINEAR_MIPMAP_LINEAR, wrapS=g.REPEAT, wrapT=g.REPEAT))
    doc.textures.append(g.Texture(name="bark_color", sampler=0, source=b.image("bark_color", colour)))
    doc.textures.append(g.Texture(name="bark_normal", sampler=0, source=b.image("bark_normal", normal)))
    doc.materials.append(g.Material(
        name="bark", doubleSided=False, normalTexture=g.NormalMaterialTexture(index=1),
        pbrMetallicRoughness=g.PbrMetallicRoughness(baseColorTexture=g.TextureInfo(index=0), metallicFactor=0.0,
                                                    roughnessFactor=0.9)))
    if not leaves:
        return 0, -1
    doc.samplers.append(g.Sampler(magFilter=g.LINEAR, minFilter=g.LINEAR_MIPMAP_LINEAR,
                                  wrapS=g.CLAMP_TO_EDGE, wrapT=g.CLAMP_TO_EDGE))
    doc.textures.append(g.Texture(name="leaf", sampler=1, source=b.image("leaf", meshes.leaf_png())))
    doc.materials.append(g.Material(
        name="leaf", doubleSided=True, alphaMode=g.MASK, alphaCutoff=0.5,
        pbrMetallicRoughness=g.PbrMetallicRoughness(baseColorTexture=g.TextureInfo(index=2), metallicFactor=0.0,
                                                    roughnessFactor=0.7)))
    return 0, 1


def _primitive(b: _Builder, sm: meshes.SubMesh, material: int, joints: bool, n_joints: int = 0,
               targets: F64 | None = None) -> g.Primitive:
    """A primitive of ``sm``; ``joints``: JOINTS_0/WEIGHTS_0 from ``sm.joint``
    (one joint per vertex, weight 1); ``targets`` (K, V, 3) morph targets."""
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
        ww = np.zeros((sm.n_vertex, 4), np.uint8)
        ww[:, 0] = 255
        attrs.JOINTS_0 = b.array(jj, g.VEC4, va)
        attrs.WEIGHTS_0 = b.array(ww, g.VEC4, va, normalized=True)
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
    opt = options or GltfOptions()
    m = motion.model
    stats = GltfStats(rig=opt.rig, n_frames=motion.n_frames)
    doc = g.GLTF2(asset=g.Asset(generator=f"treesway {__version__} (pygltflib)", version="2.0"))
    b = _Builder(doc)
    settings = dict(motion.settings, fps=motion.fps, duration_s=motion.duration_s, loop=motion.loop,
                    loop_fade_s=motion.loop_fade_s, start_time_s=motion.start_time_s, rig=opt.rig)
    doc.scenes = [g.Scene(name=m.name, nodes=[])]
    doc.scene = 0
    with_leaves = opt.leaves and m.n_leaf > 0
    bark_mat, leaf_mat = _materials(doc, b, with_leaves)
    anim = g.Animation(name="sway")
    t_acc = b.array(motion.times.astype(np.float32), g.SCALAR, minmax=True)
    if opt.rig == "nodes":
        _nodes_rig(doc, b, anim, motion, opt, stats, t_acc, bark_mat, leaf_mat if with_leaves else -1, progress)
    else:
        extra = _skin_rig(doc, b, anim, motion, opt, stats, t_acc, bark_mat, leaf_mat if with_leaves else -1,
                          progress)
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
    angles = motion.leaf_angles[:, leaves].astype(np.float64)
    return (cluster_targets if cluster else flutter_targets)(motion.model, leaves, angles, k)


# ---------------------------------------------------------------------------
# skinned
# ---------------------------------------------------------------------------


def skeletons(motion: BakedMotion, max_joints: int) -> list[Skeleton]:
    """One :class:`~treesway.export.skin.Skeleton` per tree of the model;
    copies of one tree (the same ``tree_key``) get the same joints."""
    m = motion.model
    ranges = tree_ranges(m)
    out: list[Skeleton | None] = [None] * len(ranges)
    for group in shared_groups(m):
        for k, sk in zip(group, select_shared(motion, [ranges[k] for k in group], max_joints)):
            out[k] = sk
    return [sk for sk in out if sk is not None]


def _to_tree_frame(sm: meshes.SubMesh, placement: F64) -> meshes.SubMesh:
    """``sm`` (world rest pose) in a tree's own frame (bind space shared by copies of the tree)."""
    r, p = placement[:3, :3], placement[:3, 3]
    out = meshes.SubMesh(position=(sm.position - p) @ r, normal=sm.normal @ r, uv=sm.uv, joint=sm.joint,
                         indices=sm.indices, color=sm.color)
    if sm.tangent is not None:
        out.tangent = np.concatenate([sm.tangent[:, :3] @ r, sm.tangent[:, 3:]], axis=1)
    return out


def _tree_name(m, k: int) -> str:
    return m.name if getattr(m, "n_tree", 1) == 1 else f"tree_{k}"


def _skin_rig(doc, b: _Builder, anim, motion: BakedMotion, opt: GltfOptions, stats: GltfStats, t_acc: int,
              bark_mat: int, leaf_mat: int, progress: bool) -> dict:
    """Per tree: a skeleton, a skin, a bark and a leaf mesh node. Copies of one
    tree (``tree_key``) share the two meshes (bind pose in the tree's own
    frame), the inverse bind matrices and the flutter weights."""
    from tqdm import tqdm

    m = motion.model
    nf = motion.n_frames
    bark = geometry.bark_mesh(m, opt.tube_sides)
    colors = meshes.leaf_colors(m) if leaf_mat >= 0 else None
    sks = skeletons(motion, opt.max_joints)
    stats.n_trees = len(sks)
    group_of = {k: g[0] for g in shared_groups(m) for k in g}
    shared: dict[int, dict] = {}  # first tree of a group -> its meshes, IBMs, flutter
    total_e2 = 0.0
    n_samples = 0
    tip_max = 0.0
    fl_total = fl_kept = 0.0
    fl_k = 0
    for k, sk in enumerate(tqdm(sks, desc="trees", unit="tree", disable=not progress or len(sks) < 2, leave=False)):
        name = _tree_name(m, k)
        placement = m.tree_placement(k) if hasattr(m, "tree_placement") else np.eye(4)
        tree_node = len(doc.nodes)
        doc.nodes.append(g.Node(name=name, children=[]))
        doc.scenes[0].nodes.append(tree_node)
        t, q = sk.local_tracks(motion)  # (F, J, 3), (F, J, 4)
        q = q / np.linalg.norm(q, axis=-1, keepdims=True)
        first = len(doc.nodes)
        for jj, br in enumerate(sk.joints):
            doc.nodes.append(g.Node(name=f"branch_{int(br)}", translation=[float(v) for v in t[0, jj]],
                                    rotation=[float(v) for v in q[0, jj].astype(np.float32)], children=[]))
            p = sk.joint_parent[jj]
            (doc.nodes[first + p] if p >= 0 else doc.nodes[tree_node]).children.append(first + jj)
        lead = group_of.get(k, k)
        sh = shared.get(lead)
        if sh is None:
            sh = shared[lead] = {}
            ibm = np.zeros((sk.n_joints, 4, 4))
            fr = m.branch_frame[sk.joints]
            ibm[:, :3, :3] = np.swapaxes(fr, 1, 2)
            ibm[:, :3, 3] = -np.einsum("nji,nj->ni", fr, m.branch_base[sk.joints])
            ibm[:, 3, 3] = 1.0
            ibm = ibm @ placement  # bind space: the tree's own frame
            sh["ibm"] = b.array(np.ascontiguousarray(np.swapaxes(ibm, 1, 2)).reshape(-1, 16).astype(np.float32),
                                g.MAT4)
            sm = _to_tree_frame(meshes.skinned_bark(m, bark, sk.branches, sk.owner), placement)
            doc.meshes.append(g.Mesh(name=f"{name}_bark", primitives=[_primitive(b, sm, bark_mat, True, sk.n_joints)]))
            sh["bark"] = len(doc.meshes) - 1
            lv = np.flatnonzero(np.isin(m.leaf_branch, sk.branches)) if leaf_mat >= 0 else np.zeros(0, np.int64)
            sh["leaves"] = None
            sh["n_leaves"] = int(lv.size)
            if lv.size:
                ft = _flutter_for(motion, lv, opt.flutter_targets)
                lm = _to_tree_frame(meshes.skinned_leaves(m, lv, sk.owner, ft.base if ft is not None else None,
                                                          colors), placement)
                targets = None
                sh["weights"] = None
                if ft is not None:
                    targets = meshes.to_bind(m, lv, ft.targets).reshape(opt.flutter_targets, -1, 3)
                    targets = targets @ placement[:3, :3]
                    fl_total += ft.total
                    fl_kept += ft.kept
                    fl_k = opt.flutter_targets
                    sh["weights"] = b.array(ft.weights.astype(np.float32).reshape(-1), g.SCALAR)
                    sh["weights0"] = [float(v) for v in ft.weights[0]]
                mesh = g.Mesh(name=f"{name}_leaves", primitives=[_primitive(b, lm, leaf_mat, True, sk.n_joints,
                                                                            targets)])
                if ft is not None:
                    mesh.weights = sh["weights0"]
                doc.meshes.append(mesh)
                sh["leaves"] = len(doc.meshes) - 1
        doc.skins.append(g.Skin(name=f"{name}_skin", joints=list(range(first, first + sk.n_joints)),
                                inverseBindMatrices=sh["ibm"], skeleton=tree_node))
        skin = len(doc.skins) - 1
        # animation: rotations for every joint, translations where the parent branch was merged
        vrot, rq = _track_view(b, np.swapaxes(q, 0, 1))
        for jj in range(sk.n_joints):
            _channel(anim, t_acc, b.accessor(vrot, rq[jj], g.VEC4, offset=jj * nf * 16), first + jj, "rotation")
        moving = np.flatnonzero(sk.animated_translation(m))
        if moving.size:
            vtr, tr = _track_view(b, np.swapaxes(t[:, moving], 0, 1))
            for c, mj in enumerate(moving.tolist()):
                _channel(anim, t_acc, b.accessor(vtr, tr[c], g.VEC3, offset=c * nf * 12), first + mj, "translation")
        doc.nodes.append(g.Node(name=f"{name}_bark", mesh=sh["bark"], skin=skin))
        doc.scenes[0].nodes.append(len(doc.nodes) - 1)
        if sh["leaves"] is not None:
            node = len(doc.nodes)
            doc.nodes.append(g.Node(name=f"{name}_leaves", mesh=sh["leaves"], skin=skin))
            doc.scenes[0].nodes.append(node)
            if sh["weights"] is not None:
                _channel(anim, t_acc, sh["weights"], node, "weights")
            stats.n_leaves += sh["n_leaves"]
        err = sk.error
        stats.n_joints.append(sk.n_joints)
        total_e2 += err.rms_m ** 2 * sk.branches.size * nf
        n_samples += int(sk.branches.size) * nf
        tip_max = max(tip_max, err.max_m)
        joint_of = np.full(m.n_branch, -1, np.int64)
        joint_of[sk.branches] = sk.owner[sk.branches]
        extras: dict = {"treesway_joints": {"max_joints": opt.max_joints, "n_joints": sk.n_joints,
                                            "n_branches": int(sk.branches.size), **err.as_dict()},
                        "treesway_wind": wind_data(m, sk.branches, joint_of)}
        if hasattr(m, "tree_key"):
            extras["treesway_tree"] = {"name": m.tree_name[k], "key": m.tree_key[k],
                                       "shares_mesh_with_tree": int(lead),
                                       "placement": np.round(placement, 6).tolist()}
        doc.nodes[tree_node].extras = extras
    stats.tip_error_rms_cm = float(100.0 * np.sqrt(total_e2 / max(n_samples, 1)))
    stats.tip_error_max_cm = float(100.0 * tip_max)
    stats.flutter_targets = fl_k
    if fl_total > 0:
        stats.flutter_variance_captured = fl_kept / fl_total
        n_own = sum(sh["n_leaves"] for sh in shared.values())
        stats.flutter_rms_error_m = float(np.sqrt(max(fl_total - fl_kept, 0.0) / (nf * n_own * 4)))
    return {"max_joints": opt.max_joints, "n_joints": stats.n_joints, "n_trees": stats.n_trees,
            "n_distinct_trees": len(shared),
            "tip_error_rms_cm": round(stats.tip_error_rms_cm, 4), "tip_error_max_cm": round(stats.tip_error_max_cm, 4),
            "flutter_targets": fl_k}


# ---------------------------------------------------------------------------
# node per branch
# ---------------------------------------------------------------------------


def _nodes_rig(doc, b: _Builder, anim, motion: BakedMotion, opt: GltfOptions, stats: GltfStats, t_acc: int,
               bark_mat: int, leaf_mat: int, progress: bool) -> None:
    from tqdm import tqdm

    m = motion.model
    nf = motion.n_frames
    root = g.Node(name=m.name, children=[])
    doc.nodes.append(root)
    doc.scenes[0].nodes.append(0)
    bark = geometry.bark_mesh(m, opt.tube_sides)
    for i in range(m.n_branch):
        sm = meshes.branch_tube(m, bark, i)
        doc.meshes.append(g.Mesh(name=f"branch_{i}", primitives=[_primitive(b, sm, bark_mat, False)]))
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
    if leaf_mat < 0:
        return
    colors = meshes.leaf_colors(m)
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
    one mesh with a bark and a leaf primitive; ``piece_of`` (n_branch,) the
    piece of each branch, ``address`` (P, 2) the Labs ``(u, v)`` of each piece's
    texel, ``pivot`` (P, 3) its rest pivot."""
    doc = g.GLTF2(asset=g.Asset(generator=f"treesway {__version__} (pygltflib)", version="2.0"))
    b = _Builder(doc)
    with_leaves = opt.leaves and model.n_leaf > 0
    bark_mat, leaf_mat = _materials(doc, b, with_leaves)
    bark = geometry.bark_mesh(model, opt.tube_sides)
    subs = [(meshes.skinned_bark(model, bark, np.arange(model.n_branch), piece_of), bark_mat)]
    if with_leaves:
        subs.append((meshes.skinned_leaves(model, np.arange(model.n_leaf), piece_of), leaf_mat))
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
