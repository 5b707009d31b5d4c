"""Limits of the machine, said before the work: memory, generator size, input files."""

from __future__ import annotations

import pytest

from treesway import ParameterError, validate
from treesway.cli import main

EXPORT = ["export", "--preset", "small", "--seconds", "0.5", "--fps", "10", "--warmup", "0", "--quiet"]


def _one_line(err: str, command: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"treesway {command}: error: "), err
    return lines[0]


def test_the_machine_s_memory_is_known():
    phys = validate.physical_memory_bytes()
    assert phys is None or phys > 2**20
    avail = validate.available_memory_bytes()
    assert avail is None or (avail > 0 and (phys is None or avail <= phys))


@pytest.mark.parametrize("value", ["1e6", "1e300"])
def test_memory_limit_above_the_machine_s_memory_is_one_line(tmp_path, capsys, value):
    if validate.physical_memory_bytes() is None:
        pytest.skip("this system does not say how much memory it has")
    assert main([*EXPORT, "--memory-limit", value, "-o", str(tmp_path / "x.npz")]) == 2
    line = _one_line(capsys.readouterr().err, "export")
    assert line.startswith("treesway export: error: --memory-limit: got") and "memory this machine has" in line
    assert list(tmp_path.iterdir()) == []


def test_memory_limit_is_checked_against_the_machine_in_the_library(tmp_path, monkeypatch):
    from treesway import Scene, preset
    from treesway.export import save

    monkeypatch.setattr(validate, "physical_memory_bytes", lambda: 2 * 2**30)
    with pytest.raises(ParameterError, match=r"^memory_limit_gib: got 3 GiB, more than the 2 GiB"):
        save(Scene(preset("small")), tmp_path / "x.npz", seconds=0.5, fps=10, memory_limit_gib=3.0)
    assert list(tmp_path.iterdir()) == []


def test_the_default_memory_limit_is_at_most_the_machine_s_memory(monkeypatch):
    from treesway.cli import budget

    monkeypatch.setattr(budget, "physical_memory_bytes", lambda: 2**30)
    assert budget.memory_limit_bytes() == 2**30
    with pytest.raises(ParameterError, match="over the limit of 1 GiB"):
        budget.check_memory("--seconds", 1.5 * 2**30)


@pytest.mark.parametrize("kind", ["fifo", "device", "folder"])
def test_a_params_file_that_is_not_a_regular_file_is_one_line_not_a_hang(tmp_path, kind):
    import os
    import subprocess
    import sys

    if kind == "fifo":
        path = tmp_path / "params.toml"
        os.mkfifo(path)
    elif kind == "device":
        path = "/dev/zero"
        if not os.path.exists(path):
            pytest.skip("no /dev/zero")
    else:
        path = tmp_path
    r = subprocess.run([sys.executable, "-m", "treesway.cli", "info", "--tree-params", str(path)],
                       capture_output=True, text=True, timeout=120, env=os.environ)  # a hang fails here
    assert r.returncode == 2
    line = _one_line(r.stderr, "info")
    assert line.startswith(f"treesway info: error: --tree-params: {str(path)!r} is ")


def test_separating_the_branches_of_a_tall_conifer_with_dense_whorls_is_not_quadratic_in_the_stem():
    import time
    from dataclasses import replace

    from treesway.trees.generate import TreeParams, generate_tree

    t = time.perf_counter()
    m = generate_tree(replace(TreeParams(), architecture="excurrent", height_m=100, whorl_spacing_m=0.1))
    assert m.n_branch > 4000
    assert time.perf_counter() - t < 15  # 25 s before the walk up the chain stopped at the stem


def test_a_huge_generated_tree_is_refused_before_it_is_generated(tmp_path):
    import os
    import subprocess
    import sys

    params = tmp_path / "big.toml"
    params.write_text("n_terminal = 500000\nn_branch = 999999\n")
    r = subprocess.run([sys.executable, "-m", "treesway.cli", "info", "--tree-params", str(params)],
                       capture_output=True, text=True, timeout=120, env=os.environ)  # was killed for memory
    assert r.returncode == 2
    line = _one_line(r.stderr, "info")
    assert "the tree would have about 15000000 leaves, expected at most 5000000" in line


