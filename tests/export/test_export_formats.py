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

@pytest.fixture(scope="module")
def usd_files(motion, tmp_path_factory):
    pytest.importorskip("pxr")
    d = tmp_path_factory.mktemp("usd")
    out = {}
    for ext in ("usda", "usdc", "usdz"):
        p = d / f"tree.{ext}"
        out[ext] = (p, export(motion, p, GltfOptions(max_joints=12)))
    return out


def test_usd_passes_the_compliance_checker(usd_files):
    from pxr import UsdUtils

    for ext, (p, _) in usd_files.items():
        checker = UsdUtils.ComplianceChecker(arkit=False, skipARKitRootLayerCheck=False, rootPackageOnly=False,
                                             skipVariants=False, verbose=False)
        checker.CheckCompliance(str(p))
        assert checker.GetErrors() == [] and checker.GetFailedChecks() == [], (ext, checker.GetErrors(),
                                                                               checker.GetFailedChecks())


def test_usd_skeleton_poses_match_the_simulation(usd_files, motion):
    from pxr import Usd, UsdGeom, UsdSkel

    m = motion.model
    rot, pos, _ = motion.world()
    for ext in ("usda", "usdz"):
        stage = Usd.Stage.Open(str(usd_files[ext][0]))
        assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y and UsdGeom.GetStageMetersPerUnit(stage) == 1.0
        assert stage.GetTimeCodesPerSecond() == FPS
        cache = UsdSkel.Cache()
        skel = UsdSkel.Skeleton(stage.GetPrimAtPath(f"/{m.name}/Tree_0/Skeleton"))
        query = cache.GetSkelQuery(skel)
        joints = [int(t.split("/")[-1][1:]) for t in query.GetJointOrder()]
        assert len(joints) == 12 and joints[0] == 0
        worst = 0.0
        for f in (0, 3, motion.n_frames - 1):
            mats = query.ComputeJointWorldTransforms(UsdGeom.XformCache(Usd.TimeCode(f)))
            for j, b in enumerate(joints):
                mm = np.array(mats[j])  # row vectors: rotation transposed, translation in the last row
                ang = quat.angle_between(quat.from_matrix(mm[:3, :3].T), quat.from_matrix(rot[f, b]))
                worst = max(worst, float(ang))
                np.testing.assert_allclose(mm[3, :3], pos[f, b], atol=1e-5)
        assert worst < 1e-4, worst
        # the meshes are bound to the skeleton
        bark = UsdSkel.BindingAPI(stage.GetPrimAtPath(f"/{m.name}/Tree_0/Bark"))
        assert bark.GetSkeletonRel().GetTargets() == [skel.GetPath()]
        leaves = stage.GetPrimAtPath(f"/{m.name}/Tree_0/Leaves")
        assert len(UsdSkel.BindingAPI(leaves).GetBlendShapesAttr().Get()) == GltfOptions().flutter_targets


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
    assert diff.mean() < 0.002, diff.mean()  # the same picture, up to a few edge pixels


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
