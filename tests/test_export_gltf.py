"""Skinned glTF export: layout contract, skinning evaluated in numpy against the
simulation, closed joints in every frame, joint budget, flutter, look, wind data."""

from __future__ import annotations

import json

import numpy as np
import pytest

from treesway import geometry
from treesway.export import quat
from treesway.export.gltf import GltfOptions, glb_bytes
from treesway.export.motion import bake
from treesway.export.skin import select_joints, tree_ranges
from treesway.scene import Scene

pygltflib = pytest.importorskip("pygltflib")

FPS = 10.0
SECONDS = 1.0


def scene() -> Scene:
    return Scene.create(preset="small", seed=5)


@pytest.fixture(scope="module")
def motion():
    return bake(scene(), SECONDS, FPS, warmup_s=1.0)


@pytest.fixture(scope="module")
def files(motion, tmp_path_factory):
    """Skinned exports at the full budget and at 10 joints (merging)."""
    d = tmp_path_factory.mktemp("skin")
    out = {}
    for key, opt in (("full", GltfOptions()), ("ten", GltfOptions(max_joints=10))):
        data, st = glb_bytes(motion, opt)
        p = d / f"{key}.glb"
        p.write_bytes(data)
        out[key] = (p, st)
    return out


# ---------------------------------------------------------------------------
# reading and evaluating a glTF in numpy
# ---------------------------------------------------------------------------

def read_accessor(doc, blob: bytes, index: int) -> np.ndarray:
    acc = doc.accessors[index]
    view = doc.bufferViews[acc.bufferView]
    n_comp = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}[acc.type]
    dtype = {pygltflib.FLOAT: np.float32, pygltflib.UNSIGNED_BYTE: np.uint8, pygltflib.UNSIGNED_SHORT: np.uint16,
             pygltflib.UNSIGNED_INT: np.uint32}[acc.componentType]
    item = n_comp * np.dtype(dtype).itemsize
    stride = view.byteStride or item
    start = (view.byteOffset or 0) + (acc.byteOffset or 0)
    raw = np.frombuffer(blob, np.uint8, count=stride * (acc.count - 1) + item, offset=start)
    rows = np.lib.stride_tricks.as_strided(raw, (acc.count, item), (stride, 1))
    out = np.ascontiguousarray(rows).view(dtype).reshape(acc.count, n_comp)
    if acc.normalized:
        return out.astype(np.float64) / np.iinfo(dtype).max
    return out


def load(path):
    doc = pygltflib.GLTF2().load(str(path))
    return doc, doc.binary_blob()


def tracks(doc, blob) -> dict[int, dict[str, np.ndarray]]:
    """node -> path -> (frames, components) values (all tracks share the frame times)."""
    anim = doc.animations[0]
    out: dict[int, dict[str, np.ndarray]] = {}
    for ch in anim.channels:
        s = anim.samplers[ch.sampler]
        assert s.interpolation == "LINEAR"
        out.setdefault(ch.target.node, {})[ch.target.path] = read_accessor(doc, blob, s.output)
    return out


def node_worlds(doc, tr, k: int) -> dict[int, np.ndarray]:
    """World matrix of every node at keyframe ``k``."""
    parent = {c: i for i, n in enumerate(doc.nodes) for c in (n.children or [])}
    cache: dict[int, np.ndarray] = {}

    def world(i: int) -> np.ndarray:
        if i not in cache:
            n = doc.nodes[i]
            t = tr.get(i, {}).get("translation")
            r = tr.get(i, {}).get("rotation")
            local = np.eye(4)
            local[:3, :3] = quat.to_matrix(np.asarray(r[k] if r is not None else (n.rotation or [0, 0, 0, 1]),
                                                      np.float64))
            local[:3, 3] = t[k] if t is not None else (n.translation or [0, 0, 0])
            cache[i] = local if i not in parent else world(parent[i]) @ local
        return cache[i]

    for i in range(len(doc.nodes)):
        world(i)
    return cache


