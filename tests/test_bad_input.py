"""One line for every bad input: numbers that overflow, absurd and malformed
tree files, work without a bound, silent changes of what was asked, and the
library's own boundary. Each case is run through ``main`` (the command line)
and must end with exit 2 and exactly one ``treesway CMD: error: ...`` line,
before any long work."""

from __future__ import annotations

import copy
import json
import os
import time
from pathlib import Path

import numpy as np
import pytest

from treesway import ParameterError
from treesway.cli import main

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "y-tree.json"


def _one_line(capsys, argv, needle, rc=2, limit_s=20.0, monkeypatch=None):
    """Run ``argv``: it fails with exit status ``rc`` and one line holding
    ``needle``, before the work it refuses. "Before the work": with
    ``monkeypatch``, no simulation is stepped (a step raises); and it takes
    well under ``limit_s`` on a quiet machine (the assertion allows three
    times as much: a shared 2-core machine under load is slower, while a run
    that did the refused work would take minutes to days)."""
    if monkeypatch is not None:
        from treesway.dynamics import Simulator

        def step(self, dt):
            raise AssertionError(f"{argv[0]} stepped a simulation before refusing it")

        monkeypatch.setattr(Simulator, "step", step)
    from unittest import mock

    t0 = time.perf_counter()
    # (off a terminal a progress line starts after 1 s of work: on a loaded machine, growing a forest before
    # the refusal can take that long; the lines checked here are the refusal's)
    with mock.patch("treesway.progress.START_AFTER_S", 1e9):
        got = main(argv)
    wall = time.perf_counter() - t0
    err = capsys.readouterr().err.strip()
    assert got == rc, err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"treesway {argv[0]}: error: "), err
    assert needle in lines[0], lines[0]
    assert wall < 3.0 * limit_s, wall
    return lines[0]


# ---------------------------------------------------------------------------
# numbers that overflow
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("argv, needle", [
    (["simulate", "--warmup", "1e308"], "--warmup: got 1e+308, expected a number <= 100000 (s)"),
    (["simulate", "--seconds", "1e308"], "--seconds: got 1e+308"),
    (["render", "--warmup", "1e308", "-o", "{tmp}/x.mp4"], "--warmup: got 1e308"),
    (["render", "--seconds", "1e308", "-o", "{tmp}/x.mp4"], "--seconds: got 1e308"),
    (["render", "--camera", "0,10,1e308", "-o", "{tmp}/x.mp4"], "--camera: got '0,10,1e308'"),
    (["export", "--warmup", "1e308", "-o", "{tmp}/x.glb"], "--warmup: got 1e+308"),
    (["export", "--seconds", "1e308", "-o", "{tmp}/x.glb"], "--seconds: got 1e+308"),
    (["export", "--loop", "--loop-fade", "1e308", "-o", "{tmp}/x.glb"], "--loop-fade: got 1e+308"),
    (["export", "--loop-fade", "1e308", "-o", "{tmp}/x.glb"], "--loop-fade: got 1e+308"),
    # a seed past 64 bits was taken (and written to JSON past what its readers hold); a scene file refused it
    (["simulate", "--seed", "18446744073709551616"], "--seed: got 18446744073709551616, expected an integer <= "
                                                     "9223372036854775807"),
    (["simulate", "--seed", "9" * 40], "expected an integer of at most 30 digits"),
    (["info", "--tree-seed", "9" * 25], "--tree-seed: got 9999999999999999999999999, expected an integer <="),
    (["analyze", "--seconds", "1e7", "-o", "{tmp}/an"], "--seconds: got 10000000.0"),
    (["analyze", "--seconds", "3e4", "-o", "{tmp}/an"], "GiB of series in memory"),
    (["analyze", "--warmup", "1e308", "-o", "{tmp}/an"], "--warmup: got 1e+308"),
])
def test_numbers_that_overflow_are_one_line(tmp_path, capsys, argv, needle):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    _one_line(capsys, [argv[0], "--preset", "small", *argv[1:]], needle)
    assert not [p for p in tmp_path.rglob("*") if p.is_file()]


def _tree(tmp_path, mutate, name="t.json") -> Path:
    d = json.loads(EXAMPLE.read_text())
    mutate(d)
    p = tmp_path / name
    p.write_text(json.dumps(d))
    return p


