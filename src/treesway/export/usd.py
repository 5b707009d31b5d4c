"""USD with UsdSkel (``-o NAME.usda | .usdc | .usdz``), written with
``usd-core`` (``pip install treesway[usd]``), imported only here.

Stage: Y up, metres, ``timeCodesPerSecond`` = the clip's fps, time code ``k``
= frame ``k``. Per tree, under ``/<name>``:

- ``Tree_<k>`` (``SkelRoot``) holding ``Skeleton`` (the kept joints of the
  joint budget, :mod:`treesway.export.skin`, with their bind and rest
  transforms), ``Anim`` (``SkelAnimation``: per frame the joints' local
  rotations and translations; its ``blendShapeWeights`` drive the leaf flutter)
  and two meshes bound to the skeleton (``UsdSkel.BindingAPI``, one joint per
  vertex, weight 1): ``Bark`` and ``Leaves`` (``primvars:displayColor`` per
  vertex, ``primvars:st``), the leaves with the flutter as blend shapes
  (``Flutter_<i>``; the same targets as the glTF morph targets);
- colour as ``primvars:displayColor`` (bark constant, leaves per vertex);
  no ``UsdShade`` materials: the ``usd-core`` wheels ship no shader
  definitions, so a ``UsdPreviewSurface`` fails ``UsdUtils.ComplianceChecker``
  there (textures are left to the glTF and VAT files).
"""

from __future__ import annotations

import errno
import os
import re
import shutil
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from treesway import geometry

from . import mesh as meshes
from .skin import select_joints, tree_ranges


@dataclass
class UsdStats:
    """What was written."""

    n_trees: int = 0
    n_joints: list[int] = field(default_factory=list)
    n_frames: int = 0
    n_leaves: int = 0
    flutter_targets: int = 0
    tip_error_rms_cm: float = 0.0
    tip_error_max_cm: float = 0.0


def _matrix(frame, base):
    """Gf.Matrix4d (row vectors, translation in the last row) of a frame and origin."""
    from pxr import Gf

    m = np.eye(4)
    m[:3, :3] = np.asarray(frame).T
    m[3, :3] = base
    return Gf.Matrix4d(*m.reshape(-1).tolist())


_OS_REASONS = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EACCES, errno.EIO)


def _failure(texts: list[str]) -> OSError:
    """An OSError (no file name: the caller names the output) for USD's error
    messages ``texts``: the system's reason where one is in them (a full disk:
    ``No space left on device``), else USD's first message."""
    text = "\n".join(texts)
    for code in _OS_REASONS:
        if os.strerror(code) in text:
            return OSError(code, os.strerror(code))
    found = re.search(r"Error in '[^']*'[^:]*: '([^']*)'", text)
    first = found.group(1) if found else next((t.strip() for t in texts if t.strip()), "unknown error")
    return OSError(errno.EIO, f"USD could not write it: {first}")


def write_usd(motion, path: Path, options=None) -> UsdStats:
    """Write ``motion`` as USD to ``path`` (.usda, .usdc or .usdz, by its
    suffix; a temporary name from :func:`treesway.fileio.atomic_path` keeps
    the real suffix last). A write that fails (a full disk) is an OSError
    with the reason and no file name, and USD's own error messages are not
    printed."""
    from pxr import Tf

    mark = Tf.Error.Mark()
    mark.SetMark()  # USD's errors are collected here, not printed
    try:
        return _write_usd(motion, Path(path), options)
    except (Tf.ErrorException, OSError) as e:
        if isinstance(e, OSError) and e.errno is not None:
            raise OSError(e.errno, e.strerror or str(e)) from None
        raise _failure([str(e), *(err.commentary for err in mark.GetErrors())]) from None
    finally:
        mark.Clear()


def _check_package(package: Path, layer: Path) -> None:
    """USD can report success for a .usdz it could not write (an empty file
    on a full disk): check that the package holds the whole layer."""
    try:
        with zipfile.ZipFile(package) as z:
            info = z.getinfo(layer.name)
            whole = info.file_size == layer.stat().st_size and z.testzip() is None
    except (OSError, KeyError, zipfile.BadZipFile):
        whole = False
    if not whole:
        free = shutil.disk_usage(package.parent).free
        if free < layer.stat().st_size:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        raise OSError(errno.EIO, "USD wrote an incomplete .usdz package")