def test_a_generated_tree_that_does_not_fit_in_memory_is_refused(monkeypatch):
    from dataclasses import replace

    from treesway.trees.generate import TreeParams

    monkeypatch.setattr(validate, "available_memory_bytes", lambda: 2**20)
    with pytest.raises(ParameterError, match=r"^n_terminal and n_branch: generating a tree of about 1160 "
                                             r"branches and 16380 leaves needs about"):
        TreeParams().validated()
    conifer = replace(TreeParams(), architecture="excurrent", height_m=100, whorl_spacing_m=0.01)
    monkeypatch.setattr(validate, "available_memory_bytes", lambda: None)
    n_branch, n_leaf = conifer.estimated_counts()
    assert 70_000 < n_branch < 100_000  # counted before anything is generated


def _plain_separation(par, base, axis, length, radius, clearance, n_fixed=1):
    """The separation loop as it was before it was made fast (every pair in
    Python, every round a new grid, all rounds): the reference the fast one
    must equal bit for bit."""
    import numpy as np

    from treesway.contacts import capsule_pairs, closest_points
    from treesway.trees import generate as g

    axis = np.array(axis, np.float64)
    base = np.array(base, np.float64)
    levels = g._levels(g._check_topology(par))
    size = np.ones(par.size, np.int64)
    for lv in levels[:0:-1]:
        np.add.at(size, par[lv], size[lv])

    def place():
        for lv in levels[1:]:
            q = par[lv]
            base[lv] = base[q] + length[q][:, None] * axis[q]
        return base + length[:, None] * axis

    par_list = [int(x) for x in par]
    turns = np.zeros(par.size, np.int64)
    for _ in range(g.SEPARATION_ROUNDS):
        tip = place()
        pairs = capsule_pairs(base, tip, radius, par, clearance)
        if pairs.shape[0] == 0:
            break
        dist, vec, s_i, s_j = closest_points(pairs, base, tip)
        moved: set[int] = set()
        for (i, j), d, v, si, sj in zip(pairs.tolist(), dist, vec, s_i, s_j):
            if g._chain_moved(par_list, i, moved, n_fixed) or g._chain_moved(par_list, j, moved, n_fixed):
                continue
            need = 1.2 * (radius[i] + radius[j] + clearance - d) + 1e-4
            if d > 1e-9:
                n = v / d
            else:
                n = np.cross(axis[i], axis[j])
                n = n / np.linalg.norm(n) if np.linalg.norm(n) > 1e-9 else g._perp(axis[i][None])[0]
            best = None
            for b0, away, frac in ((i, n, si), (j, -n, sj)):
                b, lever = b0, frac * length[b0]
                for _up in range(3):
                    if b < n_fixed or b < 0:
                        break
                    perp = away - np.dot(away, axis[b]) * axis[b]
                    reach = lever * np.linalg.norm(perp)
                    if reach > 1e-9 and need / reach <= g.SEPARATION_MAX_TURN:
                        key = (int(turns[b]), int(size[b]), need / reach)
                        if best is None or key < best[0]:
                            best = (key, b, perp / np.linalg.norm(perp))
                    lever = length[par[b]] if par[b] >= 0 else 0.0
                    b = int(par[b])
            if best is None:
                continue
            (_, _, turn), b, perp = best
            axis[b] = g._unit((axis[b] + np.tan(turn) * perp)[None])[0]
            moved.add(b)
            turns[b] += 1
    else:
        tip = place()
        pairs = capsule_pairs(base, tip, radius, par, clearance)
    place()
    return base, axis, pairs


@pytest.mark.parametrize("params", [dict(height_m=30, whorl_spacing_m=0.03),
                                    dict(height_m=20, whorl_spacing_m=0.02, branches_per_whorl=8),
                                    dict(architecture="decurrent", n_terminal=400)])
def test_the_fast_separation_gives_the_trees_the_plain_loop_gives(monkeypatch, params):
    """Dense whorls (pairs no turn separates, rounds that turn little) and a
    broadleaf: the fast separation equals the plain loop bit for bit."""
    from dataclasses import replace

    import numpy as np

    from treesway.trees import generate as g

    seen = []
    real = g.separate_branches
    monkeypatch.setattr(g, "separate_branches", lambda *a: seen.append(a) or real(*a))
    p = replace(g.TreeParams(), **{"architecture": "excurrent", **params})
    g.generate_tree(p, seed=2)
    par, base, axis, length, radius, clearance, n_fixed = seen[0]
    fast = real(par, base.copy(), axis.copy(), length, radius, clearance, n_fixed)
    plain = _plain_separation(par, base.copy(), axis.copy(), length, radius, clearance, n_fixed)
    for a, b in zip(fast, plain):
        assert a.shape == b.shape and a.tobytes() == b.tobytes()
    assert not np.array_equal(fast[1], axis)  # it did turn branches


