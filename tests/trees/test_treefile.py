import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from treesway import ParameterError
from treesway.cli import main
from treesway.trees.treefile import load_tree, save_tree, to_dict

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "y-tree.json"


def test_example_file_loads():
    m = load_tree(EXAMPLE)
    assert m.n_branch == 7 and m.terminal.size == 4 and m.n_leaf == 80


@pytest.mark.parametrize("suffix", [".json", ".npz"])
def test_round_trip(small, tmp_path, suffix):
    path = save_tree(small, tmp_path / f"t{suffix}")
    m = load_tree(path)
    for name in ("branch_parent", "branch_base", "branch_frame", "branch_eff_mass", "leaf_offset", "leaf_rot",
                 "plane_normal", "plane_area"):
        np.testing.assert_allclose(getattr(m, name), getattr(small, name), atol=1e-12)


def _write(tmp_path, d):
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(d))
    return p


def _base():
    return json.loads(EXAMPLE.read_text())


@pytest.mark.parametrize("mutate, message", [
    (lambda d: d["branches"].__setitem__("parent", [-1, 0, 0, 1, 1, 2, 9]), "out of range"),
    (lambda d: d["branches"].__setitem__("parent", [-1, 2, 1, 1, 1, 2, 2]), "cycle"),
    (lambda d: d["branches"]["length"].__setitem__(3, 0.0), r"branches.length\[3\] is 0"),
    (lambda d: d["branches"]["radius"].__setitem__(2, float("nan")), "not finite"),
    (lambda d: d["branches"].pop("radius"), "missing field 'branches.radius'"),
    (lambda d: d.__setitem__("version", 7), "version: got 7"),
    (lambda d: d["branches"].__setitem__("base", [[0, 0]] * 7), "expected shape"),
    (lambda d: d["materials"].__setitem__("elastic_modulus_pa", -1), "elastic_modulus_pa: got -1"),
    (lambda d: d["materials"].__setitem__("damping_ratio", "x"), "materials: expected numbers"),
    (lambda d: d["materials"].__setitem__("colour", 3), "unknown materials field"),
    (lambda d: d["foliage"].__setitem__("planes_per_cluster", 0), "foliage.planes_per_cluster: got 0"),
    (lambda d: d["foliage"].__setitem__("seed", -1), "foliage.seed: got -1"),
    (lambda d: d["foliage"].__setitem__("leaves_per_terminal", -3), "foliage.leaves_per_terminal: got -3"),
    (lambda d: d["branches"].__setitem__("frame", [[[2, 0, 0], [0, 2, 0], [0, 0, 2]]] * 7), "not a rotation"),
    (lambda d: d["branches"].__setitem__("frame", [[[0, 1, 0], [1, 0, 0], [0, 0, -1]]] * 7),
     "column 1 is not the branch direction"),
    (lambda d: (d.pop("foliage"), d.__setitem__("planes", {"branch": [3], "area": [0.1], "normal": [[0, 0, 0]]})),
     "plane normal: entry 0 is a zero vector"),
    # the foliage was dropped without a word when planes were given too
    (lambda d: d.__setitem__("planes", {"branch": [3], "area": [0.1], "normal": [[0, 0, 1]]}),
     "foliage and planes: give one"),
    # numpy reads true as 1: this was "branch 1 is its own parent (a cycle)"
    (lambda d: d["branches"].__setitem__("parent", [-1, True, 0, 1, 1, 2, 2]),
     "branches.parent: entry 1 is true, expected an integer"),
    # a parent list one short blamed the base's shape alone
    (lambda d: d["branches"]["parent"].pop(), r"branches.base: expected shape \(6, 3\) \(a row for each of the 6 "
                                               r"entries of branches.parent\)"),
    (lambda d: d.__setitem__("foliage", {"leaves_per_termnal": 3}), r"^tree file \S+: unknown foliage field"),
    # (was "field 'format' is None")
    (lambda d: d.pop("format"), r"missing field 'format', expected 'treesway-tree' \(a treesway tree file\)"),
    (lambda d: (d.pop("foliage"), d.__setitem__("planes", {"branch": [3], "area": [0.0], "normal": [[0, 0, 1]]})),
     r"plane area: entry 0 is 0, expected a positive number"),  # (was np.float64(0.0))
])
def test_malformed_files_are_rejected_with_a_reason(tmp_path, mutate, message):
    d = _base()
    mutate(d)
    with pytest.raises(ParameterError, match=message):
        load_tree(_write(tmp_path, d))


