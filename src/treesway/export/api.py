"""One call from a scene to a file: :func:`save` bakes and writes."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

from .write import ExportResult, check_output_path, export

if TYPE_CHECKING:
    from treesway.scene import Scene

    from .gltf import GltfOptions


def save(scene: Scene, path: str | os.PathLike, *, seconds: float = 10.0, fps: float = 30.0,
         warmup_s: float = 5.0, loop: bool = False, loop_fade_s: float = 1.0, gltf_options: GltfOptions | None = None,
         leaf_angles: bool = False, progress: bool = False) -> ExportResult:
    """Bake ``seconds`` of ``scene`` and write it to ``path`` in one call.

    The same as ``treesway export``: :func:`treesway.export.motion.bake`, then
    :func:`treesway.export.write.export`. The output's folder is created and
    proved writable before the bake; the file is written atomically.

    Args:
        scene: a :class:`~treesway.scene.Scene`, stepped in place.
        path: the output; its extension picks the format: ``.glb`` (binary
            glTF 2.0: per tree a skinned bark and leaf mesh and a skeleton, or
            a node per branch with ``GltfOptions(rig="nodes")``; leaf flutter
            as morph targets), ``NAME.vat`` (a folder of vertex animation
            textures), ``.usda``/``.usdc``/``.usdz`` (USD, needs usd-core),
            ``.npz`` or ``.csv`` (per-frame motion tables, see ``docs/export.md``).
        seconds: clip length, s (> 0). Default 10.
        fps: keyframes per second (> 0). Default 30.
        warmup_s: simulated time before the first frame, s (>= 0). Default 5.
        loop: cross-fade the end into the start so the clip loops. Default False.
        loop_fade_s: length of that cross-fade, s. Default 1.
        gltf_options: a :class:`~treesway.export.gltf.GltfOptions` (.glb,
            .vat, USD). Default ``GltfOptions()``: skinned, quantised, 256
            joints for one tree (128 per tree in a forest), leaves with 4
            flutter morph targets, 16-sided trunks.
        leaf_angles: also store every leaf's flutter angles in a .npz table.
            Default False.
        progress: show progress bars. Default False.

    Returns:
        what was written (:class:`~treesway.export.write.ExportResult`: path,
        format, size in bytes, glTF statistics).

    Raises:
        ParameterError: an unknown extension, a place where no file can be
            made, a joint budget below a tree's roots, or a bad clip setting
            (before anything is simulated).
    """
    from .command import check_joint_budget
    from .gltf import GltfOptions
    from .motion import bake

    p, ext = check_output_path(path)
    gopt = (gltf_options or GltfOptions()).for_model(scene.model)
    if ext in (".glb", ".vat", ".usda", ".usdc", ".usdz"):
        if not (ext == ".glb" and gopt.rig == "nodes"):
            check_joint_budget(scene.model, gopt.joints, name="max_joints")
        need_leaves = gopt.leaves and gopt.flutter_targets > 0 and ext != ".vat"
    else:
        need_leaves = ext == ".npz" and leaf_angles
    motion = bake(scene, seconds, fps, warmup_s=warmup_s, loop=loop, loop_fade_s=loop_fade_s, leaves=need_leaves,
                  progress=progress)
    return export(motion, p, gopt, progress=progress)
