"""The distributed bake (treesway export --workers / --scheduler): the split
into trees that cannot touch, sub-models sliced from the scene, the full
scene's noise, a local Dask cluster, a worker killed mid-bake, one-line
failures with nothing written."""

from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest

from treesway.cli import main
from treesway.export.distributed import (
    DistributedBakeError,
    distributed_bake,
    interaction_groups,
    noise_banks,
    pack,
    take_trees,
)
from treesway.export.motion import bake, plan
from treesway.model import forest
from treesway.scene import Scene
from treesway.scene.file import build_forest, forest_spec
from treesway.trees.presets import make_tree as preset

SECONDS, FPS, WARMUP = 1.0, 30.0, 0.5

def small_forest(n: int = 4):
    return build_forest(forest_spec(n, "small", seed=0))


def test_interaction_groups_join_trees_whose_crowns_can_touch():
    a = preset("small", seed=0)
    # two trees 1 m apart (crowns overlap), one 40 m away, two more touching each other only
    model = forest([a] * 5, np.array([[0.0, 0, 0], [1.0, 0, 0], [40.0, 0, 0], [0.0, 0, 60.0], [0.5, 0, 60.8]]))
    groups = interaction_groups(model)
    assert groups == [[0, 1], [2], [3, 4]]
    # a chain: 0 touches 1, 1 touches 2, 0 and 2 apart -> one group
    from treesway.export.distributed import crown_discs

    step = 1.5 * crown_discs(a)[1][0]
    chain = forest([a] * 3, np.array([[0.0, 0, 0], [step, 0, 0], [2 * step, 0, 0]]))
    c, r = crown_discs(chain)
    assert np.linalg.norm(c[0] - c[2]) > r[0] + r[2] and np.linalg.norm(c[0] - c[1]) < r[0] + r[1]
    assert interaction_groups(chain) == [[0, 1, 2]]


def test_scene_groups_follow_the_dynamics_contacts():
    """With branch-branch contact (DynamicsParams.collisions) trees whose crowns
    can touch stay together; without, every tree is its own group."""
    from types import SimpleNamespace

    from treesway.export.distributed import scene_groups

    a = preset("small", seed=0)
    model = forest([a] * 3, np.array([[0.0, 0, 0], [1.0, 0, 0], [40.0, 0, 0]]))
    with_contact = SimpleNamespace(model=model, sim=SimpleNamespace(params=SimpleNamespace(collisions=True)))
    assert scene_groups(with_contact) == [[0, 1], [2]]
    without = SimpleNamespace(model=model, sim=SimpleNamespace(params=SimpleNamespace(collisions=False)))
    assert scene_groups(without) == [[0], [1], [2]]
    assert scene_groups(Scene(model)) == ([[0, 1], [2]] if getattr(Scene(model).sim.params, "collisions", False)
                                          else [[0], [1], [2]])


def test_pack_balances_and_never_leaves_a_tree_alone():
    sizes = np.array([10, 10, 10, 10, 40])
    tasks = pack([[0], [1], [2], [3], [4]], sizes, 4)
    assert sorted(k for t in tasks for k in t) == [0, 1, 2, 3, 4]
    assert all(len(t) >= 2 for t in tasks)
    assert pack([[0]], np.array([5]), 4) == [[0]]  # one tree: one task


def test_take_trees_slices_the_scene_bit_for_bit():
    m = small_forest(3)
    sub, part = take_trees(m, [2, 0])
    assert sub.n_tree == 2 and list(part.trees) == [0, 2]
    np.testing.assert_array_equal(sub.branch_base, m.branch_base[part.branches])
    np.testing.assert_array_equal(sub.leaf_rot, m.leaf_rot[part.leaves])
    np.testing.assert_array_equal(sub.branch_stiffness, m.branch_stiffness[part.branches])
    assert sub.tree_key == (m.tree_key[0], m.tree_key[2])
    # parents, leaves and planes point at the same branches as in the scene
    par = sub.branch_parent
    np.testing.assert_array_equal(np.where(par >= 0, part.branches[np.maximum(par, 0)], -1),
                                  m.branch_parent[part.branches])
    np.testing.assert_array_equal(part.branches[sub.leaf_branch], m.leaf_branch[part.leaves])
    np.testing.assert_array_equal(part.branches[sub.plane_branch], m.plane_branch[part.planes])
    assert np.all(np.diff(np.asarray(sub.tree_branch_start)) == np.diff(np.asarray(m.tree_branch_start))[[0, 2]])


