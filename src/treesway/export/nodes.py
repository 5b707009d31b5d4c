"""The node-per-branch layout of a .glb (``rig="nodes"``): node ``i + 1`` is
branch ``i`` with its own tube mesh and rotation keyframes, each leaf cluster
a child node with its own mesh and morph targets."""

from __future__ import annotations

import numpy as np
import pygltflib as g

from treesway import geometry

from . import mesh as meshes
from .gltf import Builder, GltfOptions, GltfStats, Materials, channel, flutter_for, primitive, track_view
from .motion import BakedMotion
from .winddata import wind_data


def nodes_rig(doc, b: Builder, anim, motion: BakedMotion, opt: GltfOptions, stats: GltfStats, t_acc: int,
               mats: Materials, progress: bool) -> None:
    from treesway.progress import bar

    m = motion.model
    nf = motion.n_frames
    root = g.Node(name=m.name, children=[])
    doc.nodes.append(root)
    doc.scenes[0].nodes.append(0)
    bark = geometry.bark_mesh(m, opt.tube_sides)
    for i in range(m.n_branch):
        sm = meshes.branch_tube(m, bark, i)
        doc.meshes.append(g.Mesh(name=f"branch_{i}",
                                 primitives=[primitive(b, sm, int(mats.bark[m.branch_tree[i]]), False)]))
    q = motion.local_quat.astype(np.float32)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    for i in range(m.n_branch):
        node = g.Node(name=f"branch_{i}", mesh=i, translation=[float(v) for v in m.branch_attach[i]],
                      rotation=[float(v) for v in q[0, i]], children=[])
        doc.nodes.append(node)
        par = int(m.branch_parent[i])
        (doc.nodes[par + 1] if par >= 0 else root).children.append(i + 1)
    stats.n_branch_nodes = m.n_branch
    vrot, rq = track_view(b, np.swapaxes(q, 0, 1))
    for i in range(m.n_branch):
        channel(anim, t_acc, b.accessor(vrot, rq[i], g.VEC4, offset=i * nf * 16), i + 1, "rotation")
    root.extras = {"treesway_wind": wind_data(m, np.arange(m.n_branch))}
    if mats.colors is None:
        return
    colors = mats.colors
    order = np.argsort(m.leaf_branch, kind="stable")
    branches, starts = np.unique(m.leaf_branch[order], return_index=True)
    ends = np.append(starts[1:], order.size)
    total = kept = 0.0
    identity = np.arange(m.n_branch)
    for bi, s, e in bar(list(zip(branches, starts, ends)), desc="export: leaf meshes", unit="cluster",
                        enabled=progress):
        leaves = order[s:e]
        ft = flutter_for(motion, leaves, opt.flutter_targets, cluster=True)
        corners = ft.base if ft is not None else geometry.leaf_positions(m, leaves)
        k = leaves.size
        tri = (geometry.LEAF_TRIANGLES[None] + 4 * np.arange(k)[:, None, None]).reshape(-1, 3)
        nrm = np.repeat(m.leaf_rot[leaves][:, :, 1], 4, axis=0)
        sm = meshes.SubMesh(position=corners.reshape(-1, 3), normal=nrm, uv=np.tile(geometry.LEAF_UV, (k, 1)),
                            joint=identity[np.repeat(m.leaf_branch[leaves], 4)], indices=tri,
                            color=np.repeat(colors[leaves], 4, axis=0))
        targets = ft.targets.reshape(opt.flutter_targets, -1, 3) if ft is not None else None
        leaf_mat = int(mats.leaf[m.branch_tree[bi]])
        mesh = g.Mesh(name=f"leaves_{bi}", primitives=[primitive(b, sm, leaf_mat, False, targets=targets)])
        if ft is not None:
            mesh.weights = [float(v) for v in ft.weights[0]]
            total += ft.total
            kept += ft.kept
        doc.meshes.append(mesh)
        node_index = len(doc.nodes)
        doc.nodes.append(g.Node(name=f"leaves_{bi}", mesh=len(doc.meshes) - 1))
        doc.nodes[int(bi) + 1].children.append(node_index)
        if ft is not None:
            channel(anim, t_acc, b.array(ft.weights.astype(np.float32).reshape(-1), g.SCALAR), node_index, "weights")
        stats.n_leaf_nodes += 1
        stats.n_leaves += int(k)
    stats.flutter_targets = opt.flutter_targets if motion.has_leaf_angles else 0
    if total > 0:
        stats.flutter_variance_captured = kept / total
        stats.flutter_rms_error_m = float(np.sqrt(max(total - kept, 0.0) / (nf * m.n_leaf * 4)))
