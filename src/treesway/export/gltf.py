"""Binary glTF 2.0 (.glb) of a baked clip, written with pygltflib.

Layout (see ``docs/export.md``):

- one node per branch, in the model's order (node ``i + 1`` is branch ``i``;
  node 0 is the tree's root node, identity, whose children are the trunks).
  Its ``translation`` is ``branch_attach`` (the base in the parent's local
  frame; a trunk: the world base) and its animated ``rotation`` is the
  branch's local rotation ``rot[parent].T @ rot[i]`` (a trunk: ``rot[i]``), so
  the node's world transform is the simulation's ``branch_matrices()``;
- each branch node has a mesh: a tapered tube in its local frame (bark);
- each terminal branch with leaves has one child node (identity transform)
  with one mesh holding all its leaves as quads (leaf material: texture alpha
  mask, double-sided). Their flutter is baked as ``flutter_targets`` morph
  targets per cluster: the principal components of the exact per-frame leaf
  vertex positions of that cluster, with animated morph weights (the scores,
  scaled into [-1, 1]). ``flutter_targets=0`` leaves them rigid on the branch.
- one animation, "sway": LINEAR rotation keyframes for every branch node and
  LINEAR weight keyframes for every leaf node, at the clip's frame times.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np
import pygltflib as g
from numba import njit
from numpy.typing import NDArray

from treesway import __version__

from . import mesh as meshes
from .motion import BakedMotion

F64 = NDArray[np.float64]

BARK_COLOUR = (0.33, 0.23, 0.15, 1.0)
LEAF_COLOUR = (0.24, 0.45, 0.13, 1.0)


@dataclass(frozen=True)
class GltfOptions:
    """What goes into the .glb.

    Attributes:
        leaves: include the leaves. Default True.
        flutter_targets: morph targets per leaf cluster for the flutter, 0 for
            rigid leaves. Default 4.
        tube_sides: vertices per ring of the branch tubes. Default 8.
    """

    leaves: bool = True
    flutter_targets: int = 4
    tube_sides: int = 8


@dataclass
class GltfStats:
    """What was written: counts and the flutter's fidelity."""

    n_nodes: int = 0
    n_branch_nodes: int = 0
    n_leaf_nodes: int = 0
    n_leaves: int = 0
    n_frames: int = 0
    flutter_targets: int = 0
    flutter_variance_captured: float = float("nan")
    flutter_rms_error_m: float = float("nan")


class _Builder:
    """One binary buffer, its buffer views and accessors."""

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

    def accessor(self, view: int, arr: NDArray, kind: str, *, offset: int = 0, minmax: bool = False) -> int:
        """Accessor of ``arr`` (count, components) or (count,) stored at ``offset``
        in ``view`` (the bytes must already be there)."""
        ctype = {np.dtype(np.float32): g.FLOAT, np.dtype(np.uint16): g.UNSIGNED_SHORT,
                 np.dtype(np.uint32): g.UNSIGNED_INT}[arr.dtype]
        count = int(arr.shape[0])
        acc = g.Accessor(bufferView=view, byteOffset=offset, componentType=ctype, count=count, type=kind)
        if minmax:
            a2 = arr.reshape(count, -1)
            acc.min = [float(v) for v in a2.min(axis=0)]
            acc.max = [float(v) for v in a2.max(axis=0)]
        self.doc.accessors.append(acc)
        return len(self.doc.accessors) - 1

    def array(self, arr: NDArray, kind: str, target: int | None = None, minmax: bool = False) -> int:
        """A new view holding ``arr`` and an accessor of it."""
        arr = np.ascontiguousarray(arr)
        return self.accessor(self.view(arr.tobytes(), target), arr, kind, minmax=minmax)

    def blob(self) -> bytes:
        data = b"".join(self.chunks)
        return data + b"\0" * (-len(data) % 4)


