"""A scene spec's cluster bake whose client never holds the forest
(:mod:`treesway.export.recipe`): the tasks carry the trees' recipe, the
workers grow them (the very sub-model the model path slices) and draw their
rows of the whole scene's noise; the files and the index are byte for byte
the model path's; the client's memory is under 1 MB a tree whatever the
clip's length."""

from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from treesway.cli import main
from treesway.export.distributed import (
    crown_discs,
    interaction_groups,
    noise_rows,
    part_of,
    scene_groups,
    take_trees,
    tile_split,
)
from treesway.export.motion import plan
from treesway.export.recipe import SpecScene, recipe_of, recipe_rows, sub_model
from treesway.export.shards import individuals, write_folder
from treesway.scene import Scene
from treesway.scene.file import build_forest, parse_scene

SECONDS, FPS, WARMUP = 0.5, 10.0, 0.2


def mixed(collisions: bool = False, method: str | None = None) -> dict:
    """Five forest trees of two presets close enough to touch, and two copies of one turned tree."""
    dyn: dict = {"collisions": collisions}
    if method is not None:
        dyn["method"] = method
    return {"seed": 3, "name": "grove", "dynamics": dyn,
            "forest": {"count": 5, "species": {"small": 1.0, "sapling": 1.0}, "min_spacing": 1.5, "seed": 2},
            "tree": [{"preset": "sapling", "tree_seed": 1, "position": [30.0, 0.0, 0.0], "yaw_deg": 20},
                     {"preset": "sapling", "tree_seed": 1, "position": [31.0, 0.5, 1.0]}]}


def both(raw: dict) -> tuple[SpecScene, Scene]:
    """The spec's scene never built (the spec path) and built whole (the model path), the same settings."""
    spec = parse_scene(raw)
    ss = SpecScene(spec)
    return ss, Scene(build_forest(spec), spec.wind_params(), ss.sim.params, seed=spec.seed)


def files(folder) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(Path(folder).rglob("*")) if p.is_file()}


def assert_same_model(a, b) -> None:
    for f in fields(b):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(y, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y), f.name
        else:
            assert x == y, f.name


@pytest.mark.parametrize("method", ["aero", "spring"])
def test_a_recipe_grows_the_sliced_sub_model_and_draws_the_scenes_noise_rows(method):
    ss, sc = both(mixed(method=method))
    assert sc.model.n_tree == ss.model.n_tree == 7
    for trees in ([0, 3], [1, 2, 6], [5, 6], list(range(7))):
        r = recipe_of(ss, trees)
        sub = sub_model(r)
        assert_same_model(sub, take_trees(sc.model, trees)[0])
        got = recipe_rows(Scene(sub, ss.wind.params, ss.sim.params, seed=ss.seed), r)
        want = noise_rows(sc, part_of(sc.model, trees))
        assert sorted(got) == sorted(want) and got  # the leaves' bank, and the spring method's own
        for path in want:
            assert all(np.array_equal(g, w) for g, w in zip(got[path], want[path])), path


def test_the_summary_stands_for_the_forest():
    ss, sc = both(mixed(collisions=True))
    s, m = ss.model, sc.model
    for name in ("tree_branch_start", "tree_leaf_start", "tree_plane_start", "tree_position", "tree_yaw"):
        assert np.array_equal(getattr(s, name), getattr(m, name)), name
    assert (s.name, s.tree_name, s.tree_key, s.n_branch, s.n_leaf) == (m.name, m.tree_name, m.tree_key, m.n_branch,
                                                                      m.n_leaf)
    for a, b in zip(crown_discs(s), crown_discs(m)):
        assert np.array_equal(a, b)
    assert ss.wind.params == sc.wind.params  # the canopy height of the whole forest
    assert scene_groups(ss) == scene_groups(sc) == interaction_groups(m) and len(scene_groups(ss)) > 1
    assert individuals(s) == individuals(m)
    assert tile_split(s, 2) == tile_split(m, 2)
    assert ss.sim.dt_max == sc.sim.dt_max and ss.sim.branch_substeps(1 / 30) == sc.sim.branch_substeps(1 / 30)
    assert all(np.array_equal(s.tree_placement(k), m.tree_placement(k)) for k in range(m.n_tree))


@pytest.mark.parametrize("collisions, method", [(False, None), (True, None), (False, "spring")])
def test_the_spec_path_writes_the_model_paths_folder(tmp_path, collisions, method):
    ss, sc = both(mixed(collisions=collisions, method=method))
    pl = plan(SECONDS, FPS, warmup_s=WARMUP)
    ref = write_folder(sc, pl, str(tmp_path / "model") + "/", n_tasks=2)
    got = write_folder(ss, pl, str(tmp_path / "spec") + "/", n_tasks=2)
    assert files(tmp_path / "spec") == files(tmp_path / "model")
    assert got.index == ref.index == json.loads((tmp_path / "spec" / "scene.json").read_text())
    assert got.ran["tasks"] == ref.ran["tasks"] and got.ran["groups"] == ref.ran["groups"]


