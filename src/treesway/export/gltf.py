"""The glTF 2.0 toolkit the exporters share (pygltflib): one binary buffer and
its views and accessors (:class:`Builder`), the materials of a file
(:func:`materials`), a mesh primitive (:func:`primitive`), an animation
channel (:func:`channel`) and the leaf flutter of a cluster of leaves
(:func:`flutter_for`).

The files are assembled in :mod:`treesway.export.glb` from the two layouts,
:mod:`treesway.export.skinned` (one skin per tree) and
:mod:`treesway.export.nodes` (a node per branch); :mod:`treesway.export.options`
holds :class:`GltfOptions` (re-exported here).
"""

from __future__ import annotations

import gc
import json
import struct
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, fields, is_dataclass

import numpy as np
import pygltflib as g
from numpy.typing import NDArray

from . import mesh as meshes
from .flutter import FlutterTargets, cluster_targets, feature_room, flutter_targets
from .images import png_bytes
from .mips import alpha_scales
from .motion import BakedMotion
from .options import DEFAULT_KEYFRAME_TOLERANCE_M, RIGS, GltfOptions, GltfStats

__all__ = ["DEFAULT_KEYFRAME_TOLERANCE_M", "RIGS", "Builder", "GltfOptions", "GltfStats", "Materials",
           "ThreadBuffers", "channel", "collector_paused", "document_json", "flutter_for", "glb_parts", "materials",
           "primitive", "track_view", "unit"]

F64 = NDArray[np.float64]

LEAF_ALPHA_CUTOFF = 0.5
ALPHA_MIP_SCALE = "treesway_alpha_mip_scale"
"""A leaf material's ``extras`` key: per mip level of its texture (as an
engine builds the chain, 2 x 2 means) the alpha factor that keeps level 0's
coverage (:func:`treesway.export.mips.alpha_scales`)."""


class Builder:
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
            # each component's values contiguous (15x faster) where the bounds are the same in any order:
            # integers, and floats without zeros or NaN (which of -0.0 and 0.0, or of two NaNs, a reduction
            # keeps depends on its order)
            if a2.dtype.kind in "iu" or (np.isfinite(a2).all() and a2.all()):
                a2 = np.ascontiguousarray(a2.T)
                lo, hi = a2.min(axis=1), a2.max(axis=1)
            else:
                lo, hi = a2.min(axis=0), a2.max(axis=0)
            acc.min = [float(v) for v in lo]
            acc.max = [float(v) for v in hi]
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

    def glb(self) -> list[bytes]:
        """The .glb file of the document and this buffer, as parts to write
        one after another (:func:`glb_parts`); sets the document's one buffer."""
        return glb_parts(self.doc, self.chunks, self.size)


_FIELDS: dict[type, tuple[str, ...]] = {}


def _plain(obj):
    """``obj`` (a pygltflib document or any part of it) as plain dicts and
    lists, the same as pygltflib's ``gltf_asdict`` (field order kept,
    ``Attributes`` as their ``__dict__``) without its deep copy of every value."""
    t = type(obj)
    if t is g.Attributes:
        return dict(obj.__dict__)
    if t is list or t is tuple:
        return t(_plain(v) for v in obj)
    if t is dict:
        return {k: _plain(v) for k, v in obj.items()}
    names = _FIELDS.get(t)
    if names is None:
        if not is_dataclass(obj):
            return obj  # a number, a string, None
        names = _FIELDS[t] = tuple(f.name for f in fields(obj))
    return {k: _plain(getattr(obj, k)) for k in names}


def document_json(doc: g.GLTF2) -> bytes:
    """The glTF JSON of ``doc``, compact (no spaces, no indentation), the same
    text as pygltflib's ``save_to_bytes`` writes (the same keys in the same
    order, empty ones left out), made from plain dicts with ``json.dumps``,
    the cyclic garbage collector paused (:func:`collector_paused`: the
    millions of dicts and lists made here form a tree, no cycles to find)."""
    with collector_paused():
        data = g.delete_empty_keys(_plain(doc))
        return json.dumps(data, cls=g.JsonEncoder, skipkeys=True, allow_nan=False, separators=(",", ":"),
                          default=g.json_serial).encode("utf-8")