def glb_bytes(motion: BakedMotion, options: GltfOptions | None = None,
              progress: bool = False) -> tuple[bytes, GltfStats]:
    """The .glb file of ``motion`` as bytes, and what it holds."""
    from tqdm import tqdm

    opt = options or GltfOptions()
    m = motion.model
    nf = motion.n_frames
    stats = GltfStats(n_frames=nf)
    doc = g.GLTF2(asset=g.Asset(generator=f"treesway {__version__} (pygltflib)", version="2.0"))
    b = _Builder(doc)
    settings = dict(motion.settings, fps=motion.fps, duration_s=motion.duration_s, loop=motion.loop,
                    loop_fade_s=motion.loop_fade_s, start_time_s=motion.start_time_s)
    doc.scenes = [g.Scene(name=m.name, nodes=[0], extras={"treesway": json.loads(json.dumps(settings))})]
    doc.scene = 0
    doc.materials.append(g.Material(
        name="bark", doubleSided=False,
        pbrMetallicRoughness=g.PbrMetallicRoughness(baseColorFactor=list(BARK_COLOUR), metallicFactor=0.0,
                                                    roughnessFactor=0.9)))
    root = g.Node(name=m.name, children=[])
    doc.nodes.append(root)

    # ---- branches ------------------------------------------------------------
    sides = opt.tube_sides
    r1 = meshes.tip_radii(m)
    pos_all = np.empty((m.n_branch, 2 * sides, 3), np.float32)
    nrm_all = np.empty((m.n_branch, 2 * sides, 3), np.float32)
    for i in range(m.n_branch):
        p, nn = meshes.branch_tube(float(m.branch_length[i]), float(m.branch_radius[i]), float(r1[i]), sides)
        pos_all[i], nrm_all[i] = p, nn
    # one view per attribute for all tubes (each tube's accessor at its offset)
    vpos = b.view(pos_all.tobytes(), g.ARRAY_BUFFER, stride=12)
    vnrm = b.view(nrm_all.tobytes(), g.ARRAY_BUFFER, stride=12)
    idx_acc = b.array(meshes.tube_indices(sides), g.SCALAR, g.ELEMENT_ARRAY_BUFFER)
    stride = 2 * sides * 12
    for i in range(m.n_branch):
        pa = b.accessor(vpos, pos_all[i], g.VEC3, offset=i * stride, minmax=True)
        na = b.accessor(vnrm, nrm_all[i], g.VEC3, offset=i * stride)
        doc.meshes.append(g.Mesh(name=f"branch_{i}", primitives=[g.Primitive(
            attributes=g.Attributes(POSITION=pa, NORMAL=na), indices=idx_acc, material=0)]))
    q = motion.local_quat.astype(np.float32)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    for i in range(m.n_branch):
        node = g.Node(name=f"branch_{i}", mesh=i, translation=[float(v) for v in m.branch_attach[i]],
                      rotation=[float(v) for v in q[0, i]], children=[])
        doc.nodes.append(node)
        par = int(m.branch_parent[i])
        (doc.nodes[par + 1] if par >= 0 else root).children.append(i + 1)
    stats.n_branch_nodes = m.n_branch

    # ---- animation ---------------------------------------------------------
    anim = g.Animation(name="sway")
    times = motion.times.astype(np.float32)
    t_acc = b.array(times, g.SCALAR, minmax=True)
    rq = np.ascontiguousarray(np.swapaxes(q, 0, 1))  # (n_branch, nf, 4)
    vrot = b.view(rq.tobytes())
    for i in range(m.n_branch):
        out = b.accessor(vrot, rq[i], g.VEC4, offset=i * nf * 16)
        anim.samplers.append(g.AnimationSampler(input=t_acc, output=out, interpolation=g.ANIM_LINEAR))
        anim.channels.append(g.AnimationChannel(sampler=len(anim.samplers) - 1,
                                                target=g.AnimationChannelTarget(node=i + 1, path="rotation")))

    # ---- leaves --------------------------------------------------------------
    if opt.leaves and m.n_leaf:
        _add_leaves(doc, b, anim, motion, opt, stats, t_acc, progress and tqdm is not None)
    doc.animations.append(anim)
    stats.n_nodes = len(doc.nodes)
    blob = b.blob()
    doc.buffers = [g.Buffer(byteLength=len(blob))]
    doc.set_binary_blob(blob)
    return b"".join(doc.save_to_bytes()), stats


