"""``-o NAME/``: the bake's tasks write one .glb per individual, the client
only scene.json. The files equal a single-process export of the same trees,
for any number of workers and tasks; the client receives a few hundred bytes
a tree whatever the clip's length; bad output names are one line and leave
nothing; a failed bake leaves the folder as it was."""

from __future__ import annotations

import json

import numpy as np
import pytest

from treesway.cli import main
from treesway.dynamics import DynamicsParams
from treesway.export.distributed import DistributedBakeError
from treesway.export.glb import glb_bytes
from treesway.export.motion import bake, plan
from treesway.export.options import GltfOptions
from treesway.export.shards import (
    FOREST_MARKER,
    individual_name,
    individuals,
    merge_individuals,
    sub_motion,
    write_folder,
)
from treesway.model import forest
from treesway.scene import Scene
from treesway.trees.presets import make_tree

SECONDS, FPS, WARMUP = 1.0, 10.0, 0.3


@pytest.fixture(scope="module")
def model():
    """Five small trees 8 m apart, two individuals with copies (0, 2, 4 and 1, 3)... and a third, turned."""
    a, b, c = make_tree("small", seed=1), make_tree("small", seed=2), make_tree("small", seed=3)
    pos = np.array([[0.0, 0, 0], [8.0, 0, 0], [16.0, 0, 0], [0.0, 0, 8.0], [8.0, 0, 8.0], [16.0, 0, 8.0]])
    return forest([a, b, a, b, a, c], pos, yaw=np.linspace(0.0, 2.5, 6), name="grove")


def scene(m):
    return Scene(m, dynamics=DynamicsParams(collisions=False), seed=4)


def files(folder) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def here(model, tmp_path_factory):
    """The folder baked in this process (the tasks one after another)."""
    out = tmp_path_factory.mktemp("here") / "grove"
    res = write_folder(scene(model), plan(SECONDS, FPS, warmup_s=WARMUP), str(out) + "/")
    return out, res


def test_each_file_is_the_single_process_export_of_its_trees(model, here):
    out, res = here
    indiv = individuals(model)
    assert indiv == [[0, 2, 4], [1, 3], [5]]
    ref = bake(scene(model), SECONDS, FPS, warmup_s=WARMUP)
    opt = GltfOptions().for_model(model)  # the forest's budget: 128 joints a tree, a lone tree's file too
    got = files(out)
    assert sorted(got) == sorted([FOREST_MARKER, "scene.json", "individual_0.glb", "individual_1.glb",
                                  "individual_2.glb"])
    for g, trees in enumerate(indiv):
        data, _ = glb_bytes(sub_motion(ref, trees, individual_name(model, trees, g)), opt)
        assert got[f"individual_{g}.glb"] == data, g
    idx = json.loads(got["scene.json"])
    # a lone tree's file is named after it, so the files import into an engine as objects of their own names
    # (every file's root was the forest's name); the node named in scene.json is in its file
    import pygltflib

    for t in idx["trees"]:
        g = pygltflib.GLTF2.load_from_bytes(got[t["file"]])
        assert t["node"] in [n.name for n in g.nodes], t
    lone = idx["trees"][5]
    assert lone["node"] == f"{model.tree_name[5]}_2" != model.name
    assert {m.name for m in pygltflib.GLTF2.load_from_bytes(got["individual_2.glb"]).meshes} >= {
        f"{lone['node']}_bark"}
    assert idx == res.index
    assert idx["format"] == "treesway-forest" and idx["clip"]["n_frames"] == 11 and idx["clip"]["fps"] == FPS
    assert idx["clip"]["start_time_s"] == ref.start_time_s
    for k, t in enumerate(idx["trees"]):
        assert t["index"] == k and k in indiv[t["individual"]]
        assert t["file"] == f"individual_{t['individual']}.glb"
        np.testing.assert_allclose(t["placement"], model.tree_placement(k), atol=1e-8)
    assert [i["trees"] for i in idx["individuals"]] == indiv
    assert sum(i["bytes"] for i in idx["individuals"]) == res.size_bytes


def test_any_number_of_tasks_writes_the_same_files(model, here, tmp_path):
    out, _ = here
    for n in (1, 2):
        res = write_folder(scene(model), plan(SECONDS, FPS, warmup_s=WARMUP), str(tmp_path / f"t{n}") + "/",
                           n_tasks=n)
        assert res.ran["tasks"] == n
        assert files(tmp_path / f"t{n}") == files(out)