@contextmanager
def collector_paused() -> Iterator[None]:
    """Pause Python's cyclic garbage collector inside the block (reference
    counting still frees everything else), then leave it as it was. For
    the work that makes a file's document: its full passes rescan every
    node, accessor and dict made so far each time the objects grow by a
    quarter, about 0.8 s of the 100-tree forest's trees and 0.6 s of its
    JSON, while the cycles there are few (7 objects found after a 12-tree
    forest's trees)."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def glb_head(text: bytes, rest: int) -> list[bytes]:
    """A .glb's header and JSON chunk for the JSON ``text``, followed by
    ``rest`` bytes of chunks (headers included): the text padded with spaces
    so that the next chunk starts 4-byte aligned (the spec; as pygltflib pads)."""
    text += b" " * (-(12 + len(text)) % 4)
    total = 12 + 8 + len(text) + rest
    return [g.MAGIC, struct.pack("<II", 2, total), struct.pack("<I", len(text)), b"JSON", text]


def glb_parts(doc: g.GLTF2, chunks: list[bytes], size: int) -> list[bytes]:
    """A .glb file as a list of parts to write in order (the header, the JSON
    chunk, the BIN chunk from the buffer's own pieces ``chunks``, ``size``
    bytes in all, each view already 4-byte aligned as :class:`Builder` lays
    them): the big binary data is never copied into one block. Sets ``doc``'s
    buffers to the one binary buffer."""
    align = doc.required_alignment()
    if align != 4:  # Builder aligns its views to 4 bytes
        raise ValueError(f"glb_parts: the document needs {align}-byte aligned chunks, Builder writes 4")
    pad = -size % 4
    doc.buffers = [g.Buffer(byteLength=size + pad)] if size + pad else []
    parts = glb_head(document_json(doc), 8 + size + pad if size + pad else 0)
    if size + pad:
        parts += [struct.pack("<I", size + pad), g.BIN.encode("ascii"), *chunks, b"\0" * pad]
    return parts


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


def materials(doc: g.GLTF2, b: Builder, model, leaves: bool) -> Materials:
    """The bark and leaf materials of every species in ``model`` (textures
    embedded: a bark colour texture per species, one shared bark normal map,
    a leaf texture per species)."""
    albedo = meshes.leaf_albedo(model)  # once: the looks and the leaves' colours both read it
    lks, of_tree = meshes.looks(model, albedo)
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
        rgba = meshes.leaf_texture(lk, 256 if lk.leaf_shape == "needle" else 128)
        doc.textures.append(g.Texture(name=lk.leaf_name, sampler=1, source=b.image(lk.leaf_name, png_bytes(rgba))))
        doc.materials.append(g.Material(
            name=lk.leaf_name, doubleSided=True, alphaMode=g.MASK, alphaCutoff=LEAF_ALPHA_CUTOFF,
            pbrMetallicRoughness=g.PbrMetallicRoughness(baseColorTexture=g.TextureInfo(index=len(doc.textures) - 1),
                                                        metallicFactor=0.0, roughnessFactor=0.7),
            extras={ALPHA_MIP_SCALE: [round(v, 4) for v in alpha_scales(rgba, LEAF_ALPHA_CUTOFF)]}))
        leaf_of_look.append(len(doc.materials) - 1)
    return Materials(bark=bark, leaf=np.array(leaf_of_look, np.int64)[of_tree],
                     colors=meshes.leaf_colors(model, albedo=albedo))


def primitive(b: Builder, sm: meshes.SubMesh, material: int, joints: bool, n_joints: int = 0,
               targets: F64 | None = None, weights: int | None = None) -> g.Primitive:
    """A primitive of ``sm``; ``joints``: JOINTS_0/WEIGHTS_0 from ``sm.joint``
    (one joint per vertex, weight 1; ``weights``: a WEIGHTS_0 accessor to use);
    ``targets`` (K, V, 3) morph targets."""
    va = g.ARRAY_BUFFER
    attrs = g.Attributes(POSITION=b.array(sm.position.astype(np.float32), g.VEC3, va, minmax=True),
                         NORMAL=b.array(unit(sm.normal).astype(np.float32), g.VEC3, va),
                         TEXCOORD_0=b.array(sm.uv.astype(np.float32), g.VEC2, va))
    if sm.tangent is not None:
        t = sm.tangent.copy()
        t[:, :3] = unit(t[:, :3])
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


def unit(v: F64) -> F64:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


def channel(anim: g.Animation, t_acc: int, out: int, node: int, path: str) -> None:
    anim.samplers.append(g.AnimationSampler(input=t_acc, output=out, interpolation=g.ANIM_LINEAR))
    anim.channels.append(g.AnimationChannel(sampler=len(anim.samplers) - 1,
                                            target=g.AnimationChannelTarget(node=node, path=path)))


def track_view(b: Builder, tracks: F64) -> tuple[int, NDArray]:
    """One view holding per-joint tracks (J, F, c) float32 contiguous; returns (view, array)."""
    arr = np.ascontiguousarray(tracks.astype(np.float32))
    return b.view(arr.tobytes()), arr


class ThreadBuffers(threading.local):
    """Flat float32 buffers each thread keeps from one tree to the next
    (:func:`flutter_for`'s leaf angles and Gram features: tens of MB a tree,
    which fresh would cost more to map and zero than the kernels that fill
    them); one object serves every thread, each sees its own buffers."""

    def __init__(self) -> None:
        self.buffers: dict[str, NDArray[np.float32]] = {}

    def take(self, name: str, n: int) -> NDArray[np.float32]:
        """The first ``n`` elements of this thread's buffer ``name`` (made
        larger when it is short; what it held is not kept)."""
        buf = self.buffers.get(name)
        if buf is None or buf.size < n:
            buf = self.buffers[name] = np.empty(n, np.float32)
        return buf[:n]


def flutter_for(motion: BakedMotion, leaves: NDArray, k: int, cluster: bool = False,
                buffers: ThreadBuffers | None = None) -> FlutterTargets | None:
    """The flutter morph targets of ``leaves`` (:func:`flutter_targets`; a
    node rig's cluster: :func:`cluster_targets`), or None without leaf
    angles. ``buffers``: where the calling thread makes the leaves' angles
    and features (the same numbers as in fresh arrays)."""
    if k <= 0 or not motion.has_leaf_angles or leaves.size == 0:
        return None
    if cluster:
        return cluster_targets(motion.model, leaves, motion.leaf_angles_of(leaves).astype(np.float64), k)
    if buffers is None:
        return flutter_targets(motion.model, leaves, motion.leaf_angles_of(leaves), k)  # these leaves' angles only
    ang = motion.leaf_angles_of(leaves, out=buffers.take("angles", motion.leaf_angles_room(leaves.size)))
    work = buffers.take("features", feature_room(motion.n_frames, leaves.size))
    return flutter_targets(motion.model, leaves, ang, k, work=work)