@pytest.mark.parametrize("suffix", [".json", ".npz"])
@pytest.mark.parametrize("field, message", [
    ("foilage", "unknown field 'foilage' \\(did you mean 'foliage'\\?\\)"),
    ("leafs", "unknown field 'leafs' \\(did you mean 'leaves'\\?\\)"),
    ("branches.radii", "unknown field 'branches.radii' \\(did you mean 'radius'\\?\\)"),
])
def test_a_misspelt_field_is_refused_not_dropped(small, tmp_path, suffix, field, message):
    """A misspelt section would otherwise be dropped: ``foilage`` grew a
    leafless tree without a word."""
    sec, _, key = field.rpartition(".")
    if suffix == ".json":
        d = _base()
        (d[sec] if sec else d)[key] = [1.0] * len(d["branches"]["parent"]) if sec else {"x": 1}
        p = _write(tmp_path, d)
    else:  # the .npz layout: 'section.key' arrays and top-level scalars
        path = save_tree(small, tmp_path / "t.npz")
        with np.load(path) as z:
            flat = dict(z)
        flat[field] = np.array([1.0] * small.n_branch) if sec else np.array("x")
        p = tmp_path / "bad.npz"
        np.savez(p, **flat)
    with pytest.raises(ParameterError, match=message):
        load_tree(p)


def test_extras_hold_a_tools_own_data(tmp_path):
    d = _base()
    d["extras"] = {"made_by": "my tool", "n": [1, 2]}
    assert load_tree(_write(tmp_path, d)).n_branch == 7


def test_a_folder_is_not_a_tree_file(tmp_path):
    with pytest.raises(ParameterError, match="is a folder"):
        load_tree(tmp_path)


def test_saved_file_has_the_usual_mode(small, tmp_path):
    import os

    path = save_tree(small, tmp_path / "t.json")
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask
    assert [p.name for p in tmp_path.iterdir()] == ["t.json"]


def test_save_refuses_unknown_extension_and_leaves_nothing(small, tmp_path):
    with pytest.raises(ParameterError, match="extension"):
        save_tree(small, tmp_path / "t.txt")
    assert list(tmp_path.iterdir()) == []


def test_to_dict_has_the_documented_sections(small):
    d = to_dict(small)
    assert {"format", "version", "branches", "planes", "leaves"} <= set(d)