def test_a_tall_conifer_with_whorls_centimetres_apart_generates_in_seconds():
    """100 m with 0.03 m whorls: 74 s before pairs no turn separates left the
    Python loop and later rounds looked again only where branches moved (4.5 s)."""
    import time
    from dataclasses import replace

    from treesway.trees.generate import TreeParams, generate_tree

    t = time.perf_counter()
    m = generate_tree(replace(TreeParams(), architecture="excurrent", height_m=100, whorl_spacing_m=0.03))
    assert m.n_branch > 13000
    assert time.perf_counter() - t < 30


def test_a_generator_run_of_minutes_is_announced_before_it_starts(tmp_path, capsys, monkeypatch):
    """100 m with whorls 0.01 m apart (53 s measured) is estimated from the
    parameters and said in one line before the tree is generated; the
    presets are not (a second or less)."""
    from dataclasses import replace

    from treesway.cli import budget
    from treesway.trees import presets
    from treesway.trees.generate import TreeParams

    dense = replace(TreeParams(), architecture="excurrent", height_m=100, whorl_spacing_m=0.01)
    assert 30 < dense.estimated_seconds() < 200
    assert replace(dense, height_m=150).estimated_seconds() > 100  # 132 s measured
    assert all(presets.tree_params(n).estimated_seconds() < budget.GENERATE_WARN_S for n in presets.PRESETS)

    params = tmp_path / "p.toml"
    params.write_text('architecture = "excurrent"\nheight_m = 100\nwhorl_spacing_m = 0.01\n')
    said = []

    def make_tree(*a, **k):  # the note is out before the generator starts
        said.append(capsys.readouterr().err)
        raise ParameterError("stop here")

    monkeypatch.setattr(presets, "make_tree", make_tree)
    assert main(["info", "--preset", "conifer", "--tree-params", str(params)]) == 2
    assert said == ["treesway info: note: generating the tree (up to about 97508 branches and 540012 leaves, "
                    "whorls 0.01 m apart on 100 m) takes roughly 77 s of computing\n"]
    monkeypatch.undo()
    assert main(["info", "--preset", "small"]) == 0
    assert "note" not in capsys.readouterr().err


def test_a_scene_s_trees_are_announced_too(tmp_path, capsys, monkeypatch):
    from treesway.cli import budget

    scene = tmp_path / "s.toml"
    scene.write_text('[[tree]]\npreset = "small"\n[[tree]]\npreset = "small"\ntree_seed = 1\nposition = [5, 0, 0]\n')
    monkeypatch.setattr(budget, "GENERATE_WARN_S", 0.0)
    assert main(["info", "--scene", str(scene)]) == 0
    err = capsys.readouterr().err
    assert "treesway info: note: generating 2 trees (up to about" in err and len(err.splitlines()) == 1, err


def test_a_forest_that_does_not_fit_in_memory_is_refused_before_it_grows(tmp_path, capsys, monkeypatch):
    """--forest and --scene: the trees' memory is estimated from their counts
    before any tree is grown (10,000 paper trees would grow for minutes and
    then be killed), one line naming the flag; a forest that fits goes on."""
    from treesway.cli import budget

    grown = []
    monkeypatch.setattr("treesway.scene.file.build_forest", lambda *a, **k: grown.append(1) or (_ for _ in ()).throw(
        AssertionError("grown")))
    per_tree = budget.SCENE_BYTES_PER_BRANCH * 1160 + budget.SCENE_BYTES_PER_LEAF * 16380  # a paper tree
    monkeypatch.setattr(validate, "available_memory_bytes", lambda: int(2.5 * per_tree))
    assert main(["info", "--forest", "3"]) == 2
    line = _one_line(capsys.readouterr().err, "info")
    assert line.startswith("treesway info: error: --forest: 3 trees of about 3480 branches and 49140 leaves need "
                           "about"), line
    scene = tmp_path / "s.toml"
    scene.write_text('[forest]\ncount = 3\nspecies = { paper = 1.0 }\narea = [40.0, 40.0]\n')
    assert main(["info", "--scene", str(scene)]) == 2
    assert "--scene: 3 trees" in _one_line(capsys.readouterr().err, "info")
    assert grown == []
    monkeypatch.setattr(validate, "available_memory_bytes", lambda: int(3.5 * per_tree))
    with pytest.raises(AssertionError, match="grown"):  # it fits: the forest is grown
        main(["info", "--forest", "3"])