def _write_usd(motion, path: Path, options=None) -> UsdStats:
    from pxr import Sdf, Tf, Usd, UsdGeom, UsdSkel, UsdUtils, Vt

    from .gltf import GltfOptions, flutter_for

    opt = (options or GltfOptions()).for_model(motion.model)
    m = motion.model
    nf = motion.n_frames
    path = Path(path)
    package = path.suffix.lower() == ".usdz"
    work = Path(tempfile.mkdtemp(prefix=".treesway-usd-", dir=path.parent)) if package else None
    try:
        layer_path = (work / "tree.usdc") if work is not None else path
        stage = Usd.Stage.CreateNew(str(layer_path))
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        stage.SetTimeCodesPerSecond(motion.fps)
        stage.SetFramesPerSecond(motion.fps)
        stage.SetStartTimeCode(0)
        stage.SetEndTimeCode(nf - 1)
        name = _identifier(m.name)
        root = UsdGeom.Xform.Define(stage, f"/{name}")
        stage.SetDefaultPrim(root.GetPrim())
        root.GetPrim().SetMetadata("kind", "component")
        bark = geometry.bark_mesh(m, opt.tube_sides)
        colors = meshes.leaf_albedo(m) if m.n_leaf else None  # displayColor: the albedo itself (no texture)
        lks, look_of = meshes.looks(m, colors)
        stats = UsdStats(n_frames=nf)
        rot, pos, _ = motion.world()
        total_e2 = 0.0
        tip_max = 0.0
        for k, br in enumerate(tree_ranges(m)):
            sk = select_joints(motion, br, opt.joints)
            stats.n_joints.append(sk.n_joints)
            total_e2 += sk.error.rms_m ** 2 * sk.branches.size
            tip_max = max(tip_max, sk.error.max_m)
            base = f"/{name}/Tree_{k}"
            UsdSkel.Root.Define(stage, base)
            skel = UsdSkel.Skeleton.Define(stage, f"{base}/Skeleton")
            tokens = _joint_paths(sk)
            skel.CreateJointsAttr(Vt.TokenArray(tokens))
            fr = m.branch_frame[sk.joints]
            bind = [_matrix(fr[j], m.branch_base[sk.joints[j]]) for j in range(sk.n_joints)]
            skel.CreateBindTransformsAttr(Vt.Matrix4dArray(bind))
            t, q = sk.local_tracks(motion)
            rest = []
            for j in range(sk.n_joints):
                rq = np.array(q[0, j])
                rest.append(_local_matrix(rq, t[0, j]))
            skel.CreateRestTransformsAttr(Vt.Matrix4dArray(rest))
            anim = UsdSkel.Animation.Define(stage, f"{base}/Anim")
            anim.CreateJointsAttr(Vt.TokenArray(tokens))
            ta = anim.CreateTranslationsAttr()
            ra = anim.CreateRotationsAttr()
            anim.CreateScalesAttr().Set(Vt.Vec3hArray([(1.0, 1.0, 1.0)] * sk.n_joints))
            for f in range(nf):
                ta.Set(Vt.Vec3fArray.FromNumpy(t[f].astype(np.float32)), Usd.TimeCode(f))
                qq = q[f] / np.linalg.norm(q[f], axis=-1, keepdims=True)
                ra.Set(Vt.QuatfArray.FromNumpy(qq.astype(np.float32)), Usd.TimeCode(f))  # GfQuatf: (i, j, k, real)
            binding = UsdSkel.BindingAPI.Apply(skel.GetPrim())
            binding.CreateAnimationSourceRel().SetTargets([anim.GetPath()])
            sm = meshes.skinned_bark(m, bark, sk.branches, sk.owner)
            _mesh(stage, f"{base}/Bark", sm, skel, False, bark_albedo=lks[look_of[k]].bark)
            lv = np.flatnonzero(np.isin(m.leaf_branch, sk.branches)) if opt.leaves else np.zeros(0, np.int64)
            if lv.size:
                ft = flutter_for(motion, lv, opt.flutter_targets)
                lm = meshes.skinned_leaves(m, lv, sk.owner, ft.base if ft is not None else None, colors)
                leaves = _mesh(stage, f"{base}/Leaves", lm, skel, True)
                if ft is not None:
                    offsets = meshes.to_bind(m, lv, ft.targets).reshape(opt.flutter_targets, -1, 3)
                    names = [f"Flutter_{i}" for i in range(opt.flutter_targets)]
                    targets = []
                    for i, nm in enumerate(names):
                        bs = UsdSkel.BlendShape.Define(stage, leaves.GetPath().AppendChild(nm))
                        bs.CreateOffsetsAttr(Vt.Vec3fArray.FromNumpy(offsets[i].astype(np.float32)))
                        targets.append(bs.GetPath())
                    lb = UsdSkel.BindingAPI(leaves.GetPrim())
                    lb.CreateBlendShapesAttr(Vt.TokenArray(names))
                    lb.CreateBlendShapeTargetsRel().SetTargets(targets)
                    anim.CreateBlendShapesAttr(Vt.TokenArray(names))
                    wa = anim.CreateBlendShapeWeightsAttr()
                    for f in range(nf):
                        wa.Set(Vt.FloatArray.FromNumpy(ft.weights[f].astype(np.float32)), Usd.TimeCode(f))
                    stats.flutter_targets = opt.flutter_targets
                stats.n_leaves += int(lv.size)
            stats.n_trees += 1
        stats.tip_error_rms_cm = float(100 * np.sqrt(total_e2 / m.n_branch))
        stats.tip_error_max_cm = float(100 * tip_max)
        root.GetPrim().SetCustomDataByKey("treesway", {
            "max_joints": opt.joints, "tip_error_rms_cm": round(stats.tip_error_rms_cm, 4),
            "tip_error_max_cm": round(stats.tip_error_max_cm, 4), "fps": float(motion.fps)})
        stage.GetRootLayer().Save()
        del stage
        if package:
            assert work is not None
            staged = work / "tree.usdz"
            if not UsdUtils.CreateNewUsdzPackage(Sdf.AssetPath(str(layer_path)), str(staged)):
                raise Tf.ErrorException("cannot make the .usdz package")
            _check_package(staged, layer_path)
            os.replace(staged, path)
        return stats
    finally:
        if work is not None:
            shutil.rmtree(work, ignore_errors=True)