def test_take_trees_of_a_reduced_skeleton_slices_its_lumped_twigs():
    """A reduced skeleton (motion LOD) carries its pruned twigs' wood per
    branch (``model.lump``): the trees taken keep their own rows of it."""
    from treesway.trees.lod import reduce

    full = small_forest(3)
    red = reduce(full, 1).model
    assert red.lump is not None and red.n_branch < full.n_branch
    sub, part = take_trees(red, [2, 0])
    assert sub.lump is not None
    for name in ("mass", "first", "second", "wood_area"):
        np.testing.assert_array_equal(getattr(sub.lump, name), getattr(red.lump, name)[part.branches])
    assert sub.lump.mass.shape == (sub.n_branch,)


def test_one_task_of_every_tree_is_the_single_process_bake():
    """The plumbing (sub-model, the scene's noise rows, assembly, settings):
    the whole scene as one task gives the single-process clip bit for bit."""
    m = small_forest(3)
    ref = bake(Scene(m, seed=3), SECONDS, FPS, warmup_s=WARMUP)
    pl = plan(SECONDS, FPS, warmup_s=WARMUP)
    sc = Scene(m, seed=3)
    assert {"leaves.noise"} <= set(noise_banks(sc))
    got, info = distributed_bake(sc, pl, None, groups=[[0, 1, 2]])
    assert info["tasks"] == 1
    np.testing.assert_array_equal(got.local_quat, ref.local_quat)
    np.testing.assert_array_equal(got.leaf_angles, ref.leaf_angles)
    assert got.settings == ref.settings and got.start_time_s == ref.start_time_s and got.fps == ref.fps


def test_a_failed_task_is_one_error_naming_its_trees(monkeypatch):
    import treesway.export.distributed as dist

    def broken(task):
        raise FloatingPointError("state went non-finite")

    monkeypatch.setattr(dist, "bake_group", broken)
    m = small_forest(2)
    with pytest.raises(DistributedBakeError, match=r"the bake of trees 0\.\.1 failed: FloatingPointError: state"):
        distributed_bake(Scene(m), plan(SECONDS, FPS, warmup_s=WARMUP), None)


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


def test_two_workers_bake_the_single_process_file(cluster, tmp_path, capsys):
    """treesway export --workers 2 writes the same bytes as without."""
    args = ["export", "--forest", "4", "--preset", "small", "--seconds", "1", "--warmup", "0.5", "--quiet"]
    assert main(args + ["-o", str(tmp_path / "one.glb")]) == 0
    assert main(args + ["--workers", "2", "-o", str(tmp_path / "two.glb")]) == 0
    out = capsys.readouterr().out
    assert "baked on 2 Dask workers: 4 trees" in out
    assert (tmp_path / "two.glb").read_bytes() == (tmp_path / "one.glb").read_bytes()


def test_the_cluster_bake_is_the_single_process_bake(cluster):
    m = small_forest(4)
    ref = bake(Scene(m, seed=1), SECONDS, FPS, warmup_s=WARMUP)
    got, info = distributed_bake(Scene(m, seed=1), plan(SECONDS, FPS, warmup_s=WARMUP), cluster)
    assert info["groups"] == 4 and info["tasks"] == 2
    np.testing.assert_array_equal(got.local_quat, ref.local_quat)
    np.testing.assert_array_equal(got.leaf_angles, ref.leaf_angles)


