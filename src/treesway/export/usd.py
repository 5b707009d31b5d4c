"""USD with UsdSkel (``-o NAME.usda | .usdc | .usdz``), written with
``usd-core`` (``pip install treesway[usd]``), imported only here.

Stage: Y up, metres, ``timeCodesPerSecond`` = the clip's fps, time code ``k``
= frame ``k``. Under the default prim ``/<name>`` (kind ``assembly``):

- ``Individuals`` (a ``class``: not drawn by itself; kind ``group``) holds one
  ``Individual_<g>`` (``SkelRoot``, kind ``component``, ``assetInfo`` name
  ``<name>_Individual_<g>``: the component asset) per distinct tree (copies of one tree share
  a ``tree_key``, :func:`treesway.export.skin.shared_groups`), in the tree's
  own frame: ``Skeleton`` (the kept joints of the joint budget, the same for
  every copy, :func:`treesway.export.skin.select_shared`, with bind and rest
  transforms; a merged branch bound at its mean pose relative to its joint,
  as the skinned glTF's), ``Bark`` and ``Leaves`` bound to it (``UsdSkel.BindingAPI``,
  one joint per vertex, weight 1; ``primvars:st``, ``primvars:displayColor``),
  the leaves with the flutter as blend shapes ``Flutter_<i>``, and ``Looks``:
  a ``UsdShade.Material`` per bark and leaf look (``UsdPreviewSurface`` fed
  by ``UsdUVTexture`` readers of the PNG textures the glTF embeds; leaves a
  cutout at opacity 0.5);
- ``Tree_<k>`` per tree (kind ``component``): a ``SkelRoot`` that references
  its individual (the mesh data is stored once per individual), placed by its
  transform, with its own ``skel:animationSource``; ``instanceable`` where the
  individual has copies (a tree of its own gains nothing from an instance,
  and Blender's importer plays no animation inside one);
- ``Animations/Tree_<k>`` (``SkelAnimation``): per frame the joints' local
  rotations and translations (the roots' in the tree's own frame); its
  ``blendShapeWeights`` drive the flutter (copies show their individual's
  flutter, as in the glTF file).

Textures: for ``.usda``/``.usdc`` in the folder :func:`texture_folder`
beside the layer (one :class:`treesway.fileio.FileSet`, installed before the
layer), for ``.usdz`` inside the package under ``textures/``.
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
from .skin import select_shared, shared_groups, tree_ranges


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
    n_individuals: int = 0
    textures: list[str] = field(default_factory=list)
    n_instanced: int = 0
    """Trees written as instances (the copies of an individual that has copies)."""


PACKAGE_TIME = 946684800  # 2000-01-01 00:00 UTC: the time of every entry of a .usdz (zip keeps one a file)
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


def write_usd(motion, path: Path, options=None, final: Path | None = None, path_name: str = "-o",
              textures_at: str | None = None) -> UsdStats:
    """Write ``motion`` as USD to ``path`` (.usda, .usdc or .usdz, by its
    suffix; a temporary name from :func:`treesway.fileio.atomic_path` keeps
    the real suffix last). ``final``: the name ``path`` will be renamed to
    (default ``path``): a .usda/.usdc layer's textures go into
    :func:`texture_folder` of it, installed as one set before this returns.
    ``textures_at``: a folder, relative to the layer, that already holds the
    textures (:func:`texture_files`): the layer points there and writes none
    (a tree's layer of a sharded stage, :mod:`treesway.export.shards`).
    A write that fails (a full disk) is an OSError with the reason and no file
    name, and USD's own error messages are not printed."""
    from pxr import Tf

    from treesway.threads import one_blas_thread

    mark = Tf.Error.Mark()
    mark.SetMark()  # USD's errors are collected here, not printed
    try:
        with one_blas_thread():  # the flutter's products: the same values on any machine
            return _write_usd(motion, Path(path), options, final, path_name, textures_at)
    except (Tf.ErrorException, OSError) as e:
        if isinstance(e, OSError) and e.errno is not None:
            raise OSError(e.errno, e.strerror or str(e)) from None
        raise _failure([str(e), *(err.commentary for err in mark.GetErrors())]) from None
    finally:
        mark.Clear()


def _check_package(package: Path, layer: Path, members: tuple[str, ...] | list[str] = ()) -> None:
    """USD can report success for a .usdz it could not write (an empty file
    on a full disk): check that the package holds the whole layer and the
    files ``members`` (paths relative to the layer) whole."""
    try:
        with zipfile.ZipFile(package) as z:
            info = z.getinfo(layer.name)
            whole = info.file_size == layer.stat().st_size and z.testzip() is None
            for f in members:
                whole = whole and z.getinfo(f).file_size == (layer.parent / f).stat().st_size
    except (OSError, KeyError, zipfile.BadZipFile):
        whole = False
    if not whole:
        free = shutil.disk_usage(package.parent).free
        if free < layer.stat().st_size:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        raise OSError(errno.EIO, "USD wrote an incomplete .usdz package")


TEXTURES_MARKER = ".treesway-usd-textures"
"""The marker file of a layer's texture folder (:class:`treesway.fileio.FileSet`)."""
TEXTURE_NAMES = r"[A-Za-z0-9_]+\.png"
"""The file names a texture folder's set owns."""


def texture_folder(path: Path) -> Path:
    """The folder beside a ``.usda``/``.usdc`` layer that holds its textures:
    ``tree.usda`` -> ``tree_usda_textures/`` (one per layer file, so a
    ``.usda`` and a ``.usdc`` of one name never share one)."""
    path = Path(path)
    return path.parent / (path.name.replace(".", "_") + "_textures")


def check_texture_folder(path: Path, name: str = "-o") -> None:
    """The texture folder of the layer ``path`` must be absent, empty or one
    treesway wrote (it has the marker file); otherwise ParameterError."""
    from treesway.fileio import check_side_folder

    check_side_folder(texture_folder(path), path, "textures", TEXTURES_MARKER, TEXTURE_NAMES, name)


@dataclass
class _Look:
    """The materials of one species: texture file names (bark colour, the shared
    bark normal map, the leaf texture or None)."""

    bark: str
    leaf: str | None
    bark_color: str
    leaf_color: str | None


def _textures(m, lks, look_of, leaves: bool) -> tuple[dict[str, bytes], list[_Look]]:
    """The PNG files of every look (as the glTF embeds them: a bark colour
    texture per species, one bark normal map, a leaf texture per species with
    leaves) and the material names."""
    files: dict[str, bytes] = {}
    out = []
    has_leaves = np.diff(np.asarray(m.tree_leaf_start)) > 0 if hasattr(m, "tree_leaf_start") else np.array([True])
    for i, lk in enumerate(lks):
        colour, normal = meshes.bark_pngs(albedo=lk.bark)
        files.setdefault("bark_normal.png", normal)
        bark = _identifier(lk.bark_name)
        files[f"{bark}_color.png"] = colour
        leaf = None
        if leaves and m.n_leaf and has_leaves[look_of == i].any():
            leaf = _identifier(lk.leaf_name)
            files[f"{leaf}.png"] = meshes.leaf_png(lk, 256 if lk.leaf_shape == "needle" else 128)
        out.append(_Look(bark=bark, leaf=leaf, bark_color=f"{bark}_color.png",
                         leaf_color=f"{leaf}.png" if leaf else None))
    return files, out


def _materials(stage, where: str, looks: list[_Look], tex: str) -> dict[str, object]:
    """A ``UsdShade.Material`` per bark and leaf look under ``where``
    (UsdPreviewSurface, textures ``tex/<file>``); returns them by name."""
    from pxr import Sdf, UsdGeom, UsdShade

    UsdGeom.Scope.Define(stage, where)
    out: dict[str, object] = {}

    def surface(mat_path: str, roughness: float):
        mat = UsdShade.Material.Define(stage, mat_path)
        pbr = UsdShade.Shader.Define(stage, f"{mat_path}/Surface")
        pbr.CreateIdAttr("UsdPreviewSurface")
        pbr.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(roughness)
        pbr.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(0.0)
        mat.CreateSurfaceOutput().ConnectToSource(pbr.ConnectableAPI(), "surface")
        st = UsdShade.Shader.Define(stage, f"{mat_path}/St")
        st.CreateIdAttr("UsdPrimvarReader_float2")
        st.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
        st.CreateOutput("result", Sdf.ValueTypeNames.Float2)
        return mat, pbr, st

    def texture(mat_path: str, nm: str, file: str, st, wrap: str, colour_space: str):
        t = UsdShade.Shader.Define(stage, f"{mat_path}/{nm}")
        t.CreateIdAttr("UsdUVTexture")
        where = f"{tex}/{file}" if tex.startswith("../") else f"./{tex}/{file}"
        t.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath(where))
        t.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(st.ConnectableAPI(), "result")
        t.CreateInput("wrapS", Sdf.ValueTypeNames.Token).Set(wrap)
        t.CreateInput("wrapT", Sdf.ValueTypeNames.Token).Set(wrap)
        t.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set(colour_space)
        return t

    for lk in looks:
        if lk.bark in out:
            continue
        path = f"{where}/{lk.bark}"
        mat, pbr, st = surface(path, 0.9)
        col = texture(path, "Color", lk.bark_color, st, "repeat", "sRGB")
        col.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
        pbr.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(col.ConnectableAPI(), "rgb")
        nrm = texture(path, "Normal", "bark_normal.png", st, "repeat", "raw")
        # an 8-bit tangent-space normal map: [0, 1] to [-1, 1] (the UsdPreviewSurface specification)
        nrm.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set((2.0, 2.0, 2.0, 1.0))
        nrm.CreateInput("bias", Sdf.ValueTypeNames.Float4).Set((-1.0, -1.0, -1.0, 0.0))
        nrm.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
        pbr.CreateInput("normal", Sdf.ValueTypeNames.Normal3f).ConnectToSource(nrm.ConnectableAPI(), "rgb")
        out[lk.bark] = mat
        if lk.leaf is not None and lk.leaf_color is not None:
            path = f"{where}/{lk.leaf}"
            mat, pbr, st = surface(path, 0.7)
            col = texture(path, "Color", lk.leaf_color, st, "clamp", "sRGB")
            col.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
            col.CreateOutput("a", Sdf.ValueTypeNames.Float)
            pbr.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(col.ConnectableAPI(), "rgb")
            # a cutout: the texture's alpha masks the leaf at 0.5, as the glTF's alphaMode MASK, alphaCutoff 0.5
            pbr.CreateInput("opacity", Sdf.ValueTypeNames.Float).ConnectToSource(col.ConnectableAPI(), "a")
            pbr.CreateInput("opacityThreshold", Sdf.ValueTypeNames.Float).Set(0.5)
            out[lk.leaf] = mat
    return out