def _identifier(name: str) -> str:
    out = "".join(c if c.isalnum() or c == "_" else "_" for c in name) or "tree"
    return out if not out[0].isdigit() else "_" + out


def _joint_paths(sk) -> list[str]:
    """UsdSkel joint tokens: the path of kept joints from the root, ``b<i>/b<j>/...``."""
    out: list[str] = []
    for j, b in enumerate(sk.joints):
        p = sk.joint_parent[j]
        out.append(f"b{int(b)}" if p < 0 else f"{out[p]}/b{int(b)}")
    return out


def _local_matrix(q, t):
    from pxr import Gf

    rotm = Gf.Matrix4d().SetRotate(Gf.Quatd(float(q[3]), Gf.Vec3d(float(q[0]), float(q[1]), float(q[2]))))
    rotm.SetTranslateOnly(Gf.Vec3d(*[float(v) for v in t]))
    return rotm


def _mesh(stage, where: str, sm, skel, leaf: bool, bark_albedo=geometry.BARK_ALBEDO):
    from pxr import Gf, Sdf, UsdGeom, UsdSkel, Vt

    mesh = UsdGeom.Mesh.Define(stage, where)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(sm.position.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(sm.indices)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(sm.indices.reshape(-1).astype(np.int32)))
    mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(sm.normal.astype(np.float32)))
    mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    # USD's default winding is right-handed (counter-clockwise), like glTF
    mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
    if leaf:
        mesh.CreateDoubleSidedAttr(True)
    pv = UsdGeom.PrimvarsAPI(mesh)
    st = sm.uv.astype(np.float32).copy()
    st[:, 1] = 1.0 - st[:, 1]  # USD's st has v up
    pv.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex).Set(
        Vt.Vec2fArray.FromNumpy(st))
    if sm.color is not None:
        mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.vertex).Set(Vt.Vec3fArray.FromNumpy(sm.color.astype(np.float32)))
    else:
        mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set(
            Vt.Vec3fArray([Gf.Vec3f(*(float(c) for c in bark_albedo))]))
    lo = sm.position.min(axis=0)
    hi = sm.position.max(axis=0)
    mesh.CreateExtentAttr(Vt.Vec3fArray([tuple(map(float, lo)), tuple(map(float, hi))]))
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    binding.CreateJointIndicesPrimvar(False, 1).Set(Vt.IntArray.FromNumpy(sm.joint.astype(np.int32)))
    binding.CreateJointWeightsPrimvar(False, 1).Set(Vt.FloatArray.FromNumpy(np.ones(sm.n_vertex, np.float32)))
    return mesh
