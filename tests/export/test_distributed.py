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