def skinned(doc, blob, node_index: int, worlds, weights: np.ndarray | None = None) -> np.ndarray:
    """World positions (V, 3) of a skinned mesh node's vertices (morph targets applied with ``weights``)."""
    node = doc.nodes[node_index]
    skin = doc.skins[node.skin]
    ibm = read_accessor(doc, blob, skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)
    mats = np.stack([worlds[j] for j in skin.joints]) @ ibm
    prim = doc.meshes[node.mesh].primitives[0]
    pos = read_accessor(doc, blob, prim.attributes.POSITION).astype(np.float64)
    if weights is not None:
        for w, t in zip(weights, prim.targets):
            acc = t["POSITION"] if isinstance(t, dict) else t.POSITION
            pos = pos + float(w) * read_accessor(doc, blob, acc)
    jj = read_accessor(doc, blob, prim.attributes.JOINTS_0).astype(int)
    ww = read_accessor(doc, blob, prim.attributes.WEIGHTS_0)
    hom = np.concatenate([pos, np.ones((len(pos), 1))], axis=1)
    out = np.zeros((len(pos), 3))
    for c in range(4):
        out += ww[:, c:c + 1] * np.einsum("vij,vj->vi", mats[jj[:, c]], hom)[:, :3]
    return out


def by_name(doc) -> dict[str, int]:
    return {n.name: i for i, n in enumerate(doc.nodes)}


# ---------------------------------------------------------------------------
# the contract
# ---------------------------------------------------------------------------


def test_one_tree_is_at_most_three_meshes_and_one_skin(files, motion):
    doc, blob = load(files["full"][0])
    assert len(doc.meshes) <= 3 and len(doc.skins) == 1
    assert len(doc.skins[0].joints) <= 256
    assert all(len(mh.primitives) == 1 for mh in doc.meshes)  # one primitive per material
    mats = {doc.materials[mh.primitives[0].material].name for mh in doc.meshes}
    assert mats == {"bark", "leaf"}
    skinned_nodes = [n for n in doc.nodes if n.mesh is not None]
    assert all(n.skin == 0 for n in skinned_nodes)
    roots = set(doc.scenes[0].nodes)
    assert all(i in roots for i, n in enumerate(doc.nodes) if n.mesh is not None)  # skinned meshes at the root
    extras = doc.scenes[0].extras["treesway"]
    assert extras["rig"] == "skin" and extras["max_joints"] == 256


def test_kept_joints_follow_the_simulation(files, motion):
    """Every joint's world transform (composed from the file's keyframes) is the
    simulated branch transform, at the full budget and with merging."""
    m = motion.model
    rot, pos, _ = motion.world()
    for key in ("full", "ten"):
        doc, blob = load(files[key][0])
        tr = tracks(doc, blob)
        names = by_name(doc)
        for k in (0, 4, motion.n_frames - 1):
            w = node_worlds(doc, tr, k)
            for b in range(m.n_branch):
                ni = names.get(f"branch_{b}")
                if ni is None:
                    continue
                ang = quat.angle_between(quat.from_matrix(w[ni][:3, :3]), quat.from_matrix(rot[k, b]))
                assert ang < 1e-4, (key, k, b, ang)
                np.testing.assert_allclose(w[ni][:3, 3], pos[k, b], atol=1e-5)


def test_full_budget_keyframes_are_the_local_rotations(files, motion):
    doc, blob = load(files["full"][0])
    tr = tracks(doc, blob)
    names = by_name(doc)
    for b in range(motion.model.n_branch):
        q = tr[names[f"branch_{b}"]]["rotation"].astype(np.float64)
        assert quat.angle_between(q, motion.local_quat[:, b]).max() < 1e-4
        assert "translation" not in tr[names[f"branch_{b}"]]  # every parent kept: fixed offsets


def _ring_gap(pos: np.ndarray, bark: geometry.BarkMesh, model) -> float:
    """Largest distance between a branch's top ring and its continuing child's
    bottom ring (vertex by vertex: they are the same polygon), m."""
    gap = 0.0
    for i, c in enumerate(bark.continuing):
        if c < 0:
            continue
        a0, a1 = bark.top_ring[i]
        b0, b1 = bark.bottom_ring[c]
        assert a1 - a0 == b1 - b0
        gap = max(gap, float(np.linalg.norm(pos[a0:a1] - pos[b0:b1], axis=1).max()))
    return gap