def test_a_killed_worker_has_its_trees_redone(cluster):
    """A worker process killed (SIGKILL) while it holds tasks: Dask gives them
    to a worker again and the clip is the one of an undisturbed cluster bake."""
    m = small_forest(4)
    pl = plan(2.0, FPS, warmup_s=WARMUP)
    calm, _ = distributed_bake(Scene(m, seed=4), pl, cluster)
    killed = {}

    def kill_one(futures):
        pids = cluster.run(os.getpid)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            busy = {w: keys for w, keys in cluster.processing().items() if keys}
            if busy:
                worker, keys = next(iter(busy.items()))
                os.kill(pids[worker], signal.SIGKILL)
                killed.update(worker=worker, keys=list(keys), pid=pids[worker])
                return
            time.sleep(0.005)

    got, info = distributed_bake(Scene(m, seed=4), pl, cluster, on_submitted=kill_one)
    assert killed, "no worker held a task to kill"
    with pytest.raises(ProcessLookupError):
        os.kill(killed["pid"], 0)  # it is gone: its tasks were redone elsewhere (or on its restart)
    np.testing.assert_array_equal(got.local_quat, calm.local_quat)
    np.testing.assert_array_equal(got.leaf_angles, calm.leaf_angles)
    deadline = time.monotonic() + 60
    while len(cluster.scheduler_info()["workers"]) < 2 and time.monotonic() < deadline:
        time.sleep(0.2)  # the nanny restarts it: leave the cluster as it was for the other tests


