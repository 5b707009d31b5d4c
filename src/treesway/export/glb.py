"""Binary glTF 2.0 (.glb) of a baked clip, assembled with pygltflib's document classes
(serialised by :func:`treesway.export.gltf.glb_parts`: compact JSON, the binary
chunk written from its pieces).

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
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import pygltflib as g
from numpy.typing import NDArray

from treesway import geometry
from treesway.validate import ParameterError
from treesway.version import __version__

from . import mesh as meshes
from .gltf import Builder, GltfOptions, GltfStats, materials, primitive
from .motion import BakedMotion
from .nodes import nodes_rig
from .skin import Skeleton
from .skinned import Segment, skin_rig
from .skinned import skeletons as _skeletons

if TYPE_CHECKING:
    from .winds import WindClip

F64 = NDArray[np.float64]


def glb_bytes(motion: BakedMotion, options: GltfOptions | None = None,
              progress: bool = False) -> tuple[bytes, GltfStats]:
    """The .glb file of ``motion`` as bytes, and what it holds."""
    parts, stats = _glb(motion, options, progress)
    return b"".join(parts), stats


def glb_file_parts(motion: BakedMotion, options: GltfOptions | None = None,
                   progress: bool = False) -> tuple[list[bytes], GltfStats]:
    """The .glb file of ``motion`` as the parts to write one after another
    (the same bytes as :func:`glb_bytes`, never joined into one block: a
    forest's file is hundreds of MB), and what it holds."""
    return _glb(motion, options, progress)


def wind_set_glb_bytes(clips: Sequence[WindClip], motions: Sequence[BakedMotion], options: GltfOptions | None = None,
                       progress: bool = False) -> tuple[bytes, GltfStats, list[dict]]:
    """The .glb of a wind set (:mod:`treesway.export.winds`): one skinned rig
    (joints, meshes, flutter morph targets chosen once, over every clip) and
    one animation per clip, named ``clip.name`` (``fresh-breeze@0``), its
    ``extras`` the wind (``wind``, ``wind_speed_m_s``, ``wind_direction_deg``),
    the clip's length and loop, and the tip error and keyframes the clip
    costs. ``motions``: the clips' baked motions (one model, frame rate and
    length). Returns the bytes, the statistics over all clips, and each
    animation's extras (with its ``name``)."""
    from .winds import combined

    if len(clips) != len(motions) or not clips:
        raise ValueError("wind_set_glb_bytes: expected one motion per clip, and at least one clip")
    opt = (options or GltfOptions()).for_model(motions[0].model)
    if opt.rig != "skin":
        raise ParameterError(f"rig: got {opt.rig!r}, expected 'skin' for a wind set (one skeleton for every clip)")
    whole = combined(motions)
    nf = motions[0].n_frames
    anims = []
    for i, clip in enumerate(clips):
        mo = motions[i]
        extras = dict(clip.extras(), duration_s=round(mo.duration_s, 6), loop=mo.loop,
                      loop_fade_s=round(mo.loop_fade_s, 6))
        anims.append((g.Animation(name=clip.name, extras=extras), i * nf, (i + 1) * nf))
    parts, stats, segs = _glb(whole, opt, progress, anims=anims,
                              wind_set=[dict(c.extras(), animation=c.name) for c in clips])
    return b"".join(parts), stats, [dict(sg.anim.extras, name=sg.anim.name) for sg in segs]


def _glb(motion: BakedMotion, options: GltfOptions | None, progress: bool, anims=None, wind_set=None):
    """The file: one animation ``sway`` over the motion, or (``anims``: (animation,
    first frame, end frame) each) one per segment of it, a wind set. BLAS on
    one thread: the same bytes on any machine (:func:`treesway.threads.one_blas_thread`)."""
    from treesway.threads import one_blas_thread

    with one_blas_thread():
        return _glb_doc(motion, options, progress, anims, wind_set)


def _glb_doc(motion: BakedMotion, options: GltfOptions | None, progress: bool, anims, wind_set):
    opt = (options or GltfOptions()).for_model(motion.model)
    m = motion.model
    stats = GltfStats(rig=opt.rig, n_frames=motion.n_frames)
    doc = g.GLTF2(asset=g.Asset(generator=f"treesway {__version__} (pygltflib)", version="2.0"))
    b = Builder(doc)
    settings = dict(motion.settings, fps=motion.fps, duration_s=motion.duration_s, loop=motion.loop,
                    loop_fade_s=motion.loop_fade_s, start_time_s=motion.start_time_s, rig=opt.rig)
    if wind_set is not None:  # the wind is each animation's
        for key in ("wind_speed_m_s", "wind_direction_deg"):
            settings.pop(key, None)
        settings["duration_s"] = (anims[0][2] - anims[0][1] - 1) / motion.fps
        settings["wind_set"] = wind_set
    doc.scenes = [g.Scene(name=m.name, nodes=[])]
    doc.scene = 0
    with_leaves = opt.leaves and m.n_leaf > 0
    mats = materials(doc, b, m, with_leaves)
    anim = g.Animation(name="sway")
    seg_frames = motion.n_frames if anims is None else anims[0][2] - anims[0][1]
    t_acc = b.array((np.arange(seg_frames) / motion.fps).astype(np.float32), g.SCALAR, minmax=True)
    segs = None
    if opt.rig == "nodes":
        nodes_rig(doc, b, anim, motion, opt, stats, t_acc, mats, progress)
    else:
        segs = None if anims is None else [Segment(a, lo, hi) for a, lo, hi in anims]
        extra = skin_rig(doc, b, anim, motion, opt, stats, t_acc, mats, progress, segments=segs)
        settings.update(extra)
    doc.scenes[0].extras = {"treesway": json.loads(json.dumps(settings))}
    if segs is None:
        doc.animations.append(anim)
    else:
        for sg in segs:
            sg.anim.extras = dict(sg.anim.extras, tip_error_rms_cm=round(sg.rms_cm, 4),
                                  tip_error_max_cm=round(100.0 * sg.max_m, 4), keyframes_kept=sg.kept,
                                  keyframes_total=sg.total)
            doc.animations.append(sg.anim)
    stats.n_nodes = len(doc.nodes)
    stats.n_meshes = len(doc.meshes)
    stats.n_leaf_meshes = sum(1 for mesh in doc.meshes if (mesh.name or "").endswith("_leaves"))
    parts = b.glb()
    return (parts, stats) if anims is None else (parts, stats, segs)


def skeletons(motion: BakedMotion, max_joints: int) -> list[Skeleton]:
    """One skeleton per tree (see :func:`treesway.export.skinned.skeletons`)."""
    return _skeletons(motion, max_joints)



def vat_mesh_glb(model, opt: GltfOptions, piece_of: NDArray, address: F64, pivot: F64) -> bytes:
    """The static rest-pose mesh of a VAT set (see :mod:`treesway.export.vat`):
    one mesh with a bark and a leaf primitive per species (material);
    ``piece_of`` (n_branch,) the
    piece of each branch, ``address`` (P, 2) the Labs ``(u, v)`` of each piece's
    texel, ``pivot`` (P, 3) its rest pivot."""
    doc = g.GLTF2(asset=g.Asset(generator=f"treesway {__version__} (pygltflib)", version="2.0"))
    b = Builder(doc)
    with_leaves = opt.leaves and model.n_leaf > 0
    mats = materials(doc, b, model, with_leaves)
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
        prim = primitive(b, sm, mat, False)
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
    return b"".join(b.glb())