def test_joints_stay_closed_in_every_frame(files, motion):
    m = motion.model
    bark = geometry.bark_mesh(m)
    n_joins = int((bark.continuing >= 0).sum())
    assert n_joins > 5
    for key in ("full", "ten"):
        doc, blob = load(files[key][0])
        tr = tracks(doc, blob)
        node = by_name(doc)[f"{m.name}_bark"]
        for k in range(motion.n_frames):
            w = node_worlds(doc, tr, k)
            pos = skinned(doc, blob, node, w)
            assert _ring_gap(pos, bark, m) < 1e-5, (key, k)
    # the rings really move: the joint is closed because parent and child share it, not because nothing moves
    doc, blob = load(files["full"][0])
    tr = tracks(doc, blob)
    node = by_name(doc)[f"{m.name}_bark"]
    p0 = skinned(doc, blob, node, node_worlds(doc, tr, 0))
    p1 = skinned(doc, blob, node, node_worlds(doc, tr, motion.n_frames - 1))
    assert np.abs(p1 - p0).max() > 1e-3


def test_skinned_tips_and_the_reported_error(files, motion):
    """The tips the skinned mesh shows (the centre of each tube's top ring)
    against the simulated tips: exact at the full budget; with 10 joints the
    RMS and maximum equal the figures stored in the file."""
    m = motion.model
    bark = geometry.bark_mesh(m)
    _, _, tips = motion.world()
    for key in ("full", "ten"):
        doc, blob = load(files[key][0])
        tr = tracks(doc, blob)
        node = by_name(doc)[f"{m.name}_bark"]
        err = []
        for k in range(motion.n_frames):
            pos = skinned(doc, blob, node, node_worlds(doc, tr, k))
            centre = np.stack([pos[a:b - 1].mean(axis=0) for a, b in bark.top_ring])  # seam vertex left out
            err.append(np.linalg.norm(centre - tips[k], axis=1))
        err = np.array(err)
        rms, mx = float(np.sqrt(np.mean(err ** 2))), float(err.max())
        ex = doc.nodes[doc.scenes[0].nodes[0]].extras["treesway_joints"]
        assert ex["tip_error_rms_cm"] == pytest.approx(100 * rms, abs=2e-3)
        assert ex["tip_error_max_cm"] == pytest.approx(100 * mx, abs=2e-3)
        if key == "full":
            assert mx < 1e-5
        else:
            assert ex["n_joints"] == 10 and mx > 1e-4


def test_joint_budget_error_falls_with_the_budget(motion):
    br = tree_ranges(motion.model)[0]
    errs = [select_joints(motion, br, n).error for n in (1, 3, 6, 12, 24, br.size)]
    rms = [e.rms_m for e in errs]
    assert all(a >= b - 1e-12 for a, b in zip(rms, rms[1:]))
    assert rms[0] > 2 * rms[3] > 0 and rms[-1] < 1e-12
    sk = select_joints(motion, br, 6)
    assert 0 in sk.joints and sk.n_joints == 6  # the root is always kept
    # greedy beats keeping the 6 thickest branches (a plain baseline)
    from treesway.export.skin import merge_error, tip_bone

    m = motion.model
    thick = np.sort(np.argsort(-m.branch_radius)[:6])
    near = np.zeros(m.n_branch, np.int64)
    for b in range(m.n_branch):
        near[b] = b if b in thick or m.branch_parent[b] < 0 else near[m.branch_parent[b]]
    assert sk.error.rms_m <= merge_error(motion, br, near, tip_bone(m)).rms_m


def test_leaf_flutter_morph_targets_on_the_one_leaf_mesh(files, motion):
    """base + sum(weight * target), skinned, against the exact fluttering leaf
    corners moved by the simulated branch transforms."""
    m = motion.model
    doc, blob = load(files["full"][0])
    tr = tracks(doc, blob)
    node = by_name(doc)[f"{m.name}_leaves"]
    prim = doc.meshes[doc.nodes[node].mesh].primitives[0]
    k_targets = len(prim.targets)
    assert k_targets == GltfOptions().flutter_targets
    w = tr[node]["weights"].reshape(motion.n_frames, k_targets)
    assert np.abs(w).max() <= 1.0 + 1e-6
    rot, pos, _ = motion.world()
    leaves = np.arange(m.n_leaf)
    err2 = flutter2 = 0.0
    for k in range(motion.n_frames):
        got = skinned(doc, blob, node, node_worlds(doc, tr, k), w[k]).reshape(-1, 4, 3)
        local = geometry.leaf_positions(m, leaves, motion.leaf_angles[k].astype(np.float64))
        rest = geometry.leaf_positions(m, leaves)
        b = m.leaf_branch
        exact = pos[k, b][:, None] + np.einsum("lij,lvj->lvi", rot[k, b], local)
        still = pos[k, b][:, None] + np.einsum("lij,lvj->lvi", rot[k, b], rest)
        err2 += float(np.sum((got - exact) ** 2))
        flutter2 += float(np.sum((still - exact) ** 2))
    assert err2 < 0.2 * flutter2
    assert files["full"][1].flutter_variance_captured > 0.8