def _model(prim, kind: str, asset: str | None = None):
    """Give ``prim`` the model kind ``kind`` (and an ``assetInfo`` name); returns it."""
    from pxr import Usd

    api = Usd.ModelAPI(prim)
    api.SetKind(kind)
    if asset is not None:
        api.SetAssetName(asset)
    return prim


def _bind(prim, material) -> None:
    from pxr import UsdShade

    UsdShade.MaterialBindingAPI.Apply(prim).Bind(material)


def _row_matrix(m4):
    """Gf.Matrix4d of a (4, 4) column-vector transform (USD: row vectors)."""
    from pxr import Gf

    return Gf.Matrix4d(*np.asarray(m4, np.float64).T.reshape(-1).tolist())


def write_payload_stage(path: Path, name: str, fps: float, n: int, layers: list[str], custom: dict) -> None:
    """A stage of one prim per tree layer (``/<name>/Tree_<k>``, an Xform
    holding ``layers[k]``, a path relative to the stage, as a payload), Y up,
    metres, time codes ``0..n`` at ``fps``; ``custom`` as the root prim's
    ``customData.treesway`` (a sharded stage, :mod:`treesway.export.shards`)."""
    from pxr import Sdf, Usd, UsdGeom

    stage = Usd.Stage.CreateNew(str(path), Usd.Stage.LoadNone)  # the layers are installed after it
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetTimeCodesPerSecond(fps)
    stage.SetFramesPerSecond(fps)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(n)
    ident = _identifier(name)
    root = UsdGeom.Xform.Define(stage, f"/{ident}")
    stage.SetDefaultPrim(root.GetPrim())
    root.GetPrim().SetMetadata("kind", "assembly")
    for k, layer in enumerate(layers):
        prim = UsdGeom.Xform.Define(stage, f"/{ident}/Tree_{k}").GetPrim()
        prim.GetPayloads().AddPayload(Sdf.Payload(layer))
    root.GetPrim().SetCustomDataByKey("treesway", custom)
    stage.GetRootLayer().Save()


