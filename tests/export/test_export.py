"""treesway export: glTF round trip, validator, loop, motion tables, bad input."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from treesway.cli import main
from treesway.export import quat
from treesway.export.glb import glb_bytes
from treesway.export.motion import bake, local_rotations
from treesway.export.options import GltfOptions
from treesway.export.write import export
from treesway.fileio import atomic_write_bytes
from treesway.scene import Scene
from treesway.validate import ParameterError

pygltflib = pytest.importorskip("pygltflib")

ROOT = Path(__file__).resolve().parents[2]
VALIDATOR = ROOT / "tools" / "validate_gltf.mjs"
FPS = 30.0
SECONDS = 2.0
WARMUP = 1.0
CHECK_FRAMES = (0, 7, 31, 60)


def _scene() -> Scene:
    return Scene.from_preset(preset="small", seed=3)


@pytest.fixture(scope="module")
def motion():
    return bake(_scene(), SECONDS, FPS, warmup_s=WARMUP)


@pytest.fixture(scope="module")
def reference():
    """The simulation itself at the check frames: local rotations and world matrices."""
    sc = _scene()
    dt = 1.0 / FPS
    for _ in range(int(round(WARMUP * FPS))):
        sc.advance(dt)
    out = {}
    for k in range(max(CHECK_FRAMES) + 1):
        if k:
            sc.advance(dt)
        if k in CHECK_FRAMES:
            out[k] = (local_rotations(sc.model, sc.state.rot), sc.branch_matrices().astype(np.float64),
                      sc.state.tip.copy())
    return out


@pytest.fixture(scope="module")
def glb(motion, tmp_path_factory):
    """The skinned layout at the full budget, exact (float, every keyframe):
    its keyframes are the simulation's; the compact default is checked in
    test_export_gltf."""
    path = tmp_path_factory.mktemp("glb") / "small.glb"
    res = export(motion, path, GltfOptions(quantize=False, keyframe_tolerance_m=0.0))
    assert res.size_bytes == path.stat().st_size
    return path, res


@pytest.fixture(scope="module")
def glb_nodes(motion, tmp_path_factory):
    """The node-per-branch layout (``--rig nodes``)."""
    path = tmp_path_factory.mktemp("glb") / "small_nodes.glb"
    res = export(motion, path, GltfOptions(rig="nodes"))
    return path, res


def _read(doc, blob: bytes, index: int) -> np.ndarray:
    acc = doc.accessors[index]
    view = doc.bufferViews[acc.bufferView]
    n_comp = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}[acc.type]
    dtype = {pygltflib.FLOAT: np.float32, pygltflib.UNSIGNED_SHORT: np.uint16, pygltflib.SHORT: np.int16,
             pygltflib.UNSIGNED_INT: np.uint32}[acc.componentType]
    item = n_comp * np.dtype(dtype).itemsize
    stride = view.byteStride or item
    start = (view.byteOffset or 0) + (acc.byteOffset or 0)
    raw = np.frombuffer(blob, np.uint8, count=stride * (acc.count - 1) + item, offset=start)
    rows = np.lib.stride_tricks.as_strided(raw, (acc.count, item), (stride, 1))
    return np.ascontiguousarray(rows).view(dtype).reshape(acc.count, n_comp)


def _load(path: Path):
    doc = pygltflib.GLTF2().load(str(path))
    return doc, doc.binary_blob()


def _node_tracks(doc, blob):
    """node index -> {path: (times, values)}."""
    anim = doc.animations[0]
    tracks: dict[int, dict[str, tuple[np.ndarray, np.ndarray]]] = {}
    for ch in anim.channels:
        s = anim.samplers[ch.sampler]
        tracks.setdefault(ch.target.node, {})[ch.target.path] = (_read(doc, blob, s.input)[:, 0],
                                                                 _read(doc, blob, s.output))
    return tracks


def _trs(t, q) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = quat.to_matrix(np.asarray(q, np.float64))
    m[:3, 3] = t
    return m


# ---------------------------------------------------------------------------
# glTF
# ---------------------------------------------------------------------------


def test_glb_rotation_keyframes_match_simulation(glb, motion, reference):
    path, _ = glb
    doc, blob = _load(path)
    m = motion.model
    tracks = _node_tracks(doc, blob)
    by_name = {n.name: i for i, n in enumerate(doc.nodes)}
    for k, (local, _, _) in reference.items():
        t = k / FPS
        for i in range(m.n_branch):
            times, values = tracks[by_name[f"branch_{i}"]]["rotation"]
            j = int(np.argmin(np.abs(times - t)))
            assert abs(times[j] - t) < 1e-6
            ang = quat.angle_between(values[j].astype(np.float64), quat.from_matrix(local[i]))
            assert ang < 1e-4, (k, i, ang)


def test_glb_hierarchy_composes_to_world_matrices(glb, motion, reference):
    path, _ = glb
    doc, blob = _load(path)
    m = motion.model
    tracks = _node_tracks(doc, blob)
    parent_node = {c: i for i, n in enumerate(doc.nodes) for c in (n.children or [])}
    for k, (_, world, _) in reference.items():
        cache: dict[int, np.ndarray] = {}

        def world_of(ni: int, k: int = k, cache: dict[int, np.ndarray] = cache) -> np.ndarray:
            if ni not in cache:
                n = doc.nodes[ni]
                rot = tracks[ni]["rotation"][1][k] if ni in tracks else (n.rotation or [0, 0, 0, 1])
                local = _trs(n.translation or [0, 0, 0], rot)
                p = parent_node.get(ni)
                cache[ni] = local if p is None else world_of(p) @ local
            return cache[ni]

        for i in range(m.n_branch):
            w = world_of(i + 1)
            np.testing.assert_allclose(w[:3, 3], world[i, :3, 3], atol=1e-4)
            r = quat.angle_between(quat.from_matrix(w[:3, :3]), quat.from_matrix(world[i, :3, :3]))
            assert r < 1e-4


def test_glb_nodes_rig_meshes_materials_and_leaves(glb_nodes, motion):
    path, res = glb_nodes
    doc, blob = _load(path)
    m = motion.model
    mats = {mt.name: mt for mt in doc.materials}
    assert mats["leaf"].alphaMode == "MASK" and mats["leaf"].doubleSided
    assert mats["leaf"].pbrMetallicRoughness.baseColorTexture is not None
    assert not mats["bark"].doubleSided
    assert all(img.mimeType == "image/png" for img in doc.images)
    assert len(doc.meshes) == m.n_branch + res.stats.n_leaf_nodes
    leaf_nodes = [n for n in doc.nodes if (n.name or "").startswith("leaves_")]
    assert len(leaf_nodes) == np.unique(m.leaf_branch).size == res.stats.n_leaf_nodes
    n_quads = 0
    for n in leaf_nodes:
        prim = doc.meshes[n.mesh].primitives[0]
        assert len(prim.targets) == GltfOptions().flutter_targets
        n_quads += doc.accessors[prim.attributes.POSITION].count // 4
    assert n_quads == m.n_leaf
    # a tube per branch, Y along the axis, base ring at y = 0 and tip ring at y = L
    for i in (0, m.n_branch - 1):
        pos = _read(doc, blob, doc.meshes[doc.nodes[i + 1].mesh].primitives[0].attributes.POSITION)
        assert pos[:, 1].min() == pytest.approx(0.0, abs=1e-6)
        assert pos[:, 1].max() == pytest.approx(m.branch_length[i], rel=0.2)
    pos = _read(doc, blob, doc.meshes[doc.nodes[m.n_branch].mesh].primitives[0].attributes.POSITION)
    assert pos[:, 1].max() == pytest.approx(m.branch_length[-1], rel=1e-5)  # a terminal branch ends at its tip
    assert json.dumps(doc.scenes[0].extras["treesway"])  # settings recorded


def test_leaf_flutter_morph_targets_reconstruct_the_flutter(glb_nodes, motion):
    """Base + sum(weight * target) against the exact leaf corners at a few frames
    (one leaf mesh per cluster in the node-per-branch layout)."""
    from treesway import geometry

    path, res = glb_nodes
    doc, blob = _load(path)
    m = motion.model
    tracks = _node_tracks(doc, blob)
    order = np.argsort(m.leaf_branch, kind="stable")
    err2 = motion_2 = 0.0
    for ni, n in enumerate(doc.nodes):
        if not (n.name or "").startswith("leaves_"):
            continue
        b = int(n.name.split("_")[1])
        leaves = order[m.leaf_branch[order] == b]
        prim = doc.meshes[n.mesh].primitives[0]
        base = _read(doc, blob, prim.attributes.POSITION)
        # pygltflib loads morph targets as dicts
        targets = np.stack([_read(doc, blob, t["POSITION"] if isinstance(t, dict) else t.POSITION)
                            for t in prim.targets])
        w = tracks[ni]["weights"][1].reshape(motion.n_frames, -1)
        rest = geometry.leaf_positions(m, leaves).reshape(-1, 3)
        for k in CHECK_FRAMES:
            exact = geometry.leaf_positions(m, leaves, motion.leaf_angles[k, leaves].astype(np.float64))
            approx = base + np.einsum("t,tvc->vc", w[k], targets)
            err2 += float(np.sum((approx - exact.reshape(-1, 3)) ** 2))
            motion_2 += float(np.sum((rest - exact.reshape(-1, 3)) ** 2))
    # the morph targets keep most of the flutter: the residual is far below the flutter itself
    assert err2 < 0.25 * motion_2
    assert res.stats.flutter_variance_captured > 0.75


def test_glb_rigid_leaves_and_leafless(motion, tmp_path):
    data, st = glb_bytes(motion, GltfOptions(flutter_targets=0))
    assert st.flutter_targets == 0 and st.n_leaves == motion.model.n_leaf
    p = tmp_path / "rigid.glb"
    p.write_bytes(data)
    doc, _ = _load(p)
    assert all(ch.target.path == "rotation" for ch in doc.animations[0].channels)
    data2, st2 = glb_bytes(motion, GltfOptions(leaves=False))
    assert st2.n_leaves == 0 and len(data2) < len(data)


def _validator_cmd() -> list[str]:
    """node and the validator script; a skip when they are missing, or a
    failure where TREESWAY_REQUIRE_GLTF_VALIDATOR=1 (CI sets it)."""
    missing = pytest.fail if os.environ.get("TREESWAY_REQUIRE_GLTF_VALIDATOR") == "1" else pytest.skip
    node = shutil.which("node")
    if node is None:
        missing("node is not installed (the glTF validator runs on node)")
    if not (ROOT / "tools" / "node_modules" / "gltf-validator").is_dir():
        missing("gltf-validator is not installed: run `npm ci --prefix tools`")
    assert node is not None
    return [node, str(VALIDATOR)]


def test_khronos_validator_reports_no_errors(glb, glb_nodes, motion, tmp_path):
    """Skinned (default), --rig nodes, --max-joints 75 and 10 (merged joints,
    translation tracks), looped, rigid leaves."""
    cmd = _validator_cmd()
    files = [glb[0], glb_nodes[0]]
    for name, opt in (("skin", GltfOptions()), ("j75", GltfOptions(max_joints=75)), ("j10", GltfOptions(max_joints=10)),
                      ("rigid", GltfOptions(flutter_targets=0, tube_sides=5)),
                      ("nodes_rigid", GltfOptions(rig="nodes", flutter_targets=0))):
        export(motion, tmp_path / f"{name}.glb", opt)
        files.append(tmp_path / f"{name}.glb")
    sapling = bake(Scene.from_preset(preset="sapling", seed=1), 0.5, 10.0, warmup_s=0.2)
    if sapling.model.n_branch > 75:  # a tree the 75-joint budget really merges
        export(sapling, tmp_path / "sapling75.glb", GltfOptions(max_joints=75))
        files.append(tmp_path / "sapling75.glb")
    looped = tmp_path / "loop.glb"
    export(bake(_scene(), 1.0, 24.0, warmup_s=0.5, loop=True, loop_fade_s=0.5), looped)
    files.append(looped)
    proc = subprocess.run(cmd + [str(f) for f in files], capture_output=True, text=True, timeout=120)
    reports = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]
    assert len(reports) == len(files), proc.stdout + proc.stderr
    for rep in reports:
        assert rep["errors"] == 0, rep
        assert rep["warnings"] == 0, rep
    assert proc.returncode == 0


def test_meshopt_compression(motion, tmp_path, capsys, monkeypatch):
    """--compress meshopt: EXT_meshopt_compression (required), float
    positions, the names and extras kept, smaller, and the validator finds
    no errors or warnings (it cannot decode the compressed views: one info).
    Bad input is one line naming the flag, before anything is baked."""
    from treesway.export.compress import gltfpack_command

    base = ["export", "--preset", "small", "--seconds", "0.5", "--fps", "10", "--warmup", "0", "--quiet"]
    for extra, out, want in ((["--compress", "zip"], "x.glb", "--compress: got 'zip', expected one of none, meshopt"),
                             (["--compress", "meshopt"], "x.vat", "--compress: meshopt compresses .glb output only"),
                             (["--compress", "meshopt"], "x.npz", "--compress: meshopt compresses .glb output only")):
        assert main(base + extra + ["-o", str(tmp_path / out)]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith(f"treesway export: error: {want}") and "\n" not in err, err
    with monkeypatch.context() as mp:
        mp.setenv("TREESWAY_GLTFPACK", str(tmp_path / "no-such-gltfpack"))
        assert main(base + ["--compress", "meshopt", "-o", str(tmp_path / "x.glb")]) == 2
        err = capsys.readouterr().err.strip()
        assert "--compress: meshopt needs gltfpack, which is not installed (npm ci --prefix tools" in err, err
        with pytest.raises(ParameterError, match="compress: meshopt needs gltfpack"):
            export(motion, tmp_path / "y.glb", GltfOptions(compress="meshopt"))
    assert not any(tmp_path.glob("x*")) and not (tmp_path / "y.glb").exists()
    if gltfpack_command() is None:
        missing = pytest.fail if os.environ.get("TREESWAY_REQUIRE_GLTF_VALIDATOR") == "1" else pytest.skip
        missing("gltfpack is not installed: run `npm ci --prefix tools`")
    cmd = _validator_cmd()
    plain = export(motion, tmp_path / "plain.glb")
    packed = export(motion, tmp_path / "packed.glb", GltfOptions(compress="meshopt"))
    assert packed.size_bytes < plain.size_bytes
    doc, _ = _load(tmp_path / "packed.glb")
    ref, _ = _load(tmp_path / "plain.glb")
    assert "EXT_meshopt_compression" in doc.extensionsRequired
    assert "KHR_texture_transform" not in (doc.extensionsUsed or [])
    assert [n.name for n in doc.nodes if n.name] and {n.name for n in doc.nodes} == {n.name for n in ref.nodes}
    # the meshes' names too (gltfpack drops them; engines name imported meshes after them)
    assert sorted(m.name for m in doc.meshes) == sorted(m.name for m in ref.meshes) == ["small_bark", "small_leaves"]
    assert doc.scenes[0].extras["treesway"] == ref.scenes[0].extras["treesway"]
    assert [m.extras for m in doc.materials] == [m.extras for m in ref.materials]
    for mh in doc.meshes:
        assert doc.accessors[mh.primitives[0].attributes.POSITION].componentType == pygltflib.FLOAT
    proc = subprocess.run(cmd + [str(tmp_path / "packed.glb")], capture_output=True, text=True, timeout=120)
    rep = json.loads(proc.stdout.splitlines()[0])
    assert rep["errors"] == 0 and rep["warnings"] == 0 and proc.returncode == 0, rep


# ---------------------------------------------------------------------------
# loop
# ---------------------------------------------------------------------------


def test_loop_first_and_last_frames_match_and_motion_is_continuous(tmp_path):
    mo = bake(_scene(), 3.0, FPS, warmup_s=3.0, loop=True, loop_fade_s=1.0)
    assert mo.loop and mo.n_frames == 91
    ang = quat.angle_between(mo.local_quat[0], mo.local_quat[-1])
    assert ang.max() < 1e-9
    np.testing.assert_array_equal(mo.leaf_angles[0], mo.leaf_angles[-1])
    # no jump: the largest frame-to-frame step in the fade is like the steps elsewhere
    steps = quat.angle_between(mo.local_quat[1:], mo.local_quat[:-1])  # (F-1, n)
    fade = steps[-30:].max(axis=0)
    free = steps[:-30].max(axis=0)
    assert np.all(fade <= 2.5 * free + 1e-4)
    # and across the wrap (last -> second frame is the step an engine plays)
    wrap = quat.angle_between(mo.local_quat[-1], mo.local_quat[1])
    assert np.all(wrap <= 2.5 * free + 1e-4)
    # the .glb stores equal first and last keyframes
    path = tmp_path / "loop.glb"
    export(mo, path)
    doc, blob = _load(path)
    for times, values in (tr["rotation"] for tr in _node_tracks(doc, blob).values() if "rotation" in tr):
        assert times[0] == 0.0
        np.testing.assert_array_equal(values[0], values[-1])


# ---------------------------------------------------------------------------
# motion tables
# ---------------------------------------------------------------------------


def test_npz_table(motion, reference, tmp_path):
    path = tmp_path / "motion.npz"
    export(motion, path, leaf_angles=True)
    with np.load(path) as z:
        m = motion.model
        nf = motion.n_frames
        assert z["time_s"].shape == (nf,)
        assert z["local_quat_xyzw"].shape == (nf, m.n_branch, 4)
        assert z["world_rot"].shape == (nf, m.n_branch, 3, 3)
        assert z["tip_m"].shape == (nf, m.n_branch, 3)
        assert z["leaf_angles_rad"].shape == (nf, m.n_leaf, 3)
        np.testing.assert_array_equal(z["branch_parent"], m.branch_parent)
        assert json.loads(str(z["settings_json"]))["tree"] == "small"
        for k, (_, world, tip) in reference.items():
            np.testing.assert_allclose(z["tip_m"][k], tip, atol=1e-5)
            np.testing.assert_allclose(z["world_rot"][k], world[:, :3, :3], atol=1e-5)
            np.testing.assert_allclose(z["base_m"][k], world[:, :3, 3], atol=1e-5)


def test_csv_table(motion, reference, tmp_path):
    path = tmp_path / "motion.csv"
    export(motion, path)
    lines = path.read_text().splitlines()
    assert lines[0].split(",") == ["frame", "time_s", "branch", "parent", "qx", "qy", "qz", "qw",
                                   "tip_x_m", "tip_y_m", "tip_z_m"]
    n = motion.model.n_branch
    assert len(lines) == 1 + motion.n_frames * n
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    k = CHECK_FRAMES[-1]
    rows = data[data[:, 0] == k]
    np.testing.assert_allclose(rows[:, 8:11], reference[k][2], atol=1e-5)
    np.testing.assert_allclose(rows[:, 1], k / FPS, atol=1e-6)


# ---------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------


def test_cli_export_reports_size(tmp_path, capsys):
    out = tmp_path / "t.glb"
    rc = main(["export", "--preset", "small", "--seconds", "0.5", "--fps", "20", "--warmup", "0", "--loop",
               "--loop-fade", "0.2", "--quiet", "-o", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    assert f"{out.stat().st_size} bytes" in text
    assert out.read_bytes()[:4] == b"glTF"
    assert "joints: 31 (budget 256)" in text and "tip error against the full simulation" in text
    doc = pygltflib.GLTF2().load(str(out))
    assert len(doc.meshes) <= 3 and len(doc.skins) == 1 and len(doc.skins[0].joints) <= 256


@pytest.mark.parametrize("args, fragment", [
    (["-o", "{d}/x.obj"], "-o: got"),
    (["--seconds", "0", "-o", "{d}/x.glb"], "--seconds: got 0"),
    (["--seconds", "-3", "-o", "{d}/x.npz"], "--seconds: got -3"),
    (["--fps", "0", "-o", "{d}/x.glb"], "--fps: got 0"),
    (["--fps", "nan", "-o", "{d}/x.csv"], "--fps: got nan"),
    (["-o", "{d}"], "-o: got"),
    (["--loop", "--loop-fade", "5", "--seconds", "1", "-o", "{d}/x.glb"], "--loop-fade"),
    (["--loop-fade", "0.5", "--seconds", "1", "-o", "{d}/x.glb"], "--loop-fade: got 0.5 s without --loop"),
    (["-o", "{d}/.vat/"], "a name without its stem; expected NAME.vat/"),  # was a hidden folder of .glb files
    (["-o", "{d}/.glb"], "a name without its stem; expected NAME.glb"),
])
def test_cli_bad_input_is_one_line_and_leaves_nothing(tmp_path, capsys, args, fragment):
    args = [a.replace("{d}", str(tmp_path)) for a in args]
    rc = main(["export", "--preset", "small", "--warmup", "0", "--quiet", *args])
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("treesway export: error: ") and "\n" not in err
    assert fragment in err
    assert list(tmp_path.iterdir()) == []


# each option against an output it does nothing for (measured: the bytes the same with and without it)
@pytest.mark.parametrize("args, fragment", [
    (["--tube-sides", "8", "-o", "{d}/x.npz"], "--tube-sides: does nothing for a .npz table"),
    (["--no-leaves", "-o", "{d}/x.csv"], "--no-leaves: does nothing for a .csv table"),
    (["--rig", "nodes", "-o", "{d}/x.usda"], "--rig: does nothing for USD"),
    (["--rig", "skin", "-o", "{d}/x.vat/"], "--rig: does nothing for a NAME.vat/ folder"),
    (["--max-joints", "8", "--rig", "nodes", "-o", "{d}/x.glb"], "--max-joints: does nothing for a .glb with --rig"),
    (["--no-quantize", "-o", "{d}/x.usdc"], "--no-quantize: does nothing for USD"),
    (["--keyframe-tolerance", "0.01", "-o", "{d}/x.usda"], "--keyframe-tolerance: does nothing for USD"),
    (["--keyframe-tolerance", "0", "--rig", "nodes", "-o", "{d}/x.glb"], "--keyframe-tolerance: does nothing"),
    (["--flutter-targets", "2", "-o", "{d}/x.vat/"], "--flutter-targets: does nothing for a NAME.vat/"),
    (["--flutter-targets", "2", "--no-leaves", "-o", "{d}/x.glb"], "--flutter-targets: got '2' with --no-leaves"),
    (["--leaf-angles", "-o", "{d}/x.glb"], "--leaf-angles: does nothing for a skinned .glb (it is for a .npz"),
    (["--leaf-angles", "--no-leaves", "-o", "{d}/x.npz"], "--leaf-angles: asks for every leaf's angles"),
    (["--seconds", "1", "--fps", "10", "--flutter-targets", "12", "-o", "{d}/x.glb"],
     "--flutter-targets: got '12', expected at most the clip's 11 frames"),
    (["--rig", "nodes", "--target", "godot", "-o", "{d}/x.glb"], "--target: godot is for a skinned .glb"),
    (["--target", "unity", "-o", "{d}/x.usda"], "got a .usda output"),
    (["--leaf-tilt", "20", "--preset", "small-leafless", "-o", "{d}/x.glb"], "'small-leafless' has no leaves"),
])
def test_an_option_an_output_ignores_is_refused(tmp_path, capsys, args, fragment):
    args = [a.replace("{d}", str(tmp_path)) for a in args]
    rc = main(["export", "--preset", "small", "--seconds", "0.3", "--warmup", "0", "--quiet", *args])  # (a later
    err = capsys.readouterr().err.strip()  # --preset or --seconds takes over)
    assert rc == 2 and err.startswith("treesway export: error: ") and "\n" not in err, err
    assert fragment in err
    assert list(tmp_path.iterdir()) == []


def test_each_option_changes_the_outputs_it_is_allowed_for(tmp_path, capsys):
    """The other side of the table the command line checks: each option given
    for an output it is allowed for changes that output's bytes (so the
    table refuses only options that would do nothing)."""
    from treesway.cli.export import _APPLIES

    values = {"--no-leaves": [], "--tube-sides": ["8"], "--rig": ["nodes"], "--max-joints": ["8"],
              "--no-quantize": [], "--keyframe-tolerance": ["0.01"], "--flutter-targets": ["2"],
              "--leaf-angles": []}
    outputs = {"skin": ("x.glb", []), "nodes": ("x.glb", ["--rig", "nodes"]), ".vat": ("x.vat/", []),
               "usd": ("x.usda", []), ".npz": ("x.npz", [])}
    base = ["export", "--preset", "small", "--seconds", "0.5", "--fps", "10", "--warmup", "0", "--quiet"]

    def written(name: str, extra: list[str]) -> bytes:
        d = tmp_path / str(len(list(tmp_path.iterdir())))
        d.mkdir()
        assert main([*base, *extra, "-o", str(d / name)]) == 0
        return b"".join(p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file() and not p.name.startswith("."))

    checked = 0
    for kind, (name, extra) in outputs.items():
        plain = written(name, extra)
        for flag, allowed in _APPLIES.items():
            if kind not in allowed or (flag == "--rig"):
                continue  # (--rig picks between the two .glb outputs)
            assert written(name, [*extra, flag, *values[flag]]) != plain, (flag, kind)
            checked += 1
    capsys.readouterr()
    assert checked >= 15


def test_an_existing_folder_without_its_slash_gets_a_hint(tmp_path, capsys):
    (tmp_path / "out").mkdir()
    assert main(["export", "--preset", "small", "--quiet", "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert "is a folder: end it with / for a .glb per individual in it" in err and "\n" not in err
    assert list((tmp_path / "out").iterdir()) == []


def test_cli_creates_missing_folders(tmp_path, capsys):
    out = tmp_path / "new" / "deeper" / "x.npz"
    rc = main(["export", "--preset", "small", "--seconds", "0.2", "--warmup", "0", "--quiet", "-o", str(out)])
    assert rc == 0
    assert out.is_file()
    assert sorted(p.name for p in out.parent.iterdir()) == ["x.npz"]  # no probe or temporary file left
    assert f"wrote {out}" in capsys.readouterr().out


@pytest.mark.skipif(not sys.platform.startswith("linux") or not os.path.isdir("/proc/self"),
                    reason="needs Linux /proc")
def test_cli_unwritable_target_fails_before_baking(capsys):
    """/proc accepts no new files even for root (who passes os.access there):
    the error must come from a real probe, before the 10 s bake of the paper tree."""
    t0 = time.perf_counter()
    rc = main(["export", "--preset", "paper", "--seconds", "10", "--quiet", "-o", "/proc/x.glb"])
    wall = time.perf_counter() - t0
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("treesway export: error: -o: cannot create a file in '/proc' (") and "\n" not in err
    assert wall < 5.0, wall


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root can write anywhere")
def test_cli_unwritable_folder(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        rc = main(["export", "--preset", "small", "--quiet", "-o", str(ro / "x.glb")])
        assert rc == 2
        err = capsys.readouterr().err.strip()
        assert "cannot create a file in" in err and "\n" not in err
        assert list(ro.iterdir()) == []
    finally:
        ro.chmod(0o700)


def test_atomic_write_leaves_no_partial_file(tmp_path, monkeypatch):
    target = tmp_path / "x.glb"
    target.write_bytes(b"old")

    def boom(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(ParameterError, match="cannot write"):
        atomic_write_bytes(target, b"new data")
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.glb"]


def test_export_file_gets_the_usual_mode(tmp_path, motion):
    mask = os.umask(0o022)
    try:
        res = export(motion, tmp_path / "m.csv")
    finally:
        os.umask(mask)
    assert (res.path.stat().st_mode & 0o777) == 0o644


def test_command_module_is_light():
    code = ("import sys, treesway.cli.export; "
            "print(any(m in sys.modules for m in ('pygltflib', 'treesway.export.gltf', 'treesway.export.motion')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


# ---------------------------------------------------------------------------
# pieces
# ---------------------------------------------------------------------------


def test_quaternion_round_trip_and_slerp():
    rng = np.random.default_rng(1)
    q = rng.normal(size=(500, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    # include half turns and the identity, where naive formulas lose accuracy
    q[:3] = [[1, 0, 0, 0], [0, 0.6, 0.8, 0], [0, 0, 0, 1]]
    m = quat.to_matrix(q)
    back = quat.from_matrix(m)
    np.testing.assert_allclose(quat.to_matrix(back), m, atol=1e-12)
    assert quat.angle_between(back, q).max() < 1e-7
    mid = quat.slerp(q[:-1], q[1:], 0.5)
    np.testing.assert_allclose(quat.angle_between(q[:-1], mid), quat.angle_between(mid, q[1:]), atol=1e-7)


def test_paper_tree_10s_at_30fps_stays_under_50MB():
    """Export 1 s of the paper tree and extrapolate: the only parts that grow
    with the clip are the keyframes (at most 8 bytes per joint and frame for
    16-bit rotations, 12 per frame of a translation track, 4 K per leaf mesh
    and frame, 4 per frame for the times)."""
    scene = Scene.from_preset(preset="paper")
    mo = bake(scene, 1.0, 30.0, warmup_s=0.0)
    data, st = glb_bytes(mo, GltfOptions())
    doc = pygltflib.GLTF2().load_from_bytes(data)
    n_translated = sum(ch.target.path == "translation" for ch in doc.animations[0].channels)
    per_frame = 8 * sum(st.n_joints) + 12 * n_translated + 4 * st.flutter_targets * st.n_trees + 4
    size_10s = len(data) + per_frame * (301 - mo.n_frames)
    assert st.n_leaves == 16380 and st.n_joints == [256] and len(doc.meshes) == 2
    assert size_10s < 10e6, size_10s


def _from_matrix_numpy(m):
    """Shepperd's method written with numpy over leading axes (the reference
    of the compiled pass)."""
    m = np.asarray(m, np.float64)
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    tr = m00 + m11 + m22
    cand = np.stack([tr, m00, m11, m22], axis=-1)
    which = np.argmax(cand, axis=-1)
    q = np.empty(m.shape[:-2] + (4,))
    # w largest
    s = np.sqrt(np.maximum(1.0 + tr, 1e-300)) * 2.0
    qw = np.stack([(m[..., 2, 1] - m[..., 1, 2]) / s, (m[..., 0, 2] - m[..., 2, 0]) / s,
                   (m[..., 1, 0] - m[..., 0, 1]) / s, 0.25 * s], axis=-1)
    s = np.sqrt(np.maximum(1.0 + m00 - m11 - m22, 1e-300)) * 2.0
    qx = np.stack([0.25 * s, (m[..., 0, 1] + m[..., 1, 0]) / s, (m[..., 0, 2] + m[..., 2, 0]) / s,
                   (m[..., 2, 1] - m[..., 1, 2]) / s], axis=-1)
    s = np.sqrt(np.maximum(1.0 - m00 + m11 - m22, 1e-300)) * 2.0
    qy = np.stack([(m[..., 0, 1] + m[..., 1, 0]) / s, 0.25 * s, (m[..., 1, 2] + m[..., 2, 1]) / s,
                   (m[..., 0, 2] - m[..., 2, 0]) / s], axis=-1)
    s = np.sqrt(np.maximum(1.0 - m00 - m11 + m22, 1e-300)) * 2.0
    qz = np.stack([(m[..., 0, 2] + m[..., 2, 0]) / s, (m[..., 1, 2] + m[..., 2, 1]) / s, 0.25 * s,
                   (m[..., 1, 0] - m[..., 0, 1]) / s], axis=-1)
    for k, cand_q in enumerate((qw, qx, qy, qz)):
        sel = which == k
        q[sel] = cand_q[sel]
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    q[q[..., 3] < 0] *= -1.0
    return q


def test_local_quaternions_kernel_matches_from_matrix():
    """The bake's one-pass local quaternions and from_matrix against
    Shepperd's method in numpy on the local rotations: swaying branches, and
    rotations near 180 degrees about each axis (each of Shepperd's four
    cases), roots and children, leading axes kept."""
    sc = _scene()
    for _ in range(12):
        sc.advance(1 / 30)
    rot = sc.state.rot.copy()
    par = sc.model.branch_parent
    got = quat.local_quaternions(par, rot)
    local = local_rotations(sc.model, rot)
    ref = _from_matrix_numpy(local)
    np.testing.assert_allclose(got, ref, atol=1e-12)
    np.testing.assert_allclose(quat.from_matrix(local[None, :30]), ref[None, :30], atol=1e-12)  # leading axes
    # a root and three children turned by 179.9 degrees about x, y, z, and by 0
    a = np.radians(179.9)
    c, s = np.cos(a), np.sin(a)
    turns = [np.array([[1, 0, 0], [0, c, -s], [0, s, c]]), np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
             np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]), np.eye(3)]
    root = turns[1] @ turns[0]
    world = np.stack([root] + [root @ t for t in turns])
    parent = np.array([-1, 0, 0, 0, 0], np.int32)
    got = quat.local_quaternions(parent, world)
    ref = _from_matrix_numpy(np.stack([root] + turns))
    np.testing.assert_allclose(got, ref, atol=1e-12)
    np.testing.assert_allclose(quat.from_matrix(np.stack([root] + turns)), ref, atol=1e-12)
    assert (got[:, 3] >= 0).all()


def test_local_quaternions_on_threads_are_the_one_thread_bits():
    """The bake's pass over numba's threads gives the one-thread pass's
    numbers bit for bit (one row a branch), on one thread and on two."""
    from treesway import threads

    sc = _scene()
    for _ in range(5):
        sc.advance(1 / 30)
    par = np.ascontiguousarray(sc.model.branch_parent, np.int32)
    rot = np.ascontiguousarray(np.tile(sc.state.rot, (20, 1, 1)))
    one = np.empty((rot.shape[0], 4))
    quat._local_quaternions(np.tile(par, 20), rot, one)
    before = threads.get_threads()
    try:
        for n in sorted({1, threads.max_threads()}):
            threads.set_threads(n)
            got = quat.local_quaternions(np.tile(par, 20), rot)
            np.testing.assert_array_equal(got.view(np.uint64), one.view(np.uint64))
    finally:
        threads.set_threads(before)


def _slerp_numpy(a, b, t):
    t = np.asarray(t, np.float64)[..., None]
    d = np.sum(a * b, axis=-1, keepdims=True)
    b = np.where(d < 0, -b, b)
    theta = np.arccos(np.clip(np.abs(d), -1.0, 1.0))
    sin = np.sin(theta)
    small = sin < 1e-9
    safe = np.where(small, 1.0, sin)
    out = (np.where(small, 1.0 - t, np.sin((1.0 - t) * theta) / safe) * a
           + np.where(small, t, np.sin(t * theta) / safe) * b)
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def test_compiled_quaternion_helpers_match_numpy():
    """slerp, angle_between and to_matrix (compiled, rows broadcast as numpy
    does) against their plain numpy formulas: random unit quaternions, equal
    and opposite pairs (the small-angle branch, the short way), weights
    broadcast over the leading axes."""
    rng = np.random.default_rng(7)
    a = rng.normal(size=(6, 5, 4))
    a /= np.linalg.norm(a, axis=-1, keepdims=True)
    b = rng.normal(size=(6, 5, 4))
    b /= np.linalg.norm(b, axis=-1, keepdims=True)
    b[0] = a[0]  # the same rotation
    b[1] = -a[1]  # the same rotation, the other sign
    t = rng.uniform(size=(6, 1))
    np.testing.assert_allclose(quat.slerp(a, b, t), _slerp_numpy(a, b, t), atol=1e-12)
    np.testing.assert_allclose(quat.slerp(a, b, 0.3), _slerp_numpy(a, b, 0.3), atol=1e-12)
    np.testing.assert_allclose(quat.slerp(a, b, 0.0), a, atol=1e-12)  # t = 0: a itself
    ref = 2.0 * np.arccos(np.clip(np.abs(np.sum(a * b, -1)), -1.0, 1.0))
    np.testing.assert_allclose(quat.angle_between(a, b), ref, atol=1e-7)
    assert quat.angle_between(a, b).shape == (6, 5) and np.abs(quat.angle_between(a[1], b[1])).max() < 1e-7
    np.testing.assert_allclose(quat.angle_between(a, b[0]), quat.angle_between(a, np.broadcast_to(b[0], a.shape)))
    m = quat.to_matrix(3.0 * a)  # normalised first
    np.testing.assert_allclose(np.einsum("...ji,...jk->...ik", m, m), np.broadcast_to(np.eye(3), m.shape), atol=1e-12)
    np.testing.assert_allclose(quat.from_matrix(m) * np.sign(a[..., 3:]), a, atol=1e-12)


def test_npz_holds_the_leaf_angles_only_when_asked(motion, tmp_path):
    """export(motion, "x.npz") wrote every leaf's angles whatever was asked
    (12 bytes a leaf and frame); the docs say only with --leaf-angles."""
    from treesway.export.motion import BakedMotion

    export(motion, tmp_path / "plain.npz")
    with np.load(tmp_path / "plain.npz") as z:
        assert "leaf_angles_rad" not in z and "leaf_branch" not in z and "tip_m" in z
    bare = bake(Scene.from_preset("small"), seconds=0.2, fps=10, warmup_s=0.0, leaves=False)
    with pytest.raises(ParameterError, match="leaf_angles: this clip was baked without its leaves"):
        export(bare, tmp_path / "bare.npz", leaf_angles=True)
    assert not (tmp_path / "bare.npz").exists()
    # a clip that holds its angles as a table (no leaf clip: set, or joined from wind clips) writes them
    table = BakedMotion(motion.model, motion.fps, motion.local_quat, motion.leaf_angles, motion.start_time_s,
                        settings=dict(motion.settings))
    assert table.leaf_clip is None
    export(table, tmp_path / "table.npz", leaf_angles=True)
    with np.load(tmp_path / "table.npz") as z:
        np.testing.assert_array_equal(z["leaf_angles_rad"], motion.leaf_angles)