def test_a_scene_of_one_tree_as_grown(tmp_path):
    ss, sc = both({"seed": 1, "tree": [{"preset": "small", "tree_seed": 2}]})
    assert ss.model.one_tree and ss.model.name == sc.model.name
    pl = plan(SECONDS, FPS, warmup_s=WARMUP)
    got = write_folder(ss, pl, str(tmp_path / "s") + "/")
    assert got.index == write_folder(sc, pl, str(tmp_path / "m") + "/").index
    assert files(tmp_path / "s") == files(tmp_path / "m")


def test_the_spec_path_writes_the_model_paths_usd_layers_and_textures(tmp_path):
    """-o NAME.usda: each tree's layer and the textures, whose leaf colours
    are the whole forest's (the tasks send each look's brightest leaf)."""
    pytest.importorskip("pxr")
    from treesway.export.shards import write_usd_layers

    ss, sc = both(mixed(collisions=True))
    pl = plan(SECONDS, FPS, warmup_s=WARMUP)
    for tiles in (None, 2):
        (tmp_path / f"m{tiles}").mkdir()
        (tmp_path / f"s{tiles}").mkdir()
        ref = write_usd_layers(sc, pl, tmp_path / f"m{tiles}" / "g.usda", tiles=tiles)
        got = write_usd_layers(ss, pl, tmp_path / f"s{tiles}" / "g.usda", tiles=tiles)
        assert files(tmp_path / f"s{tiles}") == files(tmp_path / f"m{tiles}"), tiles
        assert any(n.endswith(".png") and "leaf" in n for n in files(tmp_path / f"s{tiles}"))
        assert [dict(t, bytes=0) for t in got.index["trees"]] == [dict(t, bytes=0) for t in ref.index["trees"]]


def test_save_builds_the_scene_for_an_output_the_client_writes(tmp_path):
    from treesway.export.api import save

    ss, sc = both(mixed())
    save(ss, tmp_path / "s.npz", seconds=SECONDS, fps=FPS, warmup_s=WARMUP)
    save(sc, tmp_path / "m.npz", seconds=SECONDS, fps=FPS, warmup_s=WARMUP)
    assert (tmp_path / "s.npz").read_bytes() == (tmp_path / "m.npz").read_bytes()


def test_the_command_takes_the_spec_path(tmp_path, capsys, monkeypatch):
    """--scene FILE.toml -o NAME/: the forest is never built (build_forest
    refused), and the files are the model path's."""
    import treesway.cli.options as options
    import treesway.scene.file as scenefile

    scene_file = tmp_path / "grove.toml"
    scene_file.write_text('seed = 3\n[dynamics]\ncollisions = false\n[forest]\ncount = 3\n'
                          'species = { small = 1.0, sapling = 1.0 }\nmin_spacing = 2.0\n')
    args = ["export", "--scene", str(scene_file), "--seconds", "0.5", "--warmup", "0", "--fps", "10", "--quiet"]
    real = scenefile.build_forest

    def refused(*a, **k):
        raise AssertionError("the client built the forest")

    monkeypatch.setattr(scenefile, "build_forest", refused)
    assert main([*args, "-o", str(tmp_path / "spec") + "/"]) == 0
    out = capsys.readouterr().out
    assert "3 .glb files (one per individual) and scene.json" in out and "grove" in out
    monkeypatch.setattr(scenefile, "build_forest", real)
    monkeypatch.setattr(options, "spec_scene_from_args", lambda *a, **k: None)  # the model path
    assert main([*args, "-o", str(tmp_path / "model") + "/"]) == 0
    assert capsys.readouterr().out.replace("model", "spec").split(" in ")[0] == out.replace("model", "spec").split(
        " in ")[0]
    assert files(tmp_path / "spec") == files(tmp_path / "model")


# ---------------------------------------------------------------------------
# the client's memory, on a local Dask cluster
# ---------------------------------------------------------------------------

LEAFY = {"leaves_per_terminal": 200}
"""Saplings of 9600 leaves: about 1.1 MB of model a tree, so the model path's
slices alone hold over 1 MB a tree."""
N_LEAFY = 8


def leafy() -> dict:
    return {"dynamics": {"collisions": False},
            "tree": [{"preset": "sapling", "tree_seed": k, "position": [10.0 * k, 0.0, 0.0], "params": LEAFY}
                     for k in range(N_LEAFY)]}


@pytest.fixture(scope="module")
def one_worker():
    pytest.importorskip("distributed")
    from treesway.export.distributed import open_client

    client, cl = open_client(1)
    yield client
    client.close()
    cl.close()