def texture_files(model, leaves: bool, scales: dict | None = None) -> dict[str, bytes]:
    """The PNG files a layer of ``model`` refers to, by name (``scales``:
    each look's brightest leaf albedo, :func:`treesway.export.mesh.leaf_scales`,
    for a forest not held whole)."""
    colors = meshes.leaf_albedo(model) if scales is None and model.n_leaf else None
    lks, look_of = meshes.looks(model, colors, scales=scales)
    return _textures(model, lks, look_of, leaves)[0]


def _write_usd(motion, path: Path, options=None, final: Path | None = None, path_name: str = "-o",
               textures_at: str | None = None) -> UsdStats:
    from pxr import Kind, Sdf, Tf, Usd, UsdGeom, UsdSkel, UsdUtils, Vt

    from treesway.fileio import FileSet

    from .gltf import GltfOptions, flutter_for
    opt = (options or GltfOptions()).for_model(motion.model)
    m = motion.model
    nf = motion.n_frames
    path = Path(path)
    package = path.suffix.lower() == ".usdz"
    work = Path(tempfile.mkdtemp(prefix=".treesway-usd-", dir=path.parent)) if package else None
    fs: FileSet | None = None
    try:
        layer_path = (work / "tree.usdc") if work is not None else path
        colors = meshes.leaf_albedo(m) if m.n_leaf else None  # displayColor: the albedo itself
        lks, look_of = meshes.looks(m, colors)
        files, looks = _textures(m, lks, look_of, opt.leaves)
        if textures_at is not None:
            if work is not None:
                raise ValueError("write_usd: textures_at is for a .usda/.usdc layer, not a .usdz package")
            tex = textures_at
        elif work is not None:
            tex = "textures"
            (work / tex).mkdir()
            for fname, blob in files.items():
                (work / tex / fname).write_bytes(blob)
        else:
            target = texture_folder(final if final is not None else path)
            tex = target.name
            fs = FileSet(target, TEXTURES_MARKER, TEXTURE_NAMES, kind="treesway-usd-textures", name=path_name)
            for fname, blob in files.items():
                fs.write_bytes(fname, blob)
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
        _model(root.GetPrim(), Kind.Tokens.assembly, name)
        bark = geometry.bark_mesh(m, opt.tube_sides)
        stats = UsdStats(n_frames=nf)
        ranges = tree_ranges(m)
        starts = np.asarray(getattr(m, "tree_branch_start", [0, m.n_branch]), np.int64)
        _model(stage.CreateClassPrim(f"/{name}/Individuals"), Kind.Tokens.group)
        UsdGeom.Scope.Define(stage, f"/{name}/Animations")
        total_e2 = 0.0
        tip_max = 0.0
        groups = shared_groups(m)
        for g, group in enumerate(groups):
            # merged branches bound at their mean pose relative to their joint, as the skinned glTF's
            # (Skeleton.rebind: the wind's steady bend taken out of their error)
            sks = select_shared(motion, [ranges[k] for k in group], opt.joints, rebind=True)
            lead, sk0 = group[0], sks[0]
            proto = f"/{name}/Individuals/Individual_{g}"
            _model(UsdSkel.Root.Define(stage, proto).GetPrim(), Kind.Tokens.component, f"{name}_Individual_{g}")
            mats = _materials(stage, f"{proto}/Looks", looks, tex)
            placement0 = _placement(m, lead)
            inv0 = np.linalg.inv(placement0)
            skel = UsdSkel.Skeleton.Define(stage, f"{proto}/Skeleton")
            tokens = _joint_paths(sk0, int(starts[lead]))
            skel.CreateJointsAttr(Vt.TokenArray(tokens))
            world_bind = np.zeros((sk0.n_joints, 4, 4))
            world_bind[:, :3, :3] = m.branch_frame[sk0.joints]
            world_bind[:, :3, 3] = m.branch_base[sk0.joints]
            world_bind[:, 3, 3] = 1.0
            skel.CreateBindTransformsAttr(Vt.Matrix4dArray([_row_matrix(inv0 @ w) for w in world_bind]))
            t0, q0 = _tree_tracks(sk0, motion, inv0)
            skel.CreateRestTransformsAttr(Vt.Matrix4dArray(
                [_local_matrix(q0[0, j], t0[0, j]) for j in range(sk0.n_joints)]))
            bind = (int(sk0.branches[0]), *sk0.bind_pose(m)) if sk0.rebind is not None else None
            sm = _in_frame(meshes.skinned_bark(m, bark, sk0.branches, sk0.owner, bind), inv0)
            bark_mesh = _mesh(stage, f"{proto}/Bark", sm, skel, False, bark_albedo=lks[look_of[lead]].bark)
            _bind(bark_mesh.GetPrim(), mats[looks[look_of[lead]].bark])
            lv = np.flatnonzero(np.isin(m.leaf_branch, sk0.branches)) if opt.leaves else np.zeros(0, np.int64)
            ft = None
            names: list[str] = []
            if lv.size:
                ft = flutter_for(motion, lv, opt.flutter_targets)
                lm = _in_frame(meshes.skinned_leaves(m, lv, sk0.owner, ft.base if ft is not None else None, colors,
                                                     bind), inv0)
                leaves = _mesh(stage, f"{proto}/Leaves", lm, skel, True)
                leaf_look = looks[look_of[lead]].leaf
                if leaf_look is not None:
                    _bind(leaves.GetPrim(), mats[leaf_look])
                if ft is not None:
                    offsets = (meshes.to_bind(m, lv, ft.targets, bind).reshape(opt.flutter_targets, -1, 3)
                               @ inv0[:3, :3].T)
                    names = [f"Flutter_{i}" for i in range(opt.flutter_targets)]
                    targets = []
                    for i, nm in enumerate(names):
                        bs = UsdSkel.BlendShape.Define(stage, leaves.GetPath().AppendChild(nm))
                        bs.CreateOffsetsAttr(Vt.Vec3fArray.FromNumpy(offsets[i].astype(np.float32)))
                        targets.append(bs.GetPath())
                    lb = UsdSkel.BindingAPI(leaves.GetPrim())
                    lb.CreateBlendShapesAttr(Vt.TokenArray(names))
                    lb.CreateBlendShapeTargetsRel().SetTargets(targets)
                    stats.flutter_targets = opt.flutter_targets
            for k, sk in zip(group, sks):
                stats.n_joints.append(sk.n_joints)
                total_e2 += sk.error.rms_m ** 2 * sk.branches.size
                tip_max = max(tip_max, sk.error.max_m)
                placement = _placement(m, k)
                inst = UsdSkel.Root.Define(stage, f"/{name}/Tree_{k}")
                prim = inst.GetPrim()
                prim.GetReferences().AddInternalReference(Sdf.Path(proto))
                _model(prim, Kind.Tokens.component)  # as its individual's (the reference brings it too)
                # instanced where copies share the prototype; a tree of its own is a plain reference (no
                # gain from an instance, and an importer that cannot animate inside instances, Blender's,
                # then plays its animation)
                prim.SetInstanceable(len(group) > 1)
                stats.n_instanced += len(group) > 1
                if not np.allclose(placement, np.eye(4)):
                    inst.AddTransformOp().Set(_row_matrix(placement))
                anim = UsdSkel.Animation.Define(stage, f"/{name}/Animations/Tree_{k}")
                anim.CreateJointsAttr(Vt.TokenArray(tokens))
                t, q = _tree_tracks(sk, motion, np.linalg.inv(placement))
                ta = anim.CreateTranslationsAttr()
                ra = anim.CreateRotationsAttr()
                anim.CreateScalesAttr().Set(Vt.Vec3hArray([(1.0, 1.0, 1.0)] * sk.n_joints))
                for f in range(nf):
                    ta.Set(Vt.Vec3fArray.FromNumpy(t[f].astype(np.float32)), Usd.TimeCode(f))
                    ra.Set(Vt.QuatfArray.FromNumpy(q[f].astype(np.float32)), Usd.TimeCode(f))  # (i, j, k, real)
                if ft is not None:
                    # copies show the first tree's leaves and flutter, as in the glTF file
                    anim.CreateBlendShapesAttr(Vt.TokenArray(names))
                    wa = anim.CreateBlendShapeWeightsAttr()
                    for f in range(nf):
                        wa.Set(Vt.FloatArray.FromNumpy(ft.weights[f].astype(np.float32)), Usd.TimeCode(f))
                UsdSkel.BindingAPI.Apply(prim).CreateAnimationSourceRel().SetTargets([anim.GetPath()])
                stats.n_leaves += int(lv.size)
                stats.n_trees += 1
        stats.tip_error_rms_cm = float(100 * np.sqrt(total_e2 / m.n_branch))
        stats.tip_error_max_cm = float(100 * tip_max)
        stats.n_individuals = len(groups)
        root.GetPrim().SetCustomDataByKey("treesway", {
            "max_joints": opt.joints, "tip_error_rms_cm": round(stats.tip_error_rms_cm, 4),
            "tip_error_max_cm": round(stats.tip_error_max_cm, 4), "fps": float(motion.fps),
            "n_trees": stats.n_trees, "n_individuals": stats.n_individuals})
        stage.GetRootLayer().Save()
        del stage
        if package:
            assert work is not None
            staged = work / "tree.usdz"
            for entry in work.rglob("*"):  # the package's entries carry the files' times: one fixed time, same bytes
                os.utime(entry, (PACKAGE_TIME, PACKAGE_TIME))
            if not UsdUtils.CreateNewUsdzPackage(Sdf.AssetPath(str(layer_path)), str(staged)):
                raise Tf.ErrorException("cannot make the .usdz package")
            _check_package(staged, layer_path, [f"{tex}/{f}" for f in files])
            os.replace(staged, path)
        else:
            if fs is not None:
                fs.commit()  # the textures first: the layer is renamed into place after them
                fs = None
            stats.textures = sorted(files)
        return stats
    finally:
        if fs is not None:
            fs.discard()
        if work is not None:
            shutil.rmtree(work, ignore_errors=True)