def test_bark_uvs_tangents_and_leaf_colours(files, motion):
    m = motion.model
    doc, blob = load(files["full"][0])
    names = by_name(doc)
    prim = doc.meshes[doc.nodes[names[f"{m.name}_bark"]].mesh].primitives[0]
    uv = read_accessor(doc, blob, prim.attributes.TEXCOORD_0)
    nrm = read_accessor(doc, blob, prim.attributes.NORMAL)
    tan = read_accessor(doc, blob, prim.attributes.TANGENT)
    bark = geometry.bark_mesh(m)
    for i, c in enumerate(bark.continuing):  # continuous across joints
        if c >= 0:
            a0, a1 = bark.top_ring[i]
            b0, b1 = bark.bottom_ring[c]
            np.testing.assert_allclose(uv[a0:a1], uv[b0:b1], atol=1e-6)
    assert np.all(np.abs(tan[:, 3]) == 1.0)
    np.testing.assert_allclose(np.linalg.norm(tan[:, :3], axis=1), 1.0, atol=1e-5)
    assert np.abs(np.sum(tan[:, :3] * nrm, axis=1)).max() < 1e-5
    # v grows along a tube, u around it
    i = 0
    a0, a1 = bark.bottom_ring[i]
    t0, t1 = bark.top_ring[i]
    assert uv[t0:t1, 1].mean() > uv[a0:a1, 1].mean()
    assert uv[a0, 0] == 0.0 and uv[a1 - 1, 0] == geometry.BARK_REPEAT_AROUND
    mat = {mt.name: mt for mt in doc.materials}
    assert mat["bark"].normalTexture is not None and mat["bark"].pbrMetallicRoughness.baseColorTexture is not None
    assert mat["leaf"].alphaMode == "MASK" and mat["leaf"].doubleSided
    lp = doc.meshes[doc.nodes[names[f"{m.name}_leaves"]].mesh].primitives[0]
    col = read_accessor(doc, blob, lp.attributes.COLOR_0)[:, :3].reshape(-1, 4, 3)
    assert np.all(col[:, 0] == col[:, 3])  # one colour per leaf
    assert col[:, 0].std(axis=0).min() > 0.005  # and it varies between leaves
    assert all(img.mimeType == "image/png" for img in doc.images) and len(doc.images) == 3


def test_wind_data_in_the_extras(files, motion):
    m = motion.model
    doc, _ = load(files["ten"][0])
    wind = doc.nodes[doc.scenes[0].nodes[0]].extras["treesway_wind"]
    b = wind["branch"]
    assert wind["n_branch"] == m.n_branch == len(b["pivot_m"])
    np.testing.assert_allclose(b["pivot_m"], m.branch_base, atol=1e-6)
    np.testing.assert_allclose(b["natural_frequency_hz"], m.branch_frequency_hz, rtol=1e-5)
    np.testing.assert_allclose(b["stiffness_n_m"], m.branch_stiffness, rtol=1e-5)
    np.testing.assert_allclose(b["effective_mass_kg"], m.branch_eff_mass, rtol=1e-5)
    np.testing.assert_allclose(b["damping_n_s_m"], m.branch_damping, rtol=1e-5)
    assert b["parent"] == m.branch_parent.tolist()
    assert max(b["joint"]) == 9 and b["joint"][0] == 0
    p = wind["plane"]
    assert len(p["area_m2"]) == m.n_plane
    np.testing.assert_allclose(np.linalg.norm(p["normal_world"], axis=1), 1.0, atol=1e-5)
    assert json.dumps(wind)