def test_a_failed_tree_on_the_cluster_is_one_line_and_no_file(cluster, tmp_path, capsys, monkeypatch):
    """The worker's exception (here: noise rows of the wrong size) stops the
    bake: one line, exit status 3, nothing written."""
    import treesway.export.distributed as dist

    real = dist.noise_rows

    def wrong(scene, part):
        return {k: (i[:-1], o[:-1]) for k, (i, o) in real(scene, part).items()}

    monkeypatch.setattr(dist, "noise_rows", wrong)
    m = small_forest(2)
    with pytest.raises(DistributedBakeError, match="noise bank"):
        distributed_bake(Scene(m), plan(SECONDS, FPS, warmup_s=WARMUP), cluster)
    out = tmp_path / "f.glb"
    code = main(["export", "--forest", "2", "--preset", "small", "--seconds", "1", "--quiet",
                 "--scheduler", cluster.scheduler.address, "-o", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 3 and len(err) == 1 and err[0].startswith("treesway export: error: the bake of trees 0..1 failed")
    assert not out.exists() and not list(tmp_path.iterdir())


def test_an_unreachable_scheduler_is_one_line_and_no_file(tmp_path, capsys):
    pytest.importorskip("distributed")
    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "f.glb"
    code = main(["export", "--preset", "small", "--seconds", "1", "--scheduler", f"tcp://127.0.0.1:{port}",
                 "-o", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert err[0].startswith(f"treesway export: error: --scheduler: cannot reach a Dask scheduler at 'tcp://127.0.0.1:{port}'")
    assert not out.exists()


def test_workers_flag_checks(tmp_path, capsys):
    for args, frag in ((["--workers", "0"], "--workers: got 0, expected an integer >= 1"),
                       (["--workers", "2", "--scheduler", "tcp://x:1"], "not allowed with argument")):
        with pytest.raises(SystemExit) if "allowed" in frag else _no_raise():
            code = main(["export", "--preset", "small", *args, "-o", str(tmp_path / "x.glb")])
            assert code == 2
        assert frag in capsys.readouterr().err
    assert not (tmp_path / "x.glb").exists()


class _no_raise:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


# ---------------------------------------------------------------------------
# spatial tiles (--tiles): a forest whose crowns interlock, over several tasks
# ---------------------------------------------------------------------------


def _touching(a, n: int, step: float, x0: float = 0.0):
    """``n`` copies of ``a`` in a row along X, ``step`` m apart, from ``x0``."""
    return np.array([[x0 + k * step, 0.0, 0.0] for k in range(n)])


def test_tile_split_gives_each_tree_one_tile_and_its_neighbours_as_halo():
    from treesway.export.distributed import tile_split, touching_pairs

    a = preset("small", seed=0)
    grid = np.array([[1.0 * (k % 6), 0.0, 1.0 * (k // 6)] for k in range(24)])  # 6 x 4, crowns interlock
    m = forest([a] * 24, grid)
    pairs = touching_pairs(m)
    assert len(pairs) > 24
    nb = {k: set() for k in range(m.n_tree)}
    for i, j in pairs.tolist():
        nb[i].add(j)
        nb[j].add(i)
    for n_tiles in (1, 2, 3, 4, 7):
        for halo in (0, 1, 2):
            cut = tile_split(m, n_tiles, halo)
            own = sorted(k for t in cut for k in t.own)
            assert own == list(range(24)) and len(cut) == min(n_tiles, 12)
            assert all(len(t.own) >= 2 for t in cut)
            for t in cut:
                ring, seen = set(t.own), set(t.own)
                for _ in range(halo):
                    ring = {w for v in ring for w in nb[v]} - seen
                    seen |= ring
                assert t.halo == sorted(seen - set(t.own))
            sizes = [len(t.own) for t in cut]  # equal trees: equal shares within one tree a cut
            assert max(sizes) - min(sizes) <= max(2, len(cut) // 2)
    assert tile_split(m, 4, 1, collisions=False)[0].halo == []  # no contact: trees never act on each other
    assert tile_split(m, 3, 1) == tile_split(m, 3, 1)  # the same cut every time


def test_tiles_that_no_crown_crosses_bake_exactly():
    """Two stands 60 m apart, each of crowns that touch: two tiles are the two
    stands, and the bake is the single-process bake bit for bit."""
    a = preset("small", seed=0)
    m = forest([a] * 6, np.concatenate([_touching(a, 3, 1.0), _touching(a, 3, 1.0, x0=60.0)]))
    assert interaction_groups(m) == [[0, 1, 2], [3, 4, 5]]
    ref = bake(Scene(m, seed=2), SECONDS, FPS, warmup_s=WARMUP)
    got, info = distributed_bake(Scene(m, seed=2), plan(SECONDS, FPS, warmup_s=WARMUP), None, tiles=2)
    assert info["tiles"] == 2 and info["halo_trees"] == 0
    np.testing.assert_array_equal(got.local_quat, ref.local_quat)
    np.testing.assert_array_equal(got.leaf_angles, ref.leaf_angles)


def test_tiles_across_touching_crowns_differ_at_the_edge_and_a_whole_halo_is_exact():
    """A row of touching crowns cut in two: without a halo the trees at the
    cut move differently from the whole forest (their neighbours across it
    are missing), every tree is still recorded once, and a halo deep enough
    to hold the whole row gives the bake bit for bit."""
    from treesway.export.distributed import crown_discs
    from treesway.wind import named_wind

    a = preset("small", seed=0)
    # crowns 0.6 disc radii apart, turned, so that twigs meet
    m = forest([a] * 6, _touching(a, 6, 0.6 * crown_discs(a)[1][0]), yaw=np.arange(6.0))
    assert interaction_groups(m) == [list(range(6))]
    wind = named_wind("strong gale")
    pl = plan(2.0, FPS, warmup_s=WARMUP)
    scene = Scene(m, wind, seed=5)
    ref = bake(scene, 2.0, FPS, warmup_s=WARMUP)
    assert scene.sim.contacts.n_contacts_between is not None and scene.sim.contacts.total_contacts > 0
    whole, info = distributed_bake(Scene(m, wind, seed=5), pl, None, tiles=2, halo=8)
    assert info["halo_trees"] == 6
    np.testing.assert_array_equal(whole.local_quat, ref.local_quat)
    near, info = distributed_bake(Scene(m, wind, seed=5), pl, None, tiles=2, halo=0)
    assert info["tiles"] == 2 and info["halo_trees"] == 0
    d = np.linalg.norm(near.world()[2] - ref.world()[2], axis=2).max(0)  # each branch's largest tip error, m
    tree = np.asarray(m.branch_tree)
    assert np.isfinite(d).all() and d.max() < 0.3  # centimetres, not a tree torn apart
    assert d[np.isin(tree, [2, 3])].max() > 1e-4  # the cut is felt at the edge


def test_tiles_flag_checks(tmp_path, capsys):
    for args, frag in ((["--tiles", "2"], "--tiles: splits a distributed bake (with --workers or --scheduler)"),
                       (["--workers", "1", "--tiles", "0"], "--tiles: got 0, expected an integer >= 1"),
                       (["--workers", "1", "--tiles", "2", "--tile-halo", "9"],
                        "--tile-halo: got 9, expected an integer <= 8"),
                       (["--tile-halo", "2"], "--tile-halo: applies with --tiles"),
                       (["--tile-halo", "1"], "--tile-halo: applies with --tiles")):
        assert main(["export", "--preset", "small", *args, "-o", str(tmp_path / "x.glb")]) == 2
        assert frag in capsys.readouterr().err
    pytest.importorskip("distributed")
    assert main(["export", "--forest", "4", "--preset", "small", "--workers", "1", "--tiles", "2",
                 "-o", str(tmp_path / "f") + "/"]) == 2
    assert "--tiles: not for a folder of .glb files" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_tiles_write_a_clusters_usd_tree_layers(cluster, tmp_path, capsys):
    """export -o NAME.usda --workers 2 --tiles 2: each tile's task writes its
    own trees' layers, the same layers as without tiles where no crown
    crosses the cut."""
    pytest.importorskip("pxr")
    args = ["export", "--forest", "4", "--preset", "small", "--seconds", "0.5", "--warmup", "0.2", "--quiet",
            "--workers", "2"]
    (tmp_path / "t").mkdir()
    (tmp_path / "g").mkdir()
    assert main(args + ["--tiles", "2", "-o", str(tmp_path / "t" / "f.usda")]) == 0
    assert "in 2 tiles" in capsys.readouterr().out
    assert main(args + ["-o", str(tmp_path / "g" / "f.usda")]) == 0
    for k in range(4):  # (the layers name the texture folder beside them: the same name in both)
        a = (tmp_path / "t" / "f_usda_trees" / f"tree_{k}.usdc").read_bytes()
        assert a == (tmp_path / "g" / "f_usda_trees" / f"tree_{k}.usdc").read_bytes(), k


def test_tiles_on_the_cluster_write_the_file(cluster, tmp_path, capsys):
    """export --workers 2 --tiles 2 bakes on the cluster and says how it was cut."""
    args = ["export", "--forest", "4", "--preset", "small", "--seconds", "1", "--warmup", "0.5", "--quiet"]
    assert main(args + ["--workers", "2", "--tiles", "2", "-o", str(tmp_path / "t.glb")]) == 0
    assert "in 2 tiles (0 halo simulations beside the tiles' own trees)" in capsys.readouterr().out
    assert main(args + ["-o", str(tmp_path / "one.glb")]) == 0
    assert (tmp_path / "t.glb").read_bytes() == (tmp_path / "one.glb").read_bytes()  # these crowns do not touch


def test_tiles_memory_counts_the_halos():
    """The tiles that may run at once are checked against the memory limit
    with their halos: one limit just under their sum refuses, one at it passes."""
    from treesway.export.distributed import check_tiles_memory, tile_split, tile_tasks
    from treesway.validate import ParameterError

    a = preset("small", seed=0)
    m = forest([a] * 8, _touching(a, 8, 0.5))
    pl = plan(SECONDS, FPS, warmup_s=WARMUP)
    tasks = tile_tasks(Scene(m), pl, tile_split(m, 4, 1))
    def need(sub) -> int:  # the rotations, the branches' gains, the angles of up to three of its trees
        tree = int(np.diff(sub.tree_leaf_start).max())
        return pl.n_recorded * (sub.n_branch * 72 + 8 + 12 * min(sub.n_leaf, 3 * tree)) + 32 * sub.n_leaf
    per = sorted((need(gt.model) for _, gt in tasks), reverse=True)
    assert sum(t.model.n_tree for _, t in tasks) > m.n_tree  # the halos are simulated beside the own trees
    check_tiles_memory(pl, tasks, 2, per[0] + per[1])
    with pytest.raises(ParameterError, match="tiles: the 2 largest tiles, halos included"):
        check_tiles_memory(pl, tasks, 2, per[0] + per[1] - 1)


def test_tile_tasks_keep_the_own_trees_when_halo_and_own_interleave():
    """On a grid the halo trees of a tile sit between its own in index order:
    the rows a task returns are its own trees', in the places the client
    puts them."""
    from treesway.export.distributed import tile_split, tile_tasks

    a = preset("small", seed=0)
    grid = np.array([[1.0 * (k % 4), 0.0, 1.0 * (k // 4)] for k in range(16)])
    m = forest([a] * 16, grid, yaw=np.arange(16.0))
    cut = tile_split(m, 4, 1)
    assert any(min(t.halo) < max(t.own) for t in cut if t.halo)  # interleaved
    for (part, task), tile in zip(tile_tasks(Scene(m), plan(SECONDS, FPS), sorted(
            cut, key=lambda c: -len(c.own + c.halo))), sorted(cut, key=lambda c: -len(c.own + c.halo))):
        sub = task.model
        assert [sub.tree_key[k] for k in task.keep] == [m.tree_key[k] for k in part.trees]
        assert part.trees.tolist() == tile.own
        own_b = np.concatenate([np.arange(sub.tree_branch_start[k], sub.tree_branch_start[k + 1]) for k in task.keep])
        np.testing.assert_array_equal(sub.branch_base[own_b], m.branch_base[part.branches])


def test_the_note_on_idle_workers_gives_the_reason_that_holds():
    """Three lone trees (contact off) make one task for two workers because a
    task holds two trees or more: the note said branch contact joined them."""
    from treesway.export.distributed import _split_lines

    m = forest([preset("small", seed=s) for s in range(3)], [[0, 0, 0], [9, 0, 0], [0, 0, 9]])
    scene = Scene(m)
    lone = _split_lines(scene, [[0], [1], [2]], 1, 2)
    assert len(lone) == 2 and "a task holds at least two trees" in lone[1] and "contact" not in lone[1], lone
    joined = _split_lines(scene, [[0, 1], [2]], 1, 2)
    assert len(joined) == 2 and "branch contact joins trees" in joined[1], joined
    assert len(_split_lines(scene, [[0], [1], [2]], 2, 2)) == 1  # as many tasks as workers: no note


def test_the_tasks_wind_is_the_scenes_wind_whatever_scene_it_came_from():
    """A task rebuilds the wind from WindParams and the scene's seed: for a
    scene blowing another scene's field the seed moves by the difference of
    the two scenes' seeds (the same textures), or the bake says it cannot."""
    from treesway import ParameterError
    from treesway.export.distributed import _scene_wind
    from treesway.wind import WindField

    m = forest([preset("small", seed=s) for s in range(2)], [[0, 0, 0], [9, 0, 0]])
    own = Scene(m, "fresh-breeze", seed=2)
    assert _scene_wind(own) == own.wind.params
    for other_seed in (5, 2, 3):
        scene = Scene(m, seed=2)
        scene.wind = Scene(m, "fresh-breeze", seed=other_seed).wind
        rebuilt = WindField(_scene_wind(scene), seed_offset=scene.seed)
        assert rebuilt.texture_seed == scene.wind.texture_seed
        assert np.array_equal(rebuilt.box_lookup, scene.wind.box_lookup)
    scene = Scene(m, seed=7)
    scene.wind = Scene(m, "fresh-breeze", seed=1).wind  # seed 0 + 1: no wind seed offset by 7 gives it
    with pytest.raises(ParameterError, match="another scene's"):
        _scene_wind(scene)


def test_the_summary_gives_the_reason_workers_were_idle():
    """With contact off (every group one tree) the summary advised
    ``--collisions off``: the reason is that a task holds two trees."""
    from treesway.cli.export import _idle_note

    assert _idle_note({"workers": 2, "tasks": 2, "largest_group": 3}) == ""
    assert "branch contact keeps trees" in _idle_note({"workers": 4, "tasks": 1, "largest_group": 3})
    note = _idle_note({"workers": 2, "tasks": 1, "largest_group": 1})
    assert "a task holds at least two trees" in note and "--collisions" not in note


def _sigint_handler_name() -> str:
    import signal

    h = signal.getsignal(signal.SIGINT)
    return "ignored" if h == signal.SIG_IGN else repr(h)


def test_local_workers_ignore_a_terminals_ctrl_c(cluster):
    """A Ctrl-C at a terminal reaches the workers too (one process group):
    each printed a KeyboardInterrupt traceback beside the command's one
    line. The workers of the cluster ``export --workers`` starts ignore
    SIGINT (the command closes them)."""
    seen = cluster.run(_sigint_handler_name)
    assert len(seen) == 2 and set(seen.values()) == {"ignored"}, seen
    assert _sigint_handler_name() != "ignored"  # this process still takes it