def _add_leaves(doc: g.GLTF2, b: _Builder, anim: g.Animation, motion: BakedMotion, opt: GltfOptions,
                stats: GltfStats, t_acc: int, progress: bool) -> None:
    from tqdm import tqdm

    m = motion.model
    nf = motion.n_frames
    png = meshes.leaf_mask_png()
    doc.images.append(g.Image(name="leaf_mask", mimeType="image/png", bufferView=b.view(png)))
    doc.samplers.append(g.Sampler(magFilter=g.LINEAR, minFilter=g.LINEAR_MIPMAP_LINEAR,
                                  wrapS=g.CLAMP_TO_EDGE, wrapT=g.CLAMP_TO_EDGE))
    doc.textures.append(g.Texture(name="leaf_mask", sampler=0, source=0))
    doc.materials.append(g.Material(
        name="leaf", doubleSided=True, alphaMode=g.MASK, alphaCutoff=0.5,
        pbrMetallicRoughness=g.PbrMetallicRoughness(baseColorFactor=list(LEAF_COLOUR),
                                                    baseColorTexture=g.TextureInfo(index=0),
                                                    metallicFactor=0.0, roughnessFactor=0.7)))
    leaf_mat = len(doc.materials) - 1
    k_targets = opt.flutter_targets if motion.leaf_angles is not None else 0
    order = np.argsort(m.leaf_branch, kind="stable")
    branches, starts = np.unique(m.leaf_branch[order], return_index=True)
    ends = np.append(starts[1:], order.size)
    total_var = 0.0
    kept_var = 0.0
    for bi, s, e in tqdm(list(zip(branches, starts, ends)), desc="leaf meshes", unit="cluster",
                         disable=not progress, leave=False):
        leaves = order[s:e]
        pos, nrm, uv, idx = meshes.leaf_quads(m, leaves)
        targets: list[g.Attributes] = []
        weights: NDArray[np.float32] | None = None
        if k_targets > 0:
            assert motion.leaf_angles is not None
            corners = meshes.leaf_corners_leafframe(m.leaf_length[leaves], m.leaf_width[leaves])
            flut = meshes.flutter_rotation(motion.leaf_angles[:, leaves].astype(np.float64))  # (nf, k, 3, 3)
            rot = np.einsum("lij,fljk->flik", m.leaf_rot[leaves], flut)
            vt = m.leaf_offset[leaves][None, :, None, :] + np.einsum("flij,lvj->flvi", rot, corners)
            d = vt.reshape(nf, -1)
            mean = d.mean(axis=0)
            x = d - mean
            comp, var, kept = principal_components(x, k_targets)
            kk = comp.shape[0]
            scores = x @ comp.T  # (nf, kk)
            total_var += var
            kept_var += kept
            scale = np.abs(scores).max(axis=0)
            scale[scale < 1e-12] = 1.0
            disp = np.zeros((k_targets, pos.shape[0], 3))
            disp[:kk] = (comp[:kk] * scale[:, None]).reshape(kk, -1, 3)
            weights = np.zeros((nf, k_targets), np.float32)
            weights[:, :kk] = scores / scale
            pos = mean.reshape(-1, 3)
            for t in range(k_targets):
                targets.append(g.Attributes(POSITION=b.array(disp[t].astype(np.float32), g.VEC3, g.ARRAY_BUFFER,
                                                             minmax=True)))
        big = pos.shape[0] > 65535
        prim = g.Primitive(
            attributes=g.Attributes(POSITION=b.array(pos.astype(np.float32), g.VEC3, g.ARRAY_BUFFER, minmax=True),
                                    NORMAL=b.array(nrm.astype(np.float32), g.VEC3, g.ARRAY_BUFFER),
                                    TEXCOORD_0=b.array(uv.astype(np.float32), g.VEC2, g.ARRAY_BUFFER)),
            indices=b.array(idx.astype(np.uint32 if big else np.uint16), g.SCALAR, g.ELEMENT_ARRAY_BUFFER),
            material=leaf_mat, targets=targets)
        mesh = g.Mesh(name=f"leaves_{bi}", primitives=[prim])
        if weights is not None:
            mesh.weights = [float(v) for v in weights[0]]
        doc.meshes.append(mesh)
        node_index = len(doc.nodes)
        doc.nodes.append(g.Node(name=f"leaves_{bi}", mesh=len(doc.meshes) - 1))
        doc.nodes[int(bi) + 1].children.append(node_index)
        if weights is not None:
            out = b.array(weights.reshape(-1), g.SCALAR)
            anim.samplers.append(g.AnimationSampler(input=t_acc, output=out, interpolation=g.ANIM_LINEAR))
            anim.channels.append(g.AnimationChannel(sampler=len(anim.samplers) - 1,
                                                    target=g.AnimationChannelTarget(node=node_index, path="weights")))
        stats.n_leaf_nodes += 1
        stats.n_leaves += int(leaves.size)
    stats.flutter_targets = k_targets
    if total_var > 0:
        stats.flutter_variance_captured = kept_var / total_var
        stats.flutter_rms_error_m = float(np.sqrt(max(total_var - kept_var, 0.0) / (nf * m.n_leaf * 4)))


