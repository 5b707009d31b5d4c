"""VAT (SideFX Labs 3.0 rigid layout) and USD (UsdSkel) exports, and bad input
for the new options and formats."""

from __future__ import annotations

import json
import struct
import sys
import zlib

import numpy as np
import pytest

from treesway import geometry
from treesway.cli import main
from treesway.export import quat
from treesway.export.gltf import GltfOptions
from treesway.export.motion import bake
from treesway.export.write import export
from treesway.scene import Scene

pygltflib = pytest.importorskip("pygltflib")

FPS = 10.0


@pytest.fixture(scope="module")
def motion():
    return bake(Scene.from_preset(preset="small", seed=2), 1.0, FPS, warmup_s=1.0)


# ---------------------------------------------------------------------------
# VAT
# ---------------------------------------------------------------------------

def _unzip_block(data: bytes, size: int) -> bytes:
    """A ZIP_COMPRESSION block back to its scanlines (the file format's
    specification: inflate, undo the byte-difference predictor, interleave the
    even- and odd-indexed halves); a block as long as its scanlines is raw."""
    if len(data) == size:
        return data
    t = np.frombuffer(zlib.decompress(data), np.uint8).astype(np.int64)
    assert t.size == size
    t[1:] -= 128
    t = (np.cumsum(t) & 0xFF).astype(np.uint8)
    out = np.empty(size, np.uint8)
    half = (size + 1) // 2
    out[0::2] = t[:half]
    out[1::2] = t[half:]
    return out.tobytes()