@pytest.mark.parametrize("mutate, needle", [
    (lambda d: d["branches"]["base"].__setitem__(0, [1e300, 0, 0]), "branch base: entry 0 is [1e+300, 0.0, 0.0]"),
    (lambda d: d["branches"]["length"].__setitem__(2, 1e308), "branches.length[2] is 1e+308"),
    (lambda d: d["branches"]["radius"].__setitem__(2, 1e308), "branches.radius[2] is 1e+308"),
    (lambda d: d["materials"].__setitem__("elastic_modulus_pa", 1e300), "materials.elastic_modulus_pa: got 1e+300"),
    (lambda d: d["materials"].__setitem__("wood_density_kg_m3", 1e300), "materials.wood_density_kg_m3"),
    (lambda d: d["foliage"].__setitem__("leaf_length_m", 1e300), "foliage.leaf_length_m: got 1e+300"),
    (lambda d: d["branches"]["length"].__setitem__(3, 1e-9), "branches.length[3] is 1e-09"),  # a 1 nm branch
])
def test_absurd_tree_files_are_one_line(tmp_path, capsys, mutate, needle):
    _one_line(capsys, ["info", "--tree", str(_tree(tmp_path, mutate))], needle)


# ---------------------------------------------------------------------------
# malformed tree files
# ---------------------------------------------------------------------------


def _npz(tmp_path, name, change):
    from treesway.trees.treefile import load_tree, save_tree

    good = save_tree(load_tree(EXAMPLE), tmp_path / "good.npz")
    z = dict(np.load(good))
    change(z)
    p = tmp_path / name
    with open(p, "wb") as f:
        np.savez(f, **z)
    return p