def client_peak(make, pl, out, client) -> tuple[int, object]:
    """The client's tracemalloc peak over making the scene (``make``) and its bake, bytes."""
    import gc
    import tracemalloc

    gc.collect()
    tracemalloc.start()
    try:
        scene = make()
        res = write_folder(scene, pl, out, client=client)
        return tracemalloc.get_traced_memory()[1], res
    finally:
        tracemalloc.stop()


def test_the_clients_memory_is_under_1_mb_a_tree_whatever_the_clip(one_worker, tmp_path):
    spec = parse_scene(leafy())
    n = N_LEAFY
    write_folder(SpecScene(parse_scene(mixed())), plan(0.2, FPS, warmup_s=0.0), str(tmp_path / "warm") + "/",
                 client=one_worker)  # the worker's kernels loaded
    peaks = {}
    for secs in (0.3, 1.2):
        pl = plan(secs, FPS, warmup_s=0.0)
        peaks[secs], res = client_peak(lambda: SpecScene(spec), pl, str(tmp_path / f"spec{secs}") + "/", one_worker)
        assert res.ran["bytes_received"] < 2000 * n
    assert max(peaks.values()) < 1e6 * n, peaks  # the goal: under 1 MB a tree, the scene's summing up included
    assert abs(peaks[1.2] - peaks[0.3]) < 0.05 * peaks[0.3], peaks  # and not with the clip's length
    # a real check: the model path's client holds more, even with its scene built before the count starts
    pl = plan(0.3, FPS, warmup_s=0.0)
    sc = Scene(build_forest(spec), spec.wind_params(), SpecScene(spec).sim.params, seed=spec.seed)
    model_peak, _ = client_peak(lambda: sc, pl, str(tmp_path / "model") + "/", one_worker)
    assert model_peak > 1e6 * n, model_peak
    assert files(tmp_path / "model") == files(tmp_path / "spec0.3")
    # the trees summed up on the workers: the client grows none, its peak is the summary and the bake's messages
    worker_peak, _ = client_peak(lambda: SpecScene(spec, client=one_worker), pl, str(tmp_path / "w") + "/",
                                 one_worker)
    assert worker_peak < 0.5 * peaks[0.3], (worker_peak, peaks)
    assert files(tmp_path / "w") == files(tmp_path / "spec0.3")


def test_the_workers_sum_up_the_trees_as_the_client_does(one_worker):
    spec = parse_scene(mixed(collisions=True))
    here, there = SpecScene(spec).model, SpecScene(spec, client=one_worker).model
    for f in fields(here):
        a, b = getattr(here, f.name), getattr(there, f.name)
        assert (np.array_equal(a, b) and a.dtype == b.dtype) if isinstance(a, np.ndarray) else a == b, f.name


def test_tree_files_on_the_spec_path(tmp_path):
    """A scene's tree files (one scaled) are grown by the workers from the file as the client reads it."""
    y = Path(__file__).resolve().parents[2] / "examples" / "y-tree.json"
    ss, sc = both({"seed": 2, "dynamics": {"collisions": False},
                   "tree": [{"file": str(y), "position": [0.0, 0.0, 0.0]},
                            {"file": str(y), "position": [6.0, 0.0, 0.0], "yaw_deg": 40, "scale": 1.5},
                            {"preset": "small", "tree_seed": 4, "position": [0.0, 0.0, 7.0]}]})
    pl = plan(SECONDS, FPS, warmup_s=WARMUP)
    got = write_folder(ss, pl, str(tmp_path / "s") + "/")
    assert got.index == write_folder(sc, pl, str(tmp_path / "m") + "/").index
    assert files(tmp_path / "s") == files(tmp_path / "m")


def test_a_tree_file_of_two_trees_is_built_whole(tmp_path, capsys):
    from treesway.export.recipe import NotSummarized
    from treesway.model import forest
    from treesway.trees.presets import make_tree
    from treesway.trees.treefile import save_tree

    a = make_tree("small", seed=1)
    save_tree(forest([a, a], np.array([[0.0, 0, 0], [5.0, 0, 0]])), tmp_path / "pair.json")
    (tmp_path / "pair.toml").write_text('[dynamics]\ncollisions = false\n[[tree]]\nfile = "pair.json"\n')
    with pytest.raises(NotSummarized):
        SpecScene(parse_scene({"tree": [{"file": str(tmp_path / "pair.json")}]}))
    assert main(["export", "--scene", str(tmp_path / "pair.toml"), "--seconds", "0.3", "--warmup", "0", "--quiet",
                 "-o", str(tmp_path / "out") + "/"]) == 0, capsys.readouterr().err
    assert json.loads((tmp_path / "out" / "scene.json").read_text())["trees"][1]["index"] == 1