def test_copies_of_an_individual_go_to_one_task():
    assert merge_individuals([[0], [1], [2], [3]], [[0, 3], [1], [2]], 4) == [[0, 3], [1], [2]]
    assert merge_individuals([[0, 1], [2], [3]], [[1, 2], [0], [3]], 4) == [[0, 1, 2], [3]]


def test_the_client_receives_a_few_hundred_bytes_a_tree_whatever_the_clip(model, tmp_path):
    got = {}
    for secs in (0.5, 2.0):
        res = write_folder(scene(model), plan(secs, FPS, warmup_s=WARMUP), str(tmp_path / f"s{secs}") + "/")
        got[secs] = res.ran["bytes_received"]
    assert got[2.0] < 2000 * model.n_tree, got  # the goal: under 1 MB a tree
    assert abs(got[2.0] - got[0.5]) < 200, got  # the same whatever the clip's length


def test_a_failed_bake_leaves_the_folder_as_it_was(model, here, tmp_path, monkeypatch):
    import shutil

    import treesway.export.shards as shards

    out = tmp_path / "grove"
    shutil.copytree(here[0], out)
    before = files(out)
    real = shards.write_shards
    calls = []

    def fail_second(task):
        calls.append(1)
        if len(calls) == 2:
            raise FloatingPointError("state went non-finite")
        return real(task)

    monkeypatch.setattr(shards, "write_shards", fail_second)
    with pytest.raises(DistributedBakeError, match="failed: FloatingPointError"):
        write_folder(scene(model), plan(SECONDS, FPS, warmup_s=WARMUP), str(out) + "/", n_tasks=2)
    assert files(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["grove"]  # no staging folder left


@pytest.mark.parametrize("make, args, message", [
    (None, ["-o", "{d}/forest.glb/"], "a folder name with the extension '.glb'"),
    ("file", ["-o", "{d}/taken/"], "which is a file"),
    ("foreign", ["-o", "{d}/taken/"], "treesway did not write"),
    (None, ["--rig", "nodes", "-o", "{d}/f/"], "skinned rig and no compression"),
    (None, ["--winds", "calm", "-o", "{d}/f/"], "expected a .glb file with --winds"),
])
def test_bad_folder_outputs_are_one_line_and_leave_nothing(tmp_path, capsys, make, args, message):
    if make == "file":
        (tmp_path / "taken").write_text("x")
    elif make == "foreign":
        (tmp_path / "taken").mkdir()
        (tmp_path / "taken" / "mine.txt").write_text("x")
    before = sorted(p.name for p in tmp_path.rglob("*"))
    code = main(["export", "--forest", "2", "--preset", "small", "--seconds", "0.5", "--warmup", "0", "--quiet",
                 *[a.format(d=tmp_path) for a in args]])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("treesway export: error: ") and message in err[0], err
    assert sorted(p.name for p in tmp_path.rglob("*")) == before


def test_the_command_writes_the_folder(tmp_path, capsys):
    out = tmp_path / "f"
    code = main(["export", "--forest", "2", "--preset", "small", "--seconds", "0.5", "--warmup", "0",
                 "--collisions", "off", "--quiet", "-o", str(out) + "/"])
    text = capsys.readouterr().out
    assert code == 0, text
    assert "2 .glb files (one per individual) and scene.json" in text and "the client received" in text
    assert sorted(p.name for p in out.iterdir()) == [FOREST_MARKER, "individual_0.glb", "individual_1.glb",
                                                     "scene.json"]
    assert main(["export", "--forest", "2", "--preset", "small", "--seconds", "0.5", "--warmup", "0",
                 "--collisions", "off", "-o", str(out) + "/"]) == 0  # its own folder: replaced
    # without --quiet it says how it split the scene first, as the distributed bake of one file does
    err = capsys.readouterr().err
    assert "export: baking 2 trees on 1 worker: 2 groups that cannot touch (largest 1)" in err, err


# ---------------------------------------------------------------------------
# on a local Dask cluster
# ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def cluster():
    pytest.importorskip("distributed")
    from treesway.export.distributed import open_client

    client, cl = open_client(2)
    yield client
    client.close()
    cl.close()


def test_two_workers_write_the_same_files(model, here, cluster, tmp_path):
    res = write_folder(scene(model), plan(SECONDS, FPS, warmup_s=WARMUP), str(tmp_path / "two") + "/", client=cluster)
    assert files(tmp_path / "two") == files(here[0])
    assert res.ran["bytes_received"] < 2000 * model.n_tree


def _textures_resolve(stage) -> int:
    """How many texture files the stage's shaders name; fails on one that does not resolve."""
    from pxr import Usd, UsdShade

    n = 0
    for prim in Usd.PrimRange.Stage(stage, Usd.TraverseInstanceProxies(Usd.PrimAllPrimsPredicate)):
        if prim.IsA(UsdShade.Shader):
            inp = UsdShade.Shader(prim).GetInput("file")
            if inp:
                asset = inp.Get()
                assert asset.resolvedPath, (prim.GetPath(), asset.path)
                n += 1
    return n


def test_a_usd_stage_of_one_layer_per_tree(model, cluster, tmp_path):
    """-o NAME.usda on a cluster: the workers write each tree's layer (the
    single-process USD of that tree, byte for byte; the same in this
    process), the stage holds them as payloads and composes every tree's
    animation; the textures are written once and resolve from every layer."""
    pytest.importorskip("pxr")
    from pxr import Usd, UsdSkel

    from treesway.export.shards import write_usd_layers
    from treesway.export.usd import write_usd

    pl = plan(SECONDS, FPS, warmup_s=WARMUP)
    res = write_usd_layers(scene(model), pl, tmp_path / "grove.usda", client=cluster)
    assert res.ran["bytes_received"] < 2000 * model.n_tree
    here = write_usd_layers(scene(model), pl, tmp_path / "here.usda")
    ref = bake(scene(model), SECONDS, FPS, warmup_s=WARMUP)
    opt = GltfOptions().for_model(model)
    own = tmp_path / "own"
    own.mkdir()
    for k in range(model.n_tree):
        for name in ("grove", "here"):
            write_usd(sub_motion(ref, [k]), own / f"tree_{k}.usdc", opt, textures_at=f"../{name}_usda_textures")
            layer = (tmp_path / f"{name}_usda_trees" / f"tree_{k}.usdc").read_bytes()
            assert layer == (own / f"tree_{k}.usdc").read_bytes(), (name, k)
    assert [dict(t, bytes=0) for t in here.index["trees"]] == [dict(t, bytes=0) for t in res.index["trees"]]
    stage = Usd.Stage.Open(str(tmp_path / "grove.usda"))
    anims = [p for p in stage.Traverse() if p.IsA(UsdSkel.Animation)]
    assert len(anims) == model.n_tree
    assert _textures_resolve(stage) >= 3 * model.n_tree
    assert stage.GetTimeCodesPerSecond() == FPS and stage.GetEndTimeCode() == 10


def test_the_command_writes_a_layered_stage_on_a_cluster(cluster, tmp_path, capsys):
    pytest.importorskip("pxr")
    foreign = tmp_path / "f_usda_trees"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    args = ["export", "--forest", "2", "--preset", "small", "--seconds", "0.5", "--warmup", "0", "--quiet",
            "--scheduler", cluster.scheduler.address, "-o", str(tmp_path / "f.usda")]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "treesway did not write" in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f_usda_trees"]
    (foreign / "notes.txt").unlink()
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "2 tree layers (payloads)" in out and "the client received" in out
    assert sorted(p.name for p in (tmp_path / "f_usda_trees").iterdir()) == [".treesway-usd-trees", "tree_0.usdc",
                                                                              "tree_1.usdc"]


def test_a_failed_layered_bake_writes_nothing(model, tmp_path, monkeypatch):
    pytest.importorskip("pxr")
    import treesway.export.shards as shards

    real = shards.write_usd_shards
    calls = []

    def fail_second(task):
        calls.append(1)
        if len(calls) == 2:
            raise FloatingPointError("state went non-finite")
        return real(task)

    monkeypatch.setattr(shards, "write_usd_shards", fail_second)
    with pytest.raises(DistributedBakeError, match="failed: FloatingPointError"):
        shards.write_usd_layers(scene(model), plan(SECONDS, FPS, warmup_s=WARMUP), tmp_path / "g.usda", n_tasks=2)
    assert list(tmp_path.iterdir()) == []