def _malformed(tmp_path, kind) -> Path:
    from treesway.trees.treefile import load_tree, save_tree

    def setp(d, planes):
        d.pop("foliage")
        d["planes"] = planes

    json_kinds = {
        "foliage-list": lambda d: d.__setitem__("foliage", [1, 2]),
        "foliage-text": lambda d: d["foliage"].__setitem__("leaf_length_m", "x"),
        "foliage-list-value": lambda d: d["foliage"].__setitem__("leaves_per_terminal", [20]),
        "foliage-object-value": lambda d: d["foliage"].__setitem__("seed", {"a": 1}),
        "materials-list": lambda d: d.__setitem__("materials", [1]),
        "materials-list-value": lambda d: d["materials"].__setitem__("damping_ratio", [0.1]),
        "materials-bool": lambda d: d["materials"].__setitem__("damping_ratio", True),
        "planes-list": lambda d: setp(d, [1, 2]),
        "planes-number-branch": lambda d: setp(d, {"branch": 3, "area": 0.1, "normal": [0, 1, 0]}),
        "planes-text-area": lambda d: setp(d, {"branch": [3], "area": ["a"], "normal": [[0, 1, 0]]}),
        "branches-list": lambda d: d.__setitem__("branches", [1]),
        "parent-huge": lambda d: d["branches"].__setitem__("parent", [-1, 0, 0, 1, 1, 2, 10**30]),
        "parent-text": lambda d: d["branches"].__setitem__("parent", ["-1", "0", "0", "1", "1", "2", "2"]),
    }
    if kind in json_kinds:
        return _tree(tmp_path, json_kinds[kind])
    p = tmp_path / "t.json"
    if kind == "deeply-nested":
        p.write_text("[" * 100_000 + "]" * 100_000)
    elif kind == "huge-integer":
        p.write_text('{"format": "treesway-tree", "version": 1, "branches": {"parent": [' + "9" * 5000 + "]}}")
    elif kind == "not-utf8":
        p.write_bytes(b"\xff\xfe{}")
    elif kind == "npz-named-json":
        p = save_tree(load_tree(EXAMPLE), tmp_path / "t.npz")
        p = p.rename(tmp_path / "t.json")
    elif kind == "npy-named-npz":
        p = tmp_path / "t.npz"
        with open(p, "wb") as f:
            np.save(f, np.zeros(3))
    elif kind == "json-named-npz":
        p = tmp_path / "t.npz"
        p.write_text(EXAMPLE.read_text())
    elif kind == "corrupt-npz":
        good = save_tree(load_tree(EXAMPLE), tmp_path / "good.npz").read_bytes()
        p = tmp_path / "t.npz"
        p.write_bytes(good[: len(good) // 2] + b"\0" * 64 + good[len(good) // 2 + 64:])
    elif kind == "truncated-npz":
        good = save_tree(load_tree(EXAMPLE), tmp_path / "good.npz").read_bytes()
        p = tmp_path / "t.npz"
        p.write_bytes(good[: len(good) // 3])
    elif kind == "npz-object-array":
        p = _npz(tmp_path, "t.npz", lambda z: z.__setitem__("branches.length", np.array([object()] * 7)))
    elif kind == "npz-array-valued-scalar":
        p = _npz(tmp_path, "t.npz", lambda z: z.__setitem__("version", np.array([1, 1])))
    elif kind == "npz-bad-materials":
        p = _npz(tmp_path, "t.npz", lambda z: z.__setitem__("materials", np.array("{not json")))
    elif kind == "npz-text-lengths":
        p = _npz(tmp_path, "t.npz", lambda z: z.__setitem__("branches.length", np.array(["a"] * 7)))
    elif kind == "fifo":
        os.mkfifo(p)
    elif kind == "device":
        p.symlink_to("/dev/zero")
    else:
        raise AssertionError(kind)
    return p


# these gave a traceback, were accepted, or (a FIFO, /dev/zero) never returned
MALFORMED = ["materials-bool", "planes-number-branch", "parent-text", "deeply-nested", "huge-integer",
             "npy-named-npz", "corrupt-npz", "npz-object-array", "npz-array-valued-scalar", "npz-bad-materials"]
if hasattr(os, "mkfifo") and os.path.exists("/dev/zero"):
    MALFORMED += ["fifo", "device"]
# these were one line already; kept so that the new reader stays so
MALFORMED += ["foliage-list", "foliage-text", "foliage-list-value", "foliage-object-value", "materials-list",
              "materials-list-value", "planes-list", "planes-text-area", "branches-list", "parent-huge", "not-utf8",
              "npz-named-json", "json-named-npz", "truncated-npz", "npz-text-lengths"]


@pytest.mark.parametrize("kind", MALFORMED)
def test_malformed_tree_files_are_one_line(tmp_path, capsys, kind):
    line = _one_line(capsys, ["info", "--tree", str(_malformed(tmp_path, kind))], "tree file", limit_s=10)
    assert "Traceback" not in line


# ---------------------------------------------------------------------------
# work without a bound
# ---------------------------------------------------------------------------


def test_huge_leaves_per_terminal_is_refused_before_any_allocation(tmp_path, capsys):
    p = _tree(tmp_path, lambda d: d["foliage"].__setitem__("leaves_per_terminal", 10**9))
    _one_line(capsys, ["info", "--tree", str(p)], "foliage.leaves_per_terminal: got 1000000000", limit_s=5)


def test_a_run_of_days_is_refused_with_its_cost_and_the_stiff_branch(capsys, monkeypatch):
    """28 hours of a 100-tree forest with CPU leaf transforms: two days of
    work, refused at once with the estimate and the branch that sets the
    sub-step."""
    line = _one_line(capsys, ["simulate", "--forest", "100", "--leaves", "--seconds", "1e5"],
                     "h of computing, over the limit of 24.0 h", limit_s=30, monkeypatch=monkeypatch)
    assert "sub-steps of 116000 branches" in line and "leaf transforms" in line
    assert "set by branch" in line and "m long" in line


def test_the_refusal_check_sees_a_run_that_steps(capsys, monkeypatch):
    """The check above can fail: a run that is not refused steps a simulation."""
    with pytest.raises(AssertionError, match="stepped a simulation"):
        _one_line(capsys, ["simulate", "--forest", "2", "--seconds", "0.1"], "days", monkeypatch=monkeypatch)


def test_a_stiff_stub_costs_at_most_the_sub_step_cap(tmp_path):
    """A short thick stub (allowed sizes) would need sub-steps of
    nanoseconds; each tree takes at most MAX_SUBSTEPS a frame (the exact
    integrator stays stable), so the estimate is bounded."""
    from treesway.cli import budget
    from treesway.dynamics.integrator import MAX_SUBSTEPS
    from treesway.scene import Scene
    from treesway.trees.treefile import load_tree

    def stub(d):
        d["branches"]["length"][3] = 1e-4
        d["branches"]["radius"][3] = 0.05

    sim = Scene(load_tree(_tree(tmp_path, stub))).sim
    assert budget.substeps(sim, 1 / 30, 10) == MAX_SUBSTEPS * 10


def test_view_refuses_a_tree_too_slow_to_step_live(tmp_path, capsys, monkeypatch):
    """Before, each frame of this tree took seconds inside the window, and a
    refused step closed it with 'cannot open a window'. 3000 copies of a tree
    with a short thick stub: 1000 sub-steps (the cap) of 21,000 branches each
    1/20 s frame."""
    from treesway.model import forest
    from treesway.trees.treefile import from_dict, save_tree

    def stub(d):
        d["branches"]["length"][3] = 1e-4
        d["branches"]["radius"][3] = 0.3

    d = json.loads(EXAMPLE.read_text())
    stub(d)
    one = from_dict(d)
    path = save_tree(forest([one] * 3000, [(3.0 * (i % 60), 0.0, 3.0 * (i // 60)) for i in range(3000)]),
                     tmp_path / "stubs.npz")
    monkeypatch.setenv("DISPLAY", ":0")
    _one_line(capsys, ["view", "--tree", str(path)], "too slow to view live", limit_s=10)


@pytest.mark.parametrize("method", ["aero", "spring"])
def test_the_viewers_check_counts_the_sub_steps_a_simulator_would_take(method):
    """The viewer's real-time check counts a model's sub-steps from the
    integrator's rule instead of building a scene (a 200-tree forest took
    3.1 s to build one for it): the same count as the
    simulator's, for a forest whose trees take different sub-steps."""
    from treesway import DynamicsParams, Simulator, WindField, WindParams, preset
    from treesway.cli import budget
    from treesway.model import forest

    m = forest([preset("small"), preset("paper"), preset("sapling")], np.array([[0.0, 0, 0], [6.0, 0, 0],
                                                                                 [0.0, 0, 6.0]]))
    dyn = DynamicsParams(method=method, collisions=False)
    sim = Simulator(m, WindField(WindParams()), dyn)
    for dt in (0.05, 1 / 30, 0.2):
        assert budget.model_substeps(m, dyn, dt, 3) == pytest.approx(budget.substeps(sim, dt, 3), rel=1e-12)
    if method == "aero":
        assert len(set(sim._method.plan(0.2).n_sub.tolist())) > 1  # the trees differ: a weighted count


def test_view_says_it_builds_a_large_forest_before_its_window_draws():
    """A forest large enough that the window would stay blank for seconds
    gets a line that says what is being built; a single tree gets none."""
    from treesway import preset
    from treesway.cli.view import SAY_BUILDING_BRANCHES, building_line
    from treesway.model import forest

    small = preset("small")
    assert building_line(small, leaves=True) is None
    n = SAY_BUILDING_BRANCHES // small.n_branch + 1
    big = forest([small] * n, np.array([[3.0 * i, 0.0, 0.0] for i in range(n)]))
    line = building_line(big, leaves=True)
    assert line is not None and f"{n} trees" in line and f"{big.n_branch:,} branches" in line
    assert (f"{big.n_leaf:,} leaves" in line) == (big.n_leaf > 0)
    assert "leaves" not in building_line(big, leaves=False)


def test_a_long_run_is_announced_before_it_starts(capsys, monkeypatch):
    """A huge --warmup: the estimated cost is printed, then the run starts
    (stopped here by the stand-in for the simulation)."""
    import treesway.cli.simulate as cli

    def started(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "run_summary", started)
    assert main(["simulate", "--preset", "paper", "--leaves", "--warmup", "5e4", "--seconds", "6e4"]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0].startswith("treesway simulate: note: this run needs about ") and "min of computing" in err[0]
    assert err[1] == "treesway simulate: interrupted"


# ---------------------------------------------------------------------------
# silent changes of what was asked
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("argv, needle", [
    (["export", "--fps", "0.001", "--seconds", "0.5", "-o", "{tmp}/x.glb"], "at least one frame interval"),
    (["simulate", "--seconds", "1e-9"], "--seconds: got 1e-09 s, expected at least 2 frames"),
    (["simulate", "--seconds", "30", "--warmup", "40"], "--warmup: got 40 s, expected at most --seconds (30 s)"),
    (["simulate", "--seconds", "1", "--warmup", "1"], "nothing would be measured"),
    (["render", "--seconds", "0.001", "-o", "{tmp}/x.mp4"], "--seconds: got 0.001 s, expected at least one frame"),
])
def test_runs_that_would_not_be_what_was_asked_are_refused(tmp_path, capsys, argv, needle):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    _one_line(capsys, [argv[0], "--preset", "small", *argv[1:]], needle)
    assert list(tmp_path.iterdir()) == []


def test_export_says_when_the_clip_length_is_rounded(tmp_path, capsys, monkeypatch):
    out = tmp_path / "x.npz"
    # (the bake's progress lines start after 1 s of work, on a loaded machine too: the line checked is the note)
    monkeypatch.setattr("treesway.progress.START_AFTER_S", 1e9)
    assert main(["export", "--preset", "small", "--seconds", "0.5", "--fps", "3", "--warmup", "0", "-o",
                 str(out)]) == 0
    err = capsys.readouterr().err.strip()
    assert err == ("treesway export: note: 0.5 s at 3 frames/s is 1.5 frame intervals; the clip is 2 intervals "
                   "(0.6667 s)")
    assert np.load(out)["time_s"][-1] - np.load(out)["time_s"][0] == pytest.approx(2 / 3)


# ---------------------------------------------------------------------------
# the library's boundary: the same ParameterError lines
# ---------------------------------------------------------------------------


def test_library_refuses_text_for_numbers():
    from treesway import WindField, WindParams, preset
    from treesway.scene import Scene

    with pytest.raises(ParameterError, match=r"^speed: got the text '3', expected a number \(m/s\)$"):
        WindField(WindParams(speed="3"))  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match=r"^seed: got the text '3', expected an integer$"):
        Scene(preset("small"), seed="3")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="texture_size: got the text '256'"):
        WindParams(texture_size="256").validated()  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="speed: got array"):
        WindParams(speed=np.array([3.0, 4.0])).validated()  # type: ignore[arg-type]


def test_scene_advance_is_bounded():
    from treesway import preset
    from treesway.scene import Scene

    sc = Scene(preset("small"))
    with pytest.raises(ParameterError, match=r"^dt: got 1000000.0, expected a number <= 1 \(s\)$"):
        sc.advance(1e6)
    with pytest.raises(ParameterError, match="dt: got 0"):
        sc.advance(0.0)
    assert sc.time == 0.0
    sc.advance(1.0)  # the limit itself is fine
    assert sc.time == pytest.approx(1.0)


def test_scene_advance_of_a_stiff_stub_is_capped_and_stays_finite():
    """Once a 1 s step of this stub was a million sub-steps (refused); each
    branch's oscillator is now advanced exactly, so a frame takes at most
    MAX_SUBSTEPS sub-steps and the state stays finite and small."""
    from treesway.dynamics.integrator import MAX_SUBSTEPS
    from treesway.model import build_model
    from treesway.scene import Scene

    stub = build_model(np.array([-1, 0]), np.array([[0.0, 0, 0], [0, 1, 0]]), np.array([[0.0, 1, 0], [0, 1, 0]]),
                       np.array([1.0, 1e-4]), np.array([0.05, 0.05]))
    sc = Scene(stub)
    for _ in range(3):
        sc.advance(1.0)
    assert sc.sim.substeps(1.0)[0] == MAX_SUBSTEPS
    assert np.isfinite(sc.state.u).all() and np.abs(sc.state.u).max() < 1e-4


def test_build_model_refuses_absurd_sizes():
    from treesway.model import build_model

    with pytest.raises(ParameterError, match=r"branch base: entry 0 is \[1e\+300"):
        build_model(np.array([-1]), np.array([[1e300, 0, 0]]), np.array([[0.0, 1, 0]]), np.array([1.0]),
                    np.array([0.1]))
    with pytest.raises(ParameterError, match="branch length: entry 0 is 1e\\+308"):
        build_model(np.array([-1]), np.zeros((1, 3)), np.array([[0.0, 1, 0]]), np.array([1e308]), np.array([0.1]))


def test_argument_errors_are_one_line(capsys):
    with pytest.raises(SystemExit) as e:
        main(["simulate", "--seconds", "abc"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err == ("treesway simulate: error: argument --seconds: invalid float value: 'abc' "
                   "(see treesway simulate --help)")


def test_deep_copy_of_the_example_still_loads(tmp_path):
    """The checks above refuse bad files only: the example, with planes
    instead of foliage, and as .npz, still load."""
    from treesway.trees.treefile import load_tree, save_tree

    d = json.loads(EXAMPLE.read_text())
    d2 = copy.deepcopy(d)
    d2.pop("foliage")
    d2["planes"] = {"branch": [3, 4], "area": [0.1, 0.2], "normal": [[0, 1, 0], [0, 1, 0.1]]}
    p = tmp_path / "p.json"
    p.write_text(json.dumps(d2))
    assert load_tree(p).n_plane == 2
    assert load_tree(save_tree(load_tree(EXAMPLE), tmp_path / "t.npz")).n_leaf == 80


# ---------------------------------------------------------------------------
# names from files are printed with their control characters escaped
# ---------------------------------------------------------------------------

ESCAPE = "\x1b]0;pwned\x07\x1b[2J\x9b1m\x7f"  # retitle the terminal, clear it, a C1 CSI, DEL


def _no_control(text: str) -> None:
    bad = [c for c in text if (ord(c) < 0x20 and c != "\n") or 0x7F <= ord(c) <= 0x9F]
    assert not bad, repr(text)


def test_a_tree_file_name_is_printed_escaped(tmp_path, capsys):
    p = _tree(tmp_path, lambda d: d.__setitem__("name", f"y{ESCAPE}"))
    assert main(["info", "--tree", str(p)]) == 0
    out = capsys.readouterr().out
    _no_control(out)
    assert "y\\x1b]0;pwned\\x07" in out
    assert main(["simulate", "--tree", str(p), "--seconds", "0.5", "--dt", "0.05", "--warmup", "0"]) == 0
    out = capsys.readouterr().out
    _no_control(out)
    assert out.startswith("y\\x1b]0;pwned")
    out_file = tmp_path / f"x{ESCAPE}.glb"
    assert main(["export", "--tree", str(p), "--seconds", "0.2", "--fps", "10", "--warmup", "0", "--quiet",
                 "-o", str(out_file)]) == 0
    out = capsys.readouterr().out
    _no_control(out)
    assert "y\\x1b]0;pwned" in out and "x\\x1b]0;pwned" in out and out_file.exists()


def test_a_scene_file_name_is_printed_escaped(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text(f'name = "{ESCAPE.encode("unicode_escape").decode().replace(chr(92) + "x", chr(92) + "u00")}"\n'
                 '[[tree]]\npreset = "small"\n[[tree]]\npreset = "small"\nposition = [20.0, 0.0, 0.0]\n')
    assert main(["info", "--scene", str(p)]) == 0
    out = capsys.readouterr().out
    _no_control(out)
    assert "\\x1b]0;pwned\\x07" in out


def test_an_error_quoting_a_name_is_one_escaped_line(tmp_path, capsys):
    missing = tmp_path / f"t{ESCAPE}\nsecond line.json"
    main(["info", "--tree", str(missing)])
    err = capsys.readouterr().err
    _no_control(err.rstrip("\n"))
    assert len(err.strip().splitlines()) == 1 and err.startswith("treesway info: error: "), err


# ---------------------------------------------------------------------------
# the distributed bake's flags
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("address", ["garbage", "", "tcp://", "http://x", "http://x:8787", "tcp://127.0.0.1:abc",
                                     "tcp://:8786", "tcp://host:0", "tcp://host:99999", "tcp://h o s t:8786",
                                     "tcp://host:8786/path", "tcp://host:\u0663"])
def test_a_scheduler_that_is_not_an_address_is_one_line_before_any_connection(tmp_path, capsys, monkeypatch,
                                                                              address):
    import treesway.export.distributed as dist

    def no_connection(*a, **k):
        raise AssertionError("tried to connect")

    monkeypatch.setattr(dist, "open_client", no_connection)
    line = _one_line(capsys, ["export", "--preset", "small", "--seconds", "1", "--scheduler", address,
                              "-o", str(tmp_path / "x.glb")], "--scheduler: got ", limit_s=5)
    assert "tcp://HOST:PORT" in line, line
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("address", ["tcp://127.0.0.1:8786", "tls://scheduler.example.org:8786", "10.0.0.5:8786",
                                     "tcp://[::1]:8786", "tcp://my-host_1:1"])
def test_scheduler_addresses_dask_takes_pass_the_check(address):
    from treesway.export.distributed import check_scheduler

    assert check_scheduler(address) == address


def test_workers_beyond_the_cores_are_refused_with_the_reason(tmp_path, capsys):
    from treesway.export.distributed import usable_cores

    n = usable_cores()
    line = _one_line(capsys, ["export", "--preset", "small", "--seconds", "1", "--workers", "1000",
                              "-o", str(tmp_path / "x.glb")], "--workers: got 1000, expected at most", limit_s=5)
    assert f"at most {n}" in line and "core" in line, line
    assert not list(tmp_path.iterdir())


# ---------------------------------------------------------------------------
# TOML nested thousands deep
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("text", ["x = " + "[" * 3000 + "]" * 3000, "x = " + "{a=" * 3000 + "1" + "}" * 3000,
                                  "[[tree]]\npreset = 'small'\nparams = " + "[" * 5000 + "]" * 5000])
@pytest.mark.parametrize("flag", ["--scene", "--tree-params"])
def test_toml_nested_thousands_deep_is_one_line(tmp_path, capsys, text, flag):
    p = tmp_path / "deep.toml"
    p.write_text(text + "\n")
    argv = ["info", "--scene", str(p)] if flag == "--scene" else ["info", "--preset", "small", flag, str(p)]
    line = _one_line(capsys, argv, "nested too deeply", limit_s=10)
    assert str(p) in line


def test_a_marker_file_nested_thousands_deep_is_no_marker(tmp_path):
    from treesway.fileio import read_marker

    (tmp_path / ".m").write_text("[" * 100_000 + "]" * 100_000)
    assert read_marker(tmp_path, ".m", r".*") is None


def test_a_rotation_with_huge_entries_is_refused_without_an_overflow_warning():
    """A mutated tree file's frames of 1e200 were refused only after numpy
    warned of an overflow; the entries are checked against [-1, 1] first."""
    import warnings

    from treesway.model import _check_rotations

    rots = np.repeat(np.eye(3)[None], 3, axis=0)
    _check_rotations("rest_rotation", rots, 3)
    rots[1, 0, 2] = 1e200
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ParameterError, match=r"rest_rotation: entry 1 is not a rotation matrix"):
            _check_rotations("rest_rotation", rots, 3)
    rots[1, 0, 2] = 0.5  # within [-1, 1] but not orthonormal: still refused
    with pytest.raises(ParameterError, match="entry 1"):
        _check_rotations("rest_rotation", rots, 3)


@pytest.mark.parametrize("bad, says", [(np.nan, "entry 6 is not finite"), (2.0, "entry 6 is not a rotation matrix"),
                                       (-1.0, "entry 6 is not a rotation matrix")])
def test_rotations_checked_a_chunk_at_a_time_name_the_entry_of_the_whole_array(monkeypatch, bad, says):
    """A forest's 23 M leaf rotations are checked a chunk at a time (bounded
    temporaries); the entry a message names is still its index in the array."""
    from treesway import model as model_mod

    monkeypatch.setattr(model_mod, "ROW_CHUNK", 4)
    rots = np.tile(np.eye(3), (10, 1, 1))
    model_mod._check_rotations("leaf rotation", rots, 10)
    rots[6, 0, 0] = bad
    with pytest.raises(ParameterError, match=f"leaf rotation: {says}"):
        model_mod._check_rotations("leaf rotation", rots, 10)


@pytest.mark.parametrize("argv, prog", [(["simulate", "--bogus", "1"], "treesway simulate"),
                                        (["analyze", "--model", "full", "-o", "x"], "treesway analyze"),
                                        (["info", "--preset", "small", "extra"], "treesway info"),
                                        (["--bogus"], "treesway")])
def test_an_unknown_argument_is_the_commands_one_line(capsys, tmp_path, monkeypatch, argv, prog):
    """The command's own line, as its other errors (the top-level parser said
    ``treesway: error:`` for an option of ``treesway simulate``)."""
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as e:
        main(argv)
    err = capsys.readouterr().err.strip()
    assert e.value.code == 2 and err.startswith(f"{prog}: error: unrecognized arguments: ") and "\n" not in err, err
    assert err.endswith(f"(see {prog} --help)") and list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------
# misspelt names
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("argv, needle", [
    (["info", "--preset", "brich"], "--preset: got 'brich' (did you mean 'birch'?), expected one of paper,"),
    (["simulate", "--wind", "fresh breez"], "--wind: got 'fresh breez' (did you mean 'fresh-breeze'?)"),
    (["render", "--camera", "frnt", "-o", "{tmp}/x.mp4"], "--camera: got 'frnt' (did you mean 'front'?)"),
    (["simulate", "--method", "areo"], "did you mean 'aero'?"),
    (["info", "--preset", "zzz"], "--preset: got 'zzz', expected one of"),  # nothing close: no guess
])
def test_a_misspelt_name_gets_the_closest_known_one(tmp_path, capsys, argv, needle):
    _one_line(capsys, [a.replace("{tmp}", str(tmp_path)) for a in argv], needle)


def test_a_scene_file_and_the_library_suggest_the_closest_name_too(tmp_path):
    import treesway
    from treesway.scene.file import load_scene

    with pytest.raises(ParameterError, match=r"preset: got 'brich' \(did you mean 'birch'\?\)"):
        treesway.preset("brich")
    f = tmp_path / "s.toml"
    f.write_text('[[tree]]\npreset = "conifr"\n')
    with pytest.raises(ParameterError, match=r"got 'conifr' \(did you mean 'conifer'\?\)"):
        load_scene(f)
    f.write_text('[[trees]]\npreset = "conifer"\n')
    with pytest.raises(ParameterError, match=r"trees: unknown key \(did you mean 'tree'\?\)"):
        load_scene(f)


@pytest.mark.parametrize("argv, needle", [
    (["export", "--preset", "small", "-o", ""], "-o: got an empty name, expected a file name ending in .glb"),
    (["render", "--preset", "small", "-o", " "], "-o: got an empty name, expected a file name ending in .mp4"),
])
def test_an_empty_output_name_is_refused_as_empty(capsys, argv, needle):
    """-o '' said "'' is a folder: end it with / ..." (export) and "'.' is a
    folder that holds other files" (render)."""
    _one_line(capsys, argv, needle)


def test_a_render_of_months_is_refused_for_its_drawing_too(tmp_path, capsys, monkeypatch):
    """3,000,000 frames of 8192x8192 started without a word (the estimate
    counted only the dynamics) and said 'about 17282254 s left'."""
    line = _one_line(capsys, ["render", "--preset", "sapling", "--seconds", "100000", "--size", "8192x8192",
                              "-o", str(tmp_path / "huge.mp4")], "pixels drawn", monkeypatch=monkeypatch)
    assert "days of computing, over the limit of 24.0 h" in line
    assert not (tmp_path / "huge.mp4").exists()


@pytest.mark.parametrize("value, needle", [
    ("-1e9", "--wind-dir: got -1000000000.0, expected a number >= -36000"),
    ("-inf", "--wind-dir: got -inf, expected a finite number"),
])
def test_a_negative_number_in_exponent_notation_is_a_value(capsys, value, needle):
    """argparse took ``-1e9`` for an option and said "--wind-dir: expected
    one argument": the value reaches the check that names what was wrong."""
    _one_line(capsys, ["simulate", "--preset", "small", "--wind-dir", value], needle)


def test_a_negative_exponent_value_is_read():
    from treesway.cli.main import build_parser

    args = build_parser().parse_args(["simulate", "--wind-dir", "-1.5e1", "--seed", "3"])
    assert args.wind_dir == "-1.5e1" or float(args.wind_dir) == -15.0


@pytest.mark.parametrize("argv, needle", [
    (["simulate", "--preset", "small", "--wind-sped", "3"],
     "unrecognized arguments: --wind-sped 3 (did you mean '--wind-speed'?)"),
    (["export", "--preset", "small", "--fsp=24", "-o", "x.glb"],
     "unrecognized arguments: --fsp=24 (did you mean '--fps'?)"),
    (["simulate", "--xyzzy"], "unrecognized arguments: --xyzzy (see treesway simulate --help)"),
])
def test_a_misspelt_flag_gets_the_closest_one(capsys, argv, needle):
    """Presets, winds and scene keys had a did-you-mean; a flag did not
    (``--wind-sped 3``: "unrecognized arguments" alone)."""
    with pytest.raises(SystemExit) as e:
        main(argv)
    err = capsys.readouterr().err.strip()
    assert e.value.code == 2 and "\n" not in err and needle in err, err
