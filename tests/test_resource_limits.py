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