def test_info_json_keys(capsys):
    assert main(["info", "--preset", "paper", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    for key in ("n_branches", "n_terminal", "n_leaves", "depth", "height_m", "mass_kg", "limb_frequency_hz",
                "twig_frequency_hz"):
        assert key in info
    assert (info["n_branches"], info["n_terminal"], info["n_leaves"]) == (1160, 546, 16380)
    assert 0.3 < info["limb_frequency_hz"] < info["twig_frequency_hz"]


def test_info_tree_file(capsys):
    assert main(["info", "--tree", str(EXAMPLE), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["n_branches"] == 7


def test_simulate_json_keys(capsys):
    assert main(["simulate", "--preset", "small", "--seconds", "3", "--json", "--method", "spring"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("rms_downwind_m", "rms_crosswind_m", "rms_vertical_m", "steps_per_s", "substep_dt_s",
                "realtime_factor"):
        assert np.isfinite(out[key])
    assert out["rms_downwind_m"] > 0


def test_simulate_reports_where_a_frame_went(capsys):
    """``frame_ms``: the frame's wall time and its parts (dynamics, contact,
    leaves over every frame; statistics over the frames after the warm-up),
    the first three at most the whole; no contact time with collisions off,
    no leaf time without ``--leaves``."""
    for flags in ([], ["--collisions", "off"], ["--leaves"]):
        assert main(["simulate", "--preset", "small", "--seconds", "2", "--json", *flags]) == 0
        fm = json.loads(capsys.readouterr().out)["frame_ms"]
        assert all(v >= 0 for v in fm.values()) and fm["dynamics"] > 0 and fm["statistics"] > 0
        assert fm["dynamics"] + fm["contact"] + fm["leaves"] <= fm["total"] * 1.001
        assert (fm["contact"] == 0) == (flags == ["--collisions", "off"])
        assert (fm["leaves"] > 0) == (flags == ["--leaves"])
    assert main(["simulate", "--preset", "small", "--seconds", "1"]) == 0
    assert "a frame: " in capsys.readouterr().out


def test_simulate_json_reports_threads_trees_and_leaves(capsys):
    assert main(["simulate", "--preset", "small", "--seconds", "2", "--json", "--threads", "1"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["threads"] == 1 and out["n_trees"] == 1 and out["leaves"] is False
    assert main(["simulate", "--preset", "small", "--seconds", "2", "--json", "--leaves"]) == 0
    assert json.loads(capsys.readouterr().out)["leaves"] is True


def test_simulate_reports_its_wind_gusts_included(capsys):
    """The wind a run used, gusts included, in --json and in the text line."""
    args = ["simulate", "--preset", "small", "--seconds", "2", "--wind", "fresh_breeze", "--gust", "0.4",
            "--gust-dir", "15", "--seed", "5"]
    assert main(args + ["--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    w = out["wind"]
    assert w["name"] == "fresh breeze" and w["gust"] == 0.4 and w["gust_direction_deg"] == 15.0
    assert w["speed_m_s"] > 9 and out["seed"] == 5
    assert main(args) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert "wind fresh breeze: " in first and "gusts 0.4 of the speed and 15 deg" in first
    assert main(["simulate", "--preset", "small", "--seconds", "2", "--json"]) == 0
    w = json.loads(capsys.readouterr().out)["wind"]
    assert w["name"] is None and w["gust"] == 0.0 and w["speed_m_s"] == 3.8


def test_a_missing_tree_file_names_the_flag(capsys):
    assert main(["simulate", "--tree", "no-such-tree.json"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("treesway simulate: error: --tree: tree file: ") and "does not exist" in err


def test_a_diverged_simulation_is_one_line_and_exit_3(monkeypatch, capsys):
    """A SimulationError (a state gone non-finite, tested in test_dynamics)
    reaches the user as one line and a non-zero exit, not a traceback."""
    from treesway import SimulationError
    from treesway.scene import Scene

    def diverge(self, dt):
        raise SimulationError("tree 'small' (tree 0 of 1) went non-finite at t = 0.5000 s")

    monkeypatch.setattr(Scene, "advance", diverge)
    assert main(["simulate", "--preset", "small", "--seconds", "1"]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["treesway simulate: error: tree 'small' (tree 0 of 1) went non-finite at t = 0.5000 s"]


@pytest.mark.parametrize("args, needle", [
    (["simulate", "--preset", "oak"], "--preset: got 'oak'"),
    (["simulate", "--preset", "small", "--method", "euler"], "--method: got 'euler'"),
    (["simulate", "--preset", "small", "--dt", "-0.1"], "--dt: got -0.1"),
    (["simulate", "--preset", "small", "--seconds", "nan"], "--seconds"),
    (["simulate", "--preset", "small", "--wind-speed", "-2"], "--wind-speed: got -2"),
    (["simulate", "--preset", "small", "--beta", "-1"], "--beta: got -1"),
    (["simulate", "--preset", "small", "--seed", "x"], "--seed: got 'x'"),
    (["info", "--tree", "nope.json"], "does not exist"),
    (["simulate", "--preset", "small", "--threads", "0"], "--threads: got '0'"),
    (["simulate", "--preset", "small", "--threads", "two"], "--threads: got 'two'"),
])
def test_cli_bad_input_is_one_line(args, needle):
    r = subprocess.run([sys.executable, "-m", "treesway.cli", *args], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in r.stderr


def test_import_is_headless():
    code = ("import sys, treesway, treesway.scene, treesway.cli; treesway.cli.build_parser(); "
            "bad = [m for m in ('moderngl', 'moderngl_window', 'matplotlib', 'pygltflib', 'av') if m in sys.modules]; "
            "print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


def test_a_json_tree_file_that_needs_more_memory_than_there_is_is_one_line(small, tmp_path, monkeypatch, capsys):
    """The parse's peak memory is estimated from the file before it is
    parsed (a 1 GiB file needs about 4 GB): more than is available now is one
    line naming the file and both amounts, not the OOM killer."""
    from treesway import validate
    from treesway.trees.treefile import json_memory_bytes

    path = save_tree(small, tmp_path / "t.json")
    need = json_memory_bytes(path)
    assert 3 * path.stat().st_size < need < 5 * path.stat().st_size
    monkeypatch.setattr(validate, "available_memory_bytes", lambda: need // 2)
    with pytest.raises(ParameterError, match=r"t\.json: reading it needs about [0-9.]+ MiB of memory, and "
                                             r"[0-9.]+ MiB is available now; .*save the tree as \.npz"):
        load_tree(path)
    assert main(["info", "--tree", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("treesway info: error: --tree: tree file ") and "t.json" in err
    monkeypatch.setattr(validate, "available_memory_bytes", lambda: need)
    assert load_tree(path).n_branch == small.n_branch


_PEAK = """
import sys
from treesway.trees import treefile
def peak():  # this process's own high-water mark (ru_maxrss keeps the forking parent's)
    with open("/proc/self/status") as fh:
        return next(int(x.split()[1]) * 1024 for x in fh if x.startswith("VmHWM:"))
base = peak()
treefile._read(treefile.Path(sys.argv[1]))
print(peak() - base, treefile.json_memory_bytes(sys.argv[1]))
"""


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="VmHWM of Linux")
@pytest.mark.parametrize("compact", [False, True])
def test_the_json_memory_estimate_covers_the_measured_peak(small, tmp_path, compact):
    """Parsing a 15-45 MB file: the peak above the interpreter's own memory
    is below the estimate (save_tree's layout, and short numbers without
    indent, which need more memory a byte)."""
    d = json.loads(save_tree(small, tmp_path / "s.json").read_text())
    d["leaves"] = {k: v * 1500 for k, v in d["leaves"].items()}  # 108,000 leaves
    if compact:
        def short(v):
            return round(v, 2) if isinstance(v, float) else [short(x) for x in v] if isinstance(v, list) else v
        d["leaves"] = {k: short(v) for k, v in d["leaves"].items()}
    path = tmp_path / "big.json"
    path.write_text(json.dumps(d) if compact else json.dumps(d, indent=1))
    env = {"PYTHONPATH": str(ROOT / "src"), "PATH": "/usr/bin:/bin"}
    out = subprocess.run([sys.executable, "-c", _PEAK, str(path)], capture_output=True, text=True, env=env,
                         timeout=300, check=True).stdout.split()
    peak, estimate = int(out[0]), int(out[1])
    assert 0.5 * estimate < peak < estimate, (peak, estimate, path.stat().st_size)


def test_a_branch_that_does_not_start_on_its_parent_is_refused():
    """A branch whose base lay 0.45 m off its parent's axis was accepted and
    drawn floating beside the fork (it rides along with its parent); it is
    refused naming the branch and its parent. A base on the parent's bark
    (the two radii off the axis) is a branch that starts on its parent."""
    import copy
    import json
    from pathlib import Path

    from treesway.trees.treefile import from_dict

    d = json.loads((Path(__file__).resolve().parents[2] / "examples" / "y-tree.json").read_text())
    from_dict(copy.deepcopy(d), "y.json")
    off = copy.deepcopy(d)
    off["branches"]["base"][3] = [0.8, 2.3, 0.0]
    with pytest.raises(ParameterError, match=r"branches.base\[3\] lies 0.45\d m from the axis of its parent, "
                                             r"branch 1; expected on it"):
        from_dict(off, "y.json")
    bark = copy.deepcopy(d)
    r1, r3 = bark["branches"]["radius"][1], bark["branches"]["radius"][3]
    bark["branches"]["base"][3] = [0.35 + 0.9 * (r1 + r3), 2.3, 0.0]  # on the parent's surface, beside its tip
    from_dict(bark, "y.json")