def test_geometry_flutter_rotation_is_the_simulation_s(motion):
    """The exporter's leaf corners under flutter = the simulation's leaf transforms."""
    sc = scene()
    sc.advance(0.3)
    m = sc.model
    mats = sc.leaf_matrices().astype(np.float64)
    ang = sc.leaf_angles()
    local = geometry.leaf_positions(m, np.arange(m.n_leaf), ang)
    st = sc.state
    world = st.pos[m.leaf_branch][:, None] + np.einsum("lij,lvj->lvi", st.rot[m.leaf_branch], local)
    corners = geometry.leaf_corners(m.leaf_length, m.leaf_width)
    sim = mats[:, None, :3, 3] + np.einsum("lij,lvj->lvi", mats[:, :3, :3], corners)
    np.testing.assert_allclose(world, sim, atol=1e-5)


# ---------------------------------------------------------------------------
# forests
# ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def forest_file(tmp_path_factory):
    """Three trees: two copies of one small tree (turned and moved) and another."""
    from treesway.generate import preset
    from treesway.model import forest

    a, b = preset("small", seed=0), preset("small", seed=1)
    model = forest([a, b, a], np.array([[0.0, 0, 0], [4, 0, 0], [0, 0, 5]]), yaw=np.array([0.0, 0.5, 1.2]))
    mo = bake(Scene(model, seed=1), 0.6, FPS, warmup_s=0.5)
    data, st = glb_bytes(mo, GltfOptions(max_joints=12))
    p = tmp_path_factory.mktemp("forest") / "forest.glb"
    p.write_bytes(data)
    return p, st, mo


def test_forest_one_skin_per_tree_and_copies_share_meshes(forest_file):
    path, st, mo = forest_file
    m = mo.model
    doc, blob = load(path)
    assert m.n_tree == 3 and m.tree_key[0] == m.tree_key[2] != m.tree_key[1]
    assert len(doc.skins) == 3 and st.n_joints == [12, 12, 12]
    assert len(doc.meshes) == 4  # bark + leaves of each distinct tree
    nodes = by_name(doc)
    assert doc.nodes[nodes["tree_0_bark"]].mesh == doc.nodes[nodes["tree_2_bark"]].mesh
    assert doc.nodes[nodes["tree_0_bark"]].mesh != doc.nodes[nodes["tree_1_bark"]].mesh
    assert doc.nodes[nodes["tree_2_leaves"]].skin == 2
    # every tree's skinned tips against its own simulated tips
    bark = geometry.bark_mesh(m)
    _, _, tips = mo.world()
    tr = tracks(doc, blob)
    rng = tree_ranges(m)
    for k, lead in ((0, 0), (1, 1), (2, 0)):  # tree 2 shows tree 0's mesh
        ex = doc.nodes[doc.scenes[0].nodes[k * 3]].extras["treesway_joints"]
        assert doc.nodes[doc.scenes[0].nodes[k * 3]].extras["treesway_tree"]["shares_mesh_with_tree"] == lead
        lo = bark.bottom_ring[rng[lead][0]][0]  # the mesh holds the lead tree's vertices, in order
        err = []
        for f in range(mo.n_frames):
            pos = skinned(doc, blob, nodes[f"tree_{k}_bark"], node_worlds(doc, tr, f))
            centre = np.stack([pos[bark.top_ring[i][0] - lo:bark.top_ring[i][1] - 1 - lo].mean(axis=0)
                               for i in rng[lead]])
            err.append(np.linalg.norm(centre - tips[f, rng[k]], axis=1))
        err = np.array(err)
        assert ex["tip_error_rms_cm"] == pytest.approx(100 * np.sqrt(np.mean(err ** 2)), abs=2e-3)
        assert ex["tip_error_max_cm"] == pytest.approx(100 * err.max(), abs=2e-3)


def test_khronos_validator_on_the_forest(forest_file):
    import subprocess

    from tests.test_export import _validator_cmd

    cmd = _validator_cmd()
    proc = subprocess.run(cmd + [str(forest_file[0])], capture_output=True, text=True, timeout=120)
    rep = json.loads(proc.stdout.splitlines()[0])
    assert rep["errors"] == 0 and rep["warnings"] == 0, rep