def principal_components(x: F64, k: int, power_iterations: int = 3) -> tuple[F64, float, float]:
    """The first ``k`` principal directions (k', D), orthonormal rows, of the
    (already centred) rows of ``x`` (frames x coordinates), the total squared
    norm of ``x`` and the part of it the directions capture.

    Randomised subspace iteration (Halko et al. 2011) with a fixed seed, so a
    file is reproducible. The products and the orthonormalisation run in a
    small numba kernel: one multi-threaded BLAS call per tiny matrix made the
    export of a big tree spend most of its time in thread start-up, and
    LAPACK's divide-and-conquer SVD sometimes fails to converge on these."""
    nf, dim = x.shape
    total = float(np.sum(x * x))
    p = min(dim, nf, k + 8)
    if p == 0 or total == 0.0:
        return np.zeros((0, dim)), total, 0.0
    rng = np.random.default_rng(0x5EAF)
    b = _subspace(np.ascontiguousarray(x), rng.standard_normal((dim, p)), power_iterations)
    bbt = b @ b.T  # (p, p): tiny
    w, v = np.linalg.eigh(bbt)
    order = np.argsort(w)[::-1][:k]
    order = order[w[order] > 1e-24 * max(total, 1e-300)]
    comp = (v[:, order].T @ b) / np.sqrt(w[order])[:, None]
    kept = float(np.sum(w[order]))
    return comp, total, min(kept, total)


@njit(cache=True)
def _orthonormalise(a):
    """Modified Gram-Schmidt on the columns of ``a`` (in place)."""
    n, p = a.shape
    for j in range(p):
        for i in range(j):
            d = 0.0
            for r in range(n):
                d += a[r, i] * a[r, j]
            for r in range(n):
                a[r, j] -= d * a[r, i]
        nrm = 0.0
        for r in range(n):
            nrm += a[r, j] * a[r, j]
        nrm = math.sqrt(nrm)
        inv = 1.0 / nrm if nrm > 1e-300 else 0.0
        for r in range(n):
            a[r, j] *= inv


@njit(cache=True)
def _matmul(a, b):
    n, m = a.shape
    p = b.shape[1]
    out = np.zeros((n, p))
    for i in range(n):
        for k in range(m):
            aik = a[i, k]
            for j in range(p):
                out[i, j] += aik * b[k, j]
    return out


@njit(cache=True)
def _subspace(x, omega, iterations):
    """``Q.T @ x`` (p, D) for ``Q`` an orthonormal basis of the dominant
    p-dimensional column space of ``x``, by subspace iteration from ``omega``."""
    xt = np.ascontiguousarray(x.T)
    q = _matmul(x, omega)
    _orthonormalise(q)
    for _ in range(iterations):
        z = _matmul(xt, q)
        _orthonormalise(z)
        q = _matmul(x, z)
        _orthonormalise(q)
    return _matmul(np.ascontiguousarray(q.T), x)