def _placement(m, k: int):
    """(4, 4) world from tree ``k``'s own frame (identity for a model without trees)."""
    return m.tree_placement(k) if hasattr(m, "tree_placement") and hasattr(m, "tree_yaw") else np.eye(4)


def _in_frame(sm, inv):
    """``sm`` (world rest pose) in a tree's own frame (``inv``: tree from world)."""
    r, p = inv[:3, :3], inv[:3, 3]
    return meshes.SubMesh(position=sm.position @ r.T + p, normal=sm.normal @ r.T, uv=sm.uv, joint=sm.joint,
                          indices=sm.indices, color=sm.color)


def _tree_tracks(sk, motion, inv):
    """The joints' local tracks (:meth:`~treesway.export.skin.Skeleton.local_tracks`)
    with the roots' in the tree's own frame (``inv``: tree from world); unit
    quaternions ``(x, y, z, w)``."""
    from . import quat

    t, q = sk.local_tracks(motion)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    root = sk.joint_parent < 0
    if not np.allclose(inv, np.eye(4)):
        r, p = inv[:3, :3], inv[:3, 3]
        t[:, root] = t[:, root] @ r.T + p
        rm = np.einsum("ij,fnjk->fnik", r, quat.to_matrix(q[:, root]))
        q[:, root] = quat.make_continuous(quat.from_matrix(rm))
    return t, q


def _identifier(name: str) -> str:
    out = "".join(c if c.isalnum() or c == "_" else "_" for c in name) or "tree"
    return out if not out[0].isdigit() else "_" + out


def _joint_paths(sk, start: int = 0) -> list[str]:
    """UsdSkel joint tokens: the path of kept joints from the root, ``b<i>/b<j>/...``
    (``i``: the branch's index within its tree, the model index less ``start``)."""
    out: list[str] = []
    for j, b in enumerate(sk.joints):
        p = sk.joint_parent[j]
        out.append(f"b{int(b) - start}" if p < 0 else f"{out[p]}/b{int(b) - start}")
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