def read_exr(path) -> np.ndarray:
    """(H, W, 4) RGBA of a scanline OpenEXR with half channels, uncompressed
    (one scanline a block) or ZIP (16), read from the file format's
    specification (header attributes, offset table, blocks of scanlines,
    each scanline's channels in the header's order)."""
    data = path.read_bytes()
    magic, version = struct.unpack_from("<ii", data, 0)
    assert magic == 20000630 and version & 0xFF == 2
    pos = 8
    attrs = {}
    while data[pos] != 0:
        end = data.index(b"\0", pos)
        name = data[pos:end].decode()
        end2 = data.index(b"\0", end + 1)
        kind = data[end + 1:end2].decode()
        (size,) = struct.unpack_from("<i", data, end2 + 1)
        attrs[name] = (kind, data[end2 + 5:end2 + 5 + size])
        pos = end2 + 5 + size
    pos += 1
    compression = attrs["compression"][1][0]
    assert compression in (0, 3)  # NO_COMPRESSION, ZIP_COMPRESSION
    lines = 16 if compression == 3 else 1
    xmin, ymin, xmax, ymax = struct.unpack("<iiii", attrs["dataWindow"][1])
    w, h = xmax - xmin + 1, ymax - ymin + 1
    chl = attrs["channels"][1]
    names, p = [], 0
    while chl[p] != 0:
        e = chl.index(b"\0", p)
        names.append(chl[p:e].decode())
        (ptype,) = struct.unpack_from("<i", chl, e + 1)
        assert ptype == 1  # HALF
        p = e + 1 + 16
    n_blocks = -(-h // lines)
    offsets = struct.unpack_from(f"<{n_blocks}Q", data, pos)
    out = np.zeros((h, w, 4), np.float32)
    where = {"R": 0, "G": 1, "B": 2, "A": 3}
    for off in offsets:
        y, size = struct.unpack_from("<ii", data, off)
        n = min(lines, ymax + 1 - y)
        raw = _unzip_block(data[off + 8:off + 8 + size], n * w * len(names) * 2)
        block = np.frombuffer(raw, "<f2").reshape(n, len(names), w)
        for c, nm in enumerate(names):
            out[y - ymin:y - ymin + n, :, where[nm]] = block[:, c]
    return out


@pytest.mark.parametrize("compression", ["zip", "none"])
def test_exr_files_read_back_exactly_in_the_reference_library(tmp_path, compression):
    """Every half float comes back from OpenEXR's own reader (and from the
    specification's, above), for a texture whose height is not a multiple of a
    ZIP block; ZIP makes a smooth texture smaller."""
    openexr = pytest.importorskip("OpenEXR")
    from treesway.export.images import exr_bytes

    rng = np.random.default_rng(3)
    img = (np.cumsum(rng.standard_normal((37, 50, 4)), axis=1) * 0.01).astype(np.float32)
    img[0, 0] = (65504.0, -0.0, 1e-7, np.inf)  # largest half, signed zero, a subnormal, infinity
    path = tmp_path / "t.exr"
    path.write_bytes(exr_bytes(img, compression))
    want = img.astype(np.float16)
    with openexr.File(str(path)) as f:
        got = f.channels()["RGBA"].pixels
        assert str(f.header()["compression"]).endswith("ZIP_COMPRESSION" if compression == "zip" else "NO_COMPRESSION")
    assert got.dtype == np.float16 and np.array_equal(got.view(np.uint16), want.view(np.uint16))
    assert np.array_equal(read_exr(path).astype(np.float16).view(np.uint16), want.view(np.uint16))
    if compression == "zip":
        assert path.stat().st_size < len(exr_bytes(img, "none"))


def decode_rotation(r: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """The Labs rigid shader's quaternion rebuild (the component ``idx`` left out)."""
    w = np.sqrt(np.maximum(0.0, 1.0 - np.sum(r * r, axis=-1)))
    q = np.empty(r.shape[:-1] + (4,))
    for k in range(4):
        s = idx == k
        r0, r1, r2, ww = r[s, 0], r[s, 1], r[s, 2], w[s]
        if k == 0:
            q[s] = np.stack([r0, r1, r2, ww], -1)
        elif k == 1:
            q[s] = np.stack([ww, r1, r2, r0], -1)
        elif k == 2:
            q[s] = np.stack([r0, -ww, r2, -r1], -1)
        else:
            q[s] = np.stack([r0, r1, -ww, -r2], -1)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


@pytest.fixture(scope="module")
def vat(motion, tmp_path_factory):
    folder = tmp_path_factory.mktemp("vat") / "tree.vat"
    res = export(motion, folder, GltfOptions(max_joints=12))
    return folder, res


def test_vat_folder_layout(vat, motion):
    folder, res = vat
    names = sorted(p.name for p in folder.iterdir())
    assert names == [".treesway-vat", "tree_data.json", "tree_mesh.glb", "tree_pos.exr", "tree_pos2.exr",
                     "tree_rot.exr", "tree_wind.json"]
    assert res.size_bytes == sum(p.stat().st_size for p in folder.iterdir() if p.name != ".treesway-vat")
    marker = json.loads((folder / ".treesway-vat").read_text())
    assert sorted(marker["files"]) == names[1:]
    data = json.loads((folder / "tree_data.json").read_text())
    assert data["generator"].startswith("treesway") and data["mode"] == "Rigid-Body Dynamics"
    assert data["Frame Count"] == motion.n_frames and data["Number of Pieces"] == 12
    # Labs' flags in the bounds' second decimal: HDR, whole active area
    tenths = lambda v: round(v * 10, 6)  # noqa: E731
    assert tenths(data["Bound Max Z"]) % 1 == pytest.approx(0.5)
    assert tenths(data["Bound Min Z"]) % 1 == 0 and tenths(data["Bound Max X"]) % 1 == 0
    assert tenths(data["Bound Max Y"]) % 1 == 0 and tenths(data["Bound Min X"]) % 1 == 0
    lo, hi = np.array(data["bounds_m"]["min"]), np.array(data["bounds_m"]["max"])
    assert np.all(np.array([data[f"Bound Min {a}"] for a in "XYZ"]) <= lo + 1e-9)
    assert np.all(np.array([data[f"Bound Max {a}"] for a in "XYZ"]) >= hi - 1e-9)
    pos = read_exr(folder / "tree_pos.exr")
    assert pos.shape == (motion.n_frames * data["rows_per_frame"], data["texture_width"], 4)
    wind = json.loads((folder / "tree_wind.json").read_text())
    assert wind["trees"][0]["n_branch"] == motion.model.n_branch


def test_vat_textures_decode_to_the_simulated_poses(vat, motion):
    """Pivot and rotation of every piece in every frame, decoded as the Labs rigid
    shader does, against the simulation: within 1e-3 rad and 1e-4 m."""
    folder, _ = vat
    data = json.loads((folder / "tree_data.json").read_text())
    m = motion.model
    rot, pos, _ = motion.world()
    pieces = np.array(data["piece_branch"])
    w, rows = data["texture_width"], data["rows_per_frame"]
    ptex = read_exr(folder / "tree_pos.exr").astype(np.float64)
    p2tex = read_exr(folder / "tree_pos2.exr").astype(np.float64)
    rtex = read_exr(folder / "tree_rot.exr").astype(np.float64)
    col, row0 = np.arange(pieces.size) % w, np.arange(pieces.size) // w
    worst_ang = worst_pos = 0.0
    for f in range(motion.n_frames):
        r = row0 + f * rows
        pivot = ptex[r, col, :3] + p2tex[r, col, :3] / 100.0
        idx = np.floor(ptex[r, col, 3] * 4.0).astype(int)
        q = decode_rotation(rtex[r, col, :3], idx)
        got = quat.to_matrix(q) @ m.branch_frame[pieces]  # rotation from rest, applied to the rest frame
        ang = quat.angle_between(quat.from_matrix(got), quat.from_matrix(rot[f, pieces]))
        worst_ang = max(worst_ang, float(ang.max()))
        worst_pos = max(worst_pos, float(np.abs(pivot - pos[f, pieces]).max()))
    assert worst_ang < 1e-3, worst_ang
    assert worst_pos < 1e-4, worst_pos
    # the interframe angle (alpha of the rotation texture) is the angle to the next frame, in half turns
    a = rtex[row0 + rows, col, 3]
    q1 = decode_rotation(rtex[row0 + rows, col, :3], np.floor(ptex[row0 + rows, col, 3] * 4).astype(int))
    q2 = decode_rotation(rtex[row0 + 2 * rows, col, :3], np.floor(ptex[row0 + 2 * rows, col, 3] * 4).astype(int))
    omega = np.arccos(np.clip(np.abs(np.sum(q1 * q2, axis=-1)), 0, 1))
    np.testing.assert_allclose(np.abs(a) * np.pi, omega, atol=2e-3)


def test_vat_mesh_addresses_and_pivots(vat, motion):
    """Each vertex's TEXCOORD_1 addresses its piece's texel; TEXCOORD_2/3 hold the
    rest pivot (Labs values after an engine's 1 - v); played back at a frame the
    vertices land where the skinned mesh puts them."""
    folder, _ = vat
    from tests.export.test_export_gltf import read_accessor

    data = json.loads((folder / "tree_data.json").read_text())
    m = motion.model
    doc = pygltflib.GLTF2().load(str(folder / "tree_mesh.glb"))
    blob = doc.binary_blob()
    assert len(doc.meshes) == 1 and len(doc.meshes[0].primitives) == 2
    w, h = data["texture_width"], data["texture_height"]
    pieces = np.array(data["piece_branch"])
    ptex = read_exr(folder / "tree_pos.exr").astype(np.float64)
    p2tex = read_exr(folder / "tree_pos2.exr").astype(np.float64)
    rtex = read_exr(folder / "tree_rot.exr").astype(np.float64)
    rot, pos, _ = motion.world()
    f = motion.n_frames - 1
    prim = doc.meshes[0].primitives[0]  # bark
    x = read_accessor(doc, blob, prim.attributes.POSITION).astype(np.float64)
    uv1 = read_accessor(doc, blob, prim.attributes.TEXCOORD_1).astype(np.float64)
    uv2 = read_accessor(doc, blob, prim.attributes.TEXCOORD_2).astype(np.float64)
    uv3 = read_accessor(doc, blob, prim.attributes.TEXCOORD_3).astype(np.float64)
    u, v = uv1[:, 0], 1.0 - uv1[:, 1]  # what an engine's importer hands the shader
    col = np.floor(u * w).astype(int)
    row = np.floor((1.0 - v) * h).astype(int) + f * data["rows_per_frame"]
    pivot_rest = np.stack([uv2[:, 0], uv3[:, 0], 1.0 - (1.0 - uv3[:, 1])], 1)
    np.testing.assert_allclose(pivot_rest, m.branch_base[pieces[col + w * (row % data["rows_per_frame"])]],
                               atol=1e-6)
    idx = np.floor(ptex[row, col, 3] * 4).astype(int)
    q = decode_rotation(rtex[row, col, :3], idx)
    pv = ptex[row, col, :3] + p2tex[row, col, :3] / 100.0
    played = np.einsum("vij,vj->vi", quat.to_matrix(q), x - pivot_rest) + pv
    bark = geometry.bark_mesh(m)
    # the vertices of kept branches' own rings follow their branch exactly
    _, _, _ = bark.rest_world(m)
    for b in pieces:
        sel = np.flatnonzero(bark.bone == b)
        exact = pos[f, b] + (x[sel] - m.branch_base[b]) @ (rot[f, b] @ m.branch_frame[b].T).T
        np.testing.assert_allclose(played[sel], exact, atol=2e-3)


def test_vat_refuses_a_folder_it_did_not_write(tmp_path, motion, capsys):
    mine = tmp_path / "keep.vat"
    mine.mkdir()
    (mine / "notes.txt").write_text("my work")
    rc = main(["export", "--preset", "small", "--seconds", "0.2", "--warmup", "0", "--quiet", "-o", str(mine)])
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert "treesway did not write" in err and "\n" not in err
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"]
    # a folder treesway wrote is written again (its own files replaced, a user's file beside them kept),
    # and nothing temporary stays behind
    out = tmp_path / "tree.vat"
    for k in range(2):
        assert main(["export", "--preset", "small", "--seconds", "0.2", "--warmup", "0", "--quiet",
                     "--max-joints", "5", "-o", str(out)]) == 0
        if k == 0:
            (out / "readme.txt").write_text("mine")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.vat", "tree.vat"]
    assert (out / "readme.txt").read_text() == "mine" and len(list(out.iterdir())) == 8


# ---------------------------------------------------------------------------
# USD
# ---------------------------------------------------------------------------

def load_usdcheck():
    """tools/usdcheck.py, the checker the docs give users of the usd-core wheels."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "tools" / "usdcheck.py"
    spec = importlib.util.spec_from_file_location("usdcheck", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def shader_definitions():
    """The three shader nodes of the materials in the Sdr registry, where it
    lacks them: the usd-core wheels ship no shader definitions, so without
    them the checkers' shader rules would fail every shader
    (tools/usdcheck.py registers them with the specification's types); a full
    USD build has its own."""
    pytest.importorskip("pxr")
    check = load_usdcheck()
    check.register_preview_shaders()
    return check


def _compliant(path) -> None:
    """tools/usdcheck.py finds nothing: UsdUtils.ComplianceChecker (what
    usdchecker runs), every UsdValidation validator, the model hierarchy."""
    found = load_usdcheck().problems(str(path))
    assert found == [], (path, found)


@pytest.fixture(scope="module")
def usd_files(motion, tmp_path_factory):
    pytest.importorskip("pxr")
    d = tmp_path_factory.mktemp("usd")
    out = {}
    for ext in ("usda", "usdc", "usdz"):
        p = d / f"tree.{ext}"
        out[ext] = (p, export(motion, p, GltfOptions(max_joints=12)))
    return out


def test_usd_passes_the_compliance_checker(usd_files, shader_definitions):
    for p, _ in usd_files.values():
        _compliant(p)


def _world_joints(stage, skel_path: str, frame: int) -> tuple[list[str], list[np.ndarray]]:
    """Joint tokens and world transforms (row vectors) of a skeleton at a
    frame: its skeleton-space joints times the skeleton's own local-to-world
    (for a skeleton in an instance, the instance's: a SkeletonQuery is made
    for the prototype's skeleton, whose transform is the individual's)."""
    from pxr import Usd, UsdGeom, UsdSkel

    prim = stage.GetPrimAtPath(skel_path)
    query = UsdSkel.Cache().GetSkelQuery(UsdSkel.Skeleton(prim))
    to_world = np.array(UsdGeom.XformCache(Usd.TimeCode(frame)).GetLocalToWorldTransform(prim))
    mats = [np.array(mm) @ to_world for mm in query.ComputeJointSkelTransforms(Usd.TimeCode(frame))]
    return list(query.GetJointOrder()), mats


def _pose_error(stage, motion, k: int = 0, frames=(0, 3)) -> tuple[float, float, int]:
    """Worst angle (rad) and position error (m) of tree ``k``'s joints against the simulation."""
    m = motion.model
    rot, pos, _ = motion.world()
    start = int(np.asarray(getattr(m, "tree_branch_start", [0]))[k])
    worst = far = 0.0
    n = 0
    for f in (*frames, motion.n_frames - 1):
        tokens, mats = _world_joints(stage, f"/{m.name}/Tree_{k}/Skeleton", f)
        joints = [int(t.split("/")[-1][1:]) + start for t in tokens]
        n = len(joints)
        for mm, b in zip(mats, joints):  # row vectors: rotation transposed, translation in the last row
            worst = max(worst, float(quat.angle_between(quat.from_matrix(mm[:3, :3].T), quat.from_matrix(rot[f, b]))))
            far = max(far, float(np.abs(mm[3, :3] - pos[f, b]).max()))
    return worst, far, n


def test_usd_skeleton_poses_match_the_simulation(usd_files, motion):
    from pxr import Usd, UsdGeom, UsdSkel

    m = motion.model
    for ext in ("usda", "usdz"):
        stage = Usd.Stage.Open(str(usd_files[ext][0]))
        assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y and UsdGeom.GetStageMetersPerUnit(stage) == 1.0
        assert stage.GetTimeCodesPerSecond() == FPS
        tokens, _ = _world_joints(stage, f"/{m.name}/Tree_0/Skeleton", 0)
        assert len(tokens) == 12 and tokens[0] == "b0"
        worst, far, _ = _pose_error(stage, motion)
        assert worst < 1e-4 and far < 1e-5, (worst, far)
        # the meshes are bound to the skeleton
        skel = stage.GetPrimAtPath(f"/{m.name}/Tree_0/Skeleton")
        bark = UsdSkel.BindingAPI(stage.GetPrimAtPath(f"/{m.name}/Tree_0/Bark"))
        assert bark.GetSkeletonRel().GetTargets() == [skel.GetPath()]
        leaves = stage.GetPrimAtPath(f"/{m.name}/Tree_0/Leaves")
        assert len(UsdSkel.BindingAPI(leaves).GetBlendShapesAttr().Get()) == GltfOptions().flutter_targets


def _texture_of(shader_input):
    """The UsdUVTexture shader feeding ``shader_input`` and the output it uses."""
    from pxr import UsdShade

    source, output, _ = shader_input.GetConnectedSource()
    tex = UsdShade.Shader(source.GetPrim())
    assert tex.GetIdAttr().Get() == "UsdUVTexture"
    return tex, output


def test_usd_materials_are_bound_and_textured(usd_files, shader_definitions):
    """Each mesh has a UsdPreviewSurface material: bark colour (sRGB) and
    normal map (raw, scaled to [-1, 1]), leaves a cutout at opacity 0.5 from
    the texture's alpha, double-sided; the textures are where the layer
    points (beside it, listed in the folder's marker, or inside the .usdz)."""
    import zipfile

    from pxr import Sdf, Usd, UsdGeom, UsdShade

    from treesway.export.usd import TEXTURES_MARKER, texture_folder

    for ext, (p, res) in usd_files.items():
        stage = Usd.Stage.Open(str(p))
        name = stage.GetDefaultPrim().GetName()
        bark = stage.GetPrimAtPath(f"/{name}/Tree_0/Bark")
        leaves = stage.GetPrimAtPath(f"/{name}/Tree_0/Leaves")
        files = set()
        for mesh, kind in ((bark, "bark"), (leaves, "leaf")):
            mat, _ = UsdShade.MaterialBindingAPI(mesh).ComputeBoundMaterial()
            assert mat, (ext, kind)
            surface = mat.ComputeSurfaceSource()[0]
            assert surface.GetIdAttr().Get() == "UsdPreviewSurface"
            assert surface.GetInput("metallic").Get() == 0.0
            assert surface.GetInput("roughness").Get() == pytest.approx(0.9 if kind == "bark" else 0.7)
            colour, out = _texture_of(surface.GetInput("diffuseColor"))
            assert out == "rgb" and colour.GetInput("sourceColorSpace").Get() == "sRGB"
            reader = UsdShade.Shader(colour.GetInput("st").GetConnectedSource()[0].GetPrim())
            assert reader.GetIdAttr().Get() == "UsdPrimvarReader_float2"
            assert reader.GetInput("varname").Get() == "st"
            st = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("st")
            assert st.GetTypeName() == Sdf.ValueTypeNames.TexCoord2fArray and len(st.Get()) == len(
                UsdGeom.Mesh(mesh).GetPointsAttr().Get())
            files.add(colour.GetInput("file").Get())
            if kind == "bark":
                normal, out = _texture_of(surface.GetInput("normal"))
                assert out == "rgb" and normal.GetInput("sourceColorSpace").Get() == "raw"
                assert tuple(normal.GetInput("scale").Get()) == (2, 2, 2, 1)
                assert tuple(normal.GetInput("bias").Get()) == (-1, -1, -1, 0)
                files.add(normal.GetInput("file").Get())
                assert not UsdGeom.Mesh(mesh).GetDoubleSidedAttr().Get()
            else:
                alpha, out = _texture_of(surface.GetInput("opacity"))
                assert out == "a" and alpha.GetPath() == colour.GetPath()
                assert surface.GetInput("opacityThreshold").Get() == 0.5
                assert UsdGeom.Mesh(mesh).GetDoubleSidedAttr().Get()
        assert len(files) == 3
        for asset in files:  # USD found each file (beside the layer, or in the package)
            assert asset.resolvedPath, (ext, asset)
        names = sorted(a.path.rsplit("/", 1)[-1] for a in files)
        assert names == ["bark_color.png", "bark_normal.png", "leaf.png"]
        if ext == "usdz":
            with zipfile.ZipFile(p) as z:
                inside = z.namelist()
            assert all(f"textures/{n}" in inside for n in names), inside
            assert not texture_folder(p).exists()
        else:
            folder = texture_folder(p)
            assert folder.name == f"tree_{ext}_textures"
            assert sorted(json.loads((folder / TEXTURES_MARKER).read_text())["files"]) == names == res.stats.textures
            for a in files:
                assert (p.parent / a.path).is_file() and (p.parent / a.path).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_usd_texture_folder_treesway_did_not_write_is_refused(tmp_path, capsys):
    (tmp_path / "x_usda_textures").mkdir()
    (tmp_path / "x_usda_textures" / "leaf.png").write_text("mine")
    _fails(capsys, ["--preset", "small", "-o", str(tmp_path / "x.usda")], "treesway did not write")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x_usda_textures"]
    assert (tmp_path / "x_usda_textures" / "leaf.png").read_text() == "mine"


@pytest.fixture(scope="module")
def clump_motion():
    from treesway.model import forest
    from treesway.trees.presets import make_tree as preset

    small = preset("small")
    three = forest([small, small, small], np.array([[0, 0, 0], [3, 0, 0], [0, 0, 3]], float),
                   yaw=np.array([0.0, 1.0, 2.0]), name="clump")
    return bake(Scene(three), 0.5, FPS, warmup_s=0.5)


def test_usd_identical_trees_share_one_instanced_prototype(clump_motion, tmp_path, shader_definitions):
    """Three copies of one tree: their mesh data is stored once (one
    prototype), each tree an instance with its own placement and animation,
    posed as the simulation."""
    from pxr import Sdf, Usd, UsdGeom, UsdSkel

    p = tmp_path / "clump.usdc"
    res = export(clump_motion, p, GltfOptions())
    assert res.stats.n_trees == 3 and res.stats.n_individuals == 1
    _compliant(p)
    layer = Sdf.Layer.FindOrOpen(str(p))
    with_points = []
    layer.Traverse(Sdf.Path.absoluteRootPath,
                   lambda path: with_points.append(path) if path.IsPropertyPath() and path.name == "points" else None)
    assert len(with_points) == 2, with_points  # one bark and one leaf mesh, for three trees
    stage = Usd.Stage.Open(str(p))
    assert len(stage.GetPrototypes()) == 1
    meshes = [q for q in stage.Traverse(Usd.TraverseInstanceProxies()) if q.IsA(UsdGeom.Mesh)]
    assert len(meshes) == 6 and all(q.IsInstanceProxy() for q in meshes)
    anims = set()
    for k in range(3):
        tree = stage.GetPrimAtPath(f"/clump/Tree_{k}")
        assert tree.IsInstance() and tree.IsA(UsdSkel.Root)
        anims.add(str(UsdSkel.BindingAPI(tree).GetAnimationSourceRel().GetTargets()[0]))
        worst, far, n = _pose_error(stage, clump_motion, k)
        assert n > 0 and worst < 1e-4 and far < 1e-5, (k, worst, far)
    assert len(anims) == 3  # each tree sways in its own wind


# ---------------------------------------------------------------------------
# bad input: one line, exit 2, nothing left behind
# ---------------------------------------------------------------------------

def _fails(capsys, args, fragment):
    rc = main(["export", "--warmup", "0", "--seconds", "0.2", "--quiet", *args])
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("treesway export: error: ") and "\n" not in err, err
    assert fragment in err, err


@pytest.mark.parametrize("args, fragment", [
    (["--preset", "small", "--max-joints", "0", "-o", "{d}/x.glb"], "--max-joints: got 0"),
    (["--preset", "small", "--max-joints", "-3", "-o", "{d}/x.vat"], "--max-joints: got -3"),
    (["--preset", "small", "--max-joints", "many", "-o", "{d}/x.glb"], "--max-joints: got 'many'"),
    (["--preset", "small", "--rig", "bones", "-o", "{d}/x.glb"], "--rig: got 'bones'"),
    (["--preset", "small", "-o", "{d}/x.fbx"], "expected a file name ending in"),
    (["--preset", "small", "-o", "{d}/x.vat.zip"], "expected a file name ending in"),
])
def test_bad_options_are_one_line(tmp_path, capsys, args, fragment):
    _fails(capsys, [a.replace("{d}", str(tmp_path)) for a in args], fragment)
    assert list(tmp_path.iterdir()) == []


def test_budget_below_the_roots_of_a_tree(motion):
    """Every root of a skeleton is a joint: a budget below them is refused. (In
    the forest layout every tree has one root, so at the command line only
    --max-joints 0 is below it; the library checks any set of branches.)"""
    from treesway.export.api import check_joint_budget
    from treesway.export.skin import select_joints
    from treesway.model import forest
    from treesway.trees.presets import make_tree as preset
    from treesway.validate import ParameterError

    small = preset("small")
    three = forest([small, small, small], np.array([[0, 0, 0], [3, 0, 0], [0, 0, 3]], float), name="clump")
    assert three.n_tree == 3
    check_joint_budget(three, 1)  # one root per tree
    mo = bake(Scene(three), 0.2, FPS, warmup_s=0.0, leaves=False)
    with pytest.raises(ParameterError, match="expected at least the 3 roots"):
        select_joints(mo, np.arange(three.n_branch), 2)


def test_unwritable_vat_folder(capsys):
    _fails(capsys, ["--preset", "small", "-o", "/proc/x.vat"], "-o: cannot create a file in '/proc'")


def test_usd_core_missing(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "pxr", None)  # import pxr raises ImportError
    _fails(capsys, ["--preset", "small", "-o", str(tmp_path / "x.usdz")], "needs usd-core")
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------
# the three.js example pages (headless Chromium; skipped without it)
# ---------------------------------------------------------------------------

def test_vat_page_plays_the_pose_of_the_glb(tmp_path):
    """examples/vat/ and examples/gltf/ in headless Chromium at the same time
    show the same tree: the VAT player reproduces the skinned glTF's pose."""
    import shutil
    import subprocess

    root = __import__("pathlib").Path(__file__).resolve().parents[2]
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if (shutil.which("node") is None or chromium is None
            or not (root / "tools" / "node_modules" / "playwright-core").is_dir()
            or not (root / "tools" / "node_modules" / "three").is_dir()):
        # CI sets TREESWAY_REQUIRE_CHROMIUM=1 (scripts/setup-system.sh installs Debian's chromium there)
        missing = pytest.fail if __import__("os").environ.get("TREESWAY_REQUIRE_CHROMIUM") == "1" else pytest.skip
        missing("needs node, chromium and `npm ci --prefix tools` (three, playwright-core)")
    PIL = pytest.importorskip("PIL.Image")
    sys.path.insert(0, str(root / "scripts"))
    from export_pictures import serve

    mo = bake(Scene.from_preset(preset="small", seed=2), 1.0, FPS, warmup_s=1.0)
    work = root / ".pytest-pages"
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir()
    try:
        export(mo, work / "t.glb", GltfOptions(leaves=False, max_joints=8))
        export(mo, work / "t.vat", GltfOptions(leaves=False, max_joints=8))
        server = serve(root)
        base = f"http://127.0.0.1:{server.server_address[1]}"
        q = "t=0.7&w=320&h=320&camera=4&target=0,1.2,0"  # the same camera for both
        a, b = tmp_path / "glb.png", tmp_path / "vat.png"
        proc = subprocess.run(["node", str(root / "tools" / "shoot.mjs"),
                               f"{base}/examples/gltf/?glb=../../.pytest-pages/t.glb&{q}", str(a),
                               f"{base}/examples/vat/?set=../../.pytest-pages/t.vat/&{q}", str(b)],
                              capture_output=True, text=True, timeout=240, env={**__import__("os").environ,
                                                                                "CHROMIUM": chromium})
        server.shutdown()
        assert proc.returncode == 0, proc.stderr
    finally:
        shutil.rmtree(work, ignore_errors=True)
    ia = np.asarray(PIL.open(a).convert("RGB")).astype(int)
    ib = np.asarray(PIL.open(b).convert("RGB")).astype(int)
    sky = np.array([0xB8, 0xCF, 0xE0])
    bark_a = np.abs(ia - sky).sum(axis=2) > 60  # tree and ground pixels
    assert bark_a.mean() > 0.05
    diff = np.abs(ia - ib).max(axis=2) > 40
    # the same picture, up to a few edge pixels: the glb binds a merged branch at its mean pose
    # over the clip, the VAT at its rest pose (0.34 % apart at 8 joints, 0.2 % before the mean bind)
    assert diff.mean() < 0.005, diff.mean()


def test_compact_glb_page_shows_the_float_glb(tmp_path):
    """examples/gltf/ in headless Chromium shows the compact .glb (quantised,
    leaves without normals, shared leaf UVs) as the float one, leaves and all."""
    import shutil
    import subprocess

    root = __import__("pathlib").Path(__file__).resolve().parents[2]
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if (shutil.which("node") is None or chromium is None
            or not (root / "tools" / "node_modules" / "playwright-core").is_dir()
            or not (root / "tools" / "node_modules" / "three").is_dir()):
        missing = pytest.fail if __import__("os").environ.get("TREESWAY_REQUIRE_CHROMIUM") == "1" else pytest.skip
        missing("needs node, chromium and `npm ci --prefix tools` (three, playwright-core)")
    PIL = pytest.importorskip("PIL.Image")
    sys.path.insert(0, str(root / "scripts"))
    from export_pictures import serve

    mo = bake(Scene.from_preset(preset="small", seed=2), 1.0, FPS, warmup_s=1.0)
    work = root / ".pytest-pages-compact"
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir()
    try:
        export(mo, work / "c.glb")
        export(mo, work / "f.glb", GltfOptions(quantize=False, keyframe_tolerance_m=0.0))
        export(mo, work / "bare.glb", GltfOptions(leaves=False))
        server = serve(root)
        base = f"http://127.0.0.1:{server.server_address[1]}"
        q = "t=0.7&w=320&h=320&camera=4&target=0,1.2,0"
        shots = [tmp_path / f"{k}.png" for k in ("c", "f", "bare")]
        args = []
        for k, shot in zip(("c", "f", "bare"), shots):
            args += [f"{base}/examples/gltf/?glb=../../.pytest-pages-compact/{k}.glb&{q}", str(shot)]
        proc = subprocess.run(["node", str(root / "tools" / "shoot.mjs"), *args], capture_output=True, text=True,
                              timeout=240, env={**__import__("os").environ, "CHROMIUM": chromium})
        server.shutdown()
        assert proc.returncode == 0, proc.stderr
    finally:
        shutil.rmtree(work, ignore_errors=True)
    ic, i_f, ib = (np.asarray(PIL.open(s).convert("RGB")).astype(int) for s in shots)
    leaves = np.abs(i_f - ib).max(axis=2) > 40  # what the leaves add to the picture
    assert leaves.mean() > 0.005
    assert (np.abs(ic - ib).max(axis=2) > 40)[leaves].mean() > 0.9  # the compact file shows those leaves too
    assert (np.abs(ic - i_f).max(axis=2) > 60).mean() < 0.01  # and the same picture, up to edges and shading


def test_three_js_bounds_of_the_compact_glb(tmp_path):
    """three.js (GLTFLoader, headless Chromium) bounds the compact .glb as the
    float one, within 10 % on every axis: the geometry's box (from the
    POSITION accessors, what culling and tools that do not skin read) and
    the skinned box at the bind pose."""
    import json
    import shutil
    import subprocess

    root = __import__("pathlib").Path(__file__).resolve().parents[2]
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if (shutil.which("node") is None or chromium is None
            or not (root / "tools" / "node_modules" / "playwright-core").is_dir()
            or not (root / "tools" / "node_modules" / "three").is_dir()):
        missing = pytest.fail if __import__("os").environ.get("TREESWAY_REQUIRE_CHROMIUM") == "1" else pytest.skip
        missing("needs node, chromium and `npm ci --prefix tools` (three, playwright-core)")
    sys.path.insert(0, str(root / "scripts"))
    from export_pictures import serve

    mo = bake(Scene.from_preset(preset="small", seed=2), 1.0, FPS, warmup_s=1.0)
    work = root / ".pytest-pages-bounds"
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir()
    try:
        export(mo, work / "c.glb")
        export(mo, work / "f.glb", GltfOptions(quantize=False, keyframe_tolerance_m=0.0))
        server = serve(root)
        base = f"http://127.0.0.1:{server.server_address[1]}"
        args = []
        for k in ("c", "f"):
            args += [f"{base}/tools/bounds.html?glb=../.pytest-pages-bounds/{k}.glb", str(tmp_path / f"{k}.png")]
        proc = subprocess.run(["node", str(root / "tools" / "shoot.mjs"), *args], capture_output=True, text=True,
                              timeout=240, env={**__import__("os").environ, "CHROMIUM": chromium})
        server.shutdown()
        assert proc.returncode == 0, proc.stderr
    finally:
        shutil.rmtree(work, ignore_errors=True)
    got = [json.loads(json.loads(line)["title"][len("ready "):]) for line in proc.stdout.splitlines()]
    compact, flt = got
    for kind in ("geometry", "skinned", "object"):
        c, f = np.asarray(compact[kind]["size"]), np.asarray(flt[kind]["size"])
        assert np.all(f > 0.5) and np.all(np.abs(c - f) < 0.1 * f), (kind, c, f)


def test_three_js_conifer_keeps_its_needles_at_a_distance(tmp_path):
    """examples/gltf/ uploads the leaf textures' coverage-preserving mip
    levels (the factors in the leaf material's extras): a conifer 50 m away
    covers as much of the sky at 320 as at 640 pixels (within 25 %), where
    WebGL's own levels (mips=engine) lose most of its needles."""
    import shutil
    import subprocess

    root = __import__("pathlib").Path(__file__).resolve().parents[2]
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if (shutil.which("node") is None or chromium is None
            or not (root / "tools" / "node_modules" / "playwright-core").is_dir()
            or not (root / "tools" / "node_modules" / "three").is_dir()):
        missing = pytest.fail if __import__("os").environ.get("TREESWAY_REQUIRE_CHROMIUM") == "1" else pytest.skip
        missing("needs node, chromium and `npm ci --prefix tools` (three, playwright-core)")
    PIL = pytest.importorskip("PIL.Image")
    sys.path.insert(0, str(root / "scripts"))
    from export_pictures import serve

    mo = bake(Scene.from_preset(preset="conifer"), 0.2, FPS, warmup_s=0.2)
    work = root / ".pytest-pages-mips"
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir()
    shots = {}
    try:
        export(mo, work / "c.glb")
        server = serve(root)
        base = f"http://127.0.0.1:{server.server_address[1]}"
        args = []
        for w, mode in ((320, "ours"), (640, "ours"), (320, "engine")):
            shots[w, mode] = tmp_path / f"{w}_{mode}.png"
            args += [f"{base}/examples/gltf/?glb=../../.pytest-pages-mips/c.glb&t=0.1&w={w}&h={w}&camera=50"
                     f"&target=0,6,0&mips={mode}", str(shots[w, mode])]
        proc = subprocess.run(["node", str(root / "tools" / "shoot.mjs"), *args], capture_output=True, text=True,
                              timeout=240, env={**__import__("os").environ, "CHROMIUM": chromium})
        server.shutdown()
        assert proc.returncode == 0, proc.stderr
    finally:
        shutil.rmtree(work, ignore_errors=True)
    sky = np.array([0xB8, 0xCF, 0xE0])

    def tree_on_sky(path) -> float:
        img = np.asarray(PIL.open(path).convert("RGB")).astype(int)
        top = img[: img.shape[0] // 2]  # above the horizon: the crown against the sky
        return float((np.abs(top - sky).sum(axis=2) > 60).mean())

    ours, fine, engine = (tree_on_sky(shots[k]) for k in ((320, "ours"), (640, "ours"), (320, "engine")))
    assert ours > 0.01 and abs(ours - fine) < 0.25 * fine, (ours, fine)
    assert ours > 2.5 * engine, (ours, engine)


def test_three_js_plays_the_meshopt_glb(tmp_path):
    """--compress meshopt (EXT_meshopt_compression by gltfpack): smaller, and
    three.js (MeshoptDecoder) plays it as the uncompressed file: the same
    picture at t = 0.7 s, the same bounds and animation tracks."""
    import json
    import shutil
    import subprocess

    from treesway.export.compress import gltfpack_command

    root = __import__("pathlib").Path(__file__).resolve().parents[2]
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if (shutil.which("node") is None or chromium is None or gltfpack_command() is None
            or not (root / "tools" / "node_modules" / "playwright-core").is_dir()
            or not (root / "tools" / "node_modules" / "three").is_dir()):
        missing = pytest.fail if __import__("os").environ.get("TREESWAY_REQUIRE_CHROMIUM") == "1" else pytest.skip
        missing("needs node, chromium and `npm ci --prefix tools` (three, playwright-core, gltfpack)")
    PIL = pytest.importorskip("PIL.Image")
    sys.path.insert(0, str(root / "scripts"))
    from export_pictures import serve

    mo = bake(Scene.from_preset(preset="small", seed=2), 1.0, FPS, warmup_s=1.0)
    work = root / ".pytest-pages-meshopt"
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir()
    try:
        plain = export(mo, work / "c.glb")
        packed = export(mo, work / "m.glb", GltfOptions(compress="meshopt"))
        assert packed.size_bytes < 0.95 * plain.size_bytes
        server = serve(root)
        base = f"http://127.0.0.1:{server.server_address[1]}"
        q = "t=0.7&w=320&h=320&camera=4&target=0,1.2,0"
        args = []
        for k in ("c", "m"):
            args += [f"{base}/examples/gltf/?glb=../../.pytest-pages-meshopt/{k}.glb&{q}", str(tmp_path / f"{k}.png"),
                     f"{base}/tools/bounds.html?glb=../.pytest-pages-meshopt/{k}.glb", str(tmp_path / f"{k}_b.png")]
        proc = subprocess.run(["node", str(root / "tools" / "shoot.mjs"), *args], capture_output=True, text=True,
                              timeout=240, env={**__import__("os").environ, "CHROMIUM": chromium})
        server.shutdown()
        assert proc.returncode == 0, proc.stderr
    finally:
        shutil.rmtree(work, ignore_errors=True)
    titles = [json.loads(line)["title"] for line in proc.stdout.splitlines()]
    cb, mb = (json.loads(t[len("ready "):]) for t in titles[1::2])
    assert mb["animations"] == cb["animations"] and len(mb["meshes"]) == len(cb["meshes"])
    for kind in ("geometry", "skinned"):
        np.testing.assert_allclose(mb[kind]["size"], cb[kind]["size"], rtol=0.02)
    ic, im = (np.asarray(PIL.open(tmp_path / f"{k}.png").convert("RGB")).astype(int) for k in ("c", "m"))
    sky = np.array([0xB8, 0xCF, 0xE0])
    assert (np.abs(ic - sky).sum(axis=2) > 60).mean() > 0.05
    # the paper model's motion gives under 0.3 % of pixels apart; the full model's (the default:
    # the trunk sways, larger poses) 0.77 %: twigs and leaves a pixel or two apart after gltfpack
    # repacks the animation (the cause inside gltfpack not found yet)
    assert (np.abs(ic - im).max(axis=2) > 40).mean() < 0.012


def test_leaf_tilt_is_refused_where_no_leaf_flutter_is_baked(tmp_path, capsys):
    """--leaf-tilt turns the blades in the baked leaf angles; an output that
    bakes none would ignore it, so it is one line, and nothing is written."""
    from treesway.cli import main

    base = ["export", "--preset", "small", "--seconds", "0.2", "--warmup", "0", "--quiet", "--leaf-tilt", "30"]
    for out, extra in ((tmp_path / "v.vat", []), (tmp_path / "g.glb", ["--flutter-targets", "0"]),
                       (tmp_path / "t.npz", [])):
        assert main(base + extra + ["-o", str(out)]) == 2
        assert "--leaf-tilt: this output bakes no leaf flutter" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
    assert main(base + ["-o", str(tmp_path / "ok.glb")]) == 0  # flutter targets: the turn is in them


def test_every_format_written_twice_is_the_same_bytes(tmp_path, capsys):
    """The same command gives the same file, a build's cache and a diff can
    rely on it: a .usdz's entries carried the time they were written (two
    runs two seconds apart differed in the zip headers alone)."""
    import time

    pytest.importorskip("pxr")
    names = ["t.glb", "t.usda", "t.usdc", "t.usdz", "t.npz", "t.csv", "t.vat"]
    args = ["export", "--preset", "small", "--seconds", "0.3", "--fps", "10", "--warmup", "0", "--quiet"]

    def files(folder):
        out = {}
        for p in sorted(folder.rglob("*")):
            if p.is_file():
                out[str(p.relative_to(folder))] = p.read_bytes()
        return out

    for k, run in enumerate(("one", "two")):
        if k:
            time.sleep(2.1)  # a zip's times have two-second steps
        for name in names:
            (tmp_path / run).mkdir(exist_ok=True)
            assert main([*args, "-o", str(tmp_path / run / name)]) == 0
    capsys.readouterr()
    one, two = files(tmp_path / "one"), files(tmp_path / "two")
    assert sorted(one) == sorted(two) and len(one) > len(names)
    differ = [name for name in one if one[name] != two[name]]
    assert not differ


@pytest.mark.parametrize("args, fragment", [
    # 700 m is 70,000 cm in Unreal's units: past the largest half float, the pivots were inf in the file
    (["--scene", "{far}", "--target", "unreal", "--seconds", "1"], "reach 7"),
    (["--preset", "small", "--seconds", "600", "--fps", "30"], "18001 texels tall, over the 16384"),
])
def test_a_vat_the_textures_cannot_hold_is_refused_before_the_bake(tmp_path, capsys, args, fragment):
    far = tmp_path / "far.toml"
    far.write_text('name = "far"\n[[tree]]\npreset = "small"\nposition = [700.0, 0, 0]\n')
    out = tmp_path / "out"
    args = [a.replace("{far}", str(far)) for a in args]
    assert main(["export", *args, "--quiet", "-o", str(out / "t.vat/")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("treesway export: error: -o: ") and "\n" not in err and fragment in err, err
    assert not out.exists()


def test_a_vat_pivot_past_a_half_float_is_refused_when_written(motion, tmp_path):
    """The check made again on the baked pivots (the one before the bake
    takes the rest pose and a tree's height for its sway)."""

    from treesway.export.vat import MAX_HALF, check_vat
    from treesway.validate import ParameterError

    check_vat(motion.model, motion.n_frames, None, pivots=np.array([MAX_HALF]))
    with pytest.raises(ParameterError, match="beyond the 65504"):
        check_vat(motion.model, motion.n_frames, None, pivots=np.array([-MAX_HALF * 1.001]))
    with pytest.raises(ParameterError, match="at most 8192 frames"):
        check_vat(motion.model, 9000, None, pieces=4097)
