"""`treesway analyze` on a small tree: files, keys and finite numbers; pieces of the metrics."""

import json
import math
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from treesway.analysis import CASE_NAMES

RMS_KEYS = ("rms_downwind_m", "rms_crosswind_m", "rms_vertical_m", "rms_total_m", "vertical_ratio",
            "perpendicular_ratio", "mean_deflection_m")


def _all_finite(o) -> bool:
    if isinstance(o, dict):
        return all(_all_finite(v) for v in o.values())
    if isinstance(o, list):
        return all(_all_finite(v) for v in o)
    if isinstance(o, float):
        return math.isfinite(o)
    return True


@pytest.fixture(scope="module")
def analyzed(tmp_path_factory):
    from treesway.cli import main

    out = tmp_path_factory.mktemp("analysis")
    rc = main(["analyze", "--preset", "small", "--seconds", "3", "--warmup", "1", "--seeds", "1",
               "--no-progress", "-o", str(out)])
    return rc, out


def test_analyze_writes_files_and_keys(analyzed):
    rc, out = analyzed
    assert rc in (0, 1)  # 1: a claim failed (the claims are stated for the paper tree, not this one)
    m = json.loads((out / "metrics.json").read_text())
    assert set(m["cases"]) == set(CASE_NAMES)
    for case in CASE_NAMES:
        c = m["cases"][case]
        for k in RMS_KEYS:
            assert isinstance(c[k], float) and math.isfinite(c[k]), (case, k)
            assert len(c["per_seed"][k]) == 1
        assert c["rms_total_m"] > 0
    assert {"wind", "leaves"} <= set(m["noise"])
    assert set(m["pluck"]) == {"limb-leafy", "limb-leafless", "twig-leafy", "twig-leafless"}
    assert set(m["open_problems"]) == set(CASE_NAMES)
    for case in CASE_NAMES:
        assert "opposite_share" in m["open_problems"][case]["neighbours"]
        assert "interpenetrations_per_s" in m["open_problems"][case]["interpenetration"]
    assert len(m["claims"]) == 3 and all(c["line"].startswith(("PASS", "FAIL")) for c in m["claims"])
    # the claims again with the aero cases in the full model, beside the paper's
    from treesway.analysis.run import FULL_CASES

    assert len(m["claims_full"]) == 3 and all(c["line"].startswith(("PASS", "FAIL")) for c in m["claims_full"])
    assert set(m["cases_full"]) == set(FULL_CASES)
    assert m["cases_full"]["aero-leafy"]["rms_total_m"] != m["cases"]["aero-leafy"]["rms_total_m"]
    assert "The same claims in the full model" in (out / "report.html").read_text()
    assert "calm" in m and set(m["calm"]) == set(CASE_NAMES)
    assert _all_finite(m)
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") >= 6 and "<img" in html and "src='http" not in html
    for name in ("rms_bars", "trajectories", "spectra", "propagation", "noise", "pluck", "open_problems", "calm"):
        png = out / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    assert [p.name for p in out.glob(".*")] == [".treesway-analyze"]  # the set's marker; no temporary or probe file


def test_analyze_reports_collisions_beside_the_no_collision_case(analyzed):
    rc, out = analyzed
    m = json.loads((out / "metrics.json").read_text())
    assert set(m["no_collisions"]) == set(CASE_NAMES)
    by_case = m["collisions"]["by_case"]
    assert set(by_case) == set(CASE_NAMES)
    for case in CASE_NAMES:
        ip = by_case[case]["interpenetrations_per_s"]
        assert len(ip["per_seed_on"]) == len(ip["per_seed_off"]) == 1
        assert ip["off"] == m["no_collisions"][case]["interpenetration"]["interpenetrations_per_s"]
        assert by_case[case]["rms_total_m"]["off"] == m["no_collisions"][case]["rms_total_m"]
    assert m["collisions"]["overlapping_at_rest"] == 0
    cost = m["collisions"]["cost"]
    assert cost["aero_step_ms_per_frame"] > 0 and cost["contact_pass_ms_per_frame"] > 0
    assert cost["share_of_aero_step"] == pytest.approx(cost["contact_pass_ms_per_frame"]
                                                       / cost["aero_step_ms_per_frame"])
    assert [g["line"][:11] for g in m["goals"]] == [f"{g['line'][:4]} goal {i + 1}" for i, g in enumerate(m["goals"])]
    assert len(m["goals"]) == 5 and all(g["line"].startswith(("PASS", "SLOW" if g.get("timing") else "FAIL"))
                                        for g in m["goals"])
    everything = all(c["passed"] for c in m["claims"]) and all(g["passed"] for g in m["goals"] if not g.get("timing"))
    assert rc == (0 if everything else 1)
    page = (out / "report.html").read_text()
    assert "Branch-branch contact, with and without" in page and "goal 1" in page


def test_collision_goals_pass_and_fail_on_their_numbers():
    from treesway.analysis.claims import check_goals

    def case(on, off, opposite=0.0):
        share = {"per_seed_on": [opposite] * len(on), "per_seed_off": [0.0] * len(on)}
        return {"aero-leafy": {"interpenetrations_per_s": {"per_seed_on": on, "per_seed_off": off},
                               "opposite_share": share}}

    claims = [{"passed": True}] * 3
    cost = {"share_of_aero_step": 0.1, "contact_pass_ms_per_frame": 0.1, "aero_step_ms_per_frame": 1.0,
            "dt_s": 1 / 24, "substeps_per_frame": 9}
    good = check_goals(case([0.0, 0.2], [1.0, 1.0]), 0, claims, cost)
    assert [g["passed"] for g in good] == [True] * 5
    assert good[0]["line"].startswith("PASS goal 1") and "1.00/s -> 0.20/s" in good[0]["line"]
    bad = check_goals(case([0.0, 0.3], [1.0, 1.0], opposite=0.01), 2, [{"passed": False}] + claims[1:],
                      dict(cost, share_of_aero_step=0.3))
    assert [g["passed"] for g in bad] == [False] * 5
    # the contact pass's share, a timing on this machine, misses as SLOW (not in the exit status): not FAIL
    assert [g["line"][:4] for g in bad] == ["FAIL", "FAIL", "FAIL", "SLOW", "FAIL"]


def test_analysis_result_shows_as_a_table_in_a_notebook(analyzed):
    import html as htmllib

    from treesway.analysis.common import AnalysisResult

    _, out = analyzed
    m = json.loads((out / "metrics.json").read_text())
    page = AnalysisResult(metrics=m)._repr_html_()
    assert page.count("<tr>") == 1 + len(CASE_NAMES)  # a header and a row per case
    for case in CASE_NAMES:
        assert f"{m['cases'][case]['rms_total_m'] * 100:.3f}</td>" in page, case
    for claim in m["claims"]:
        assert htmllib.escape(claim["line"]) in page


def test_analyze_bad_option_is_one_line_error(tmp_path):
    r = subprocess.run([sys.executable, "-m", "treesway.cli", "analyze", "--preset", "small", "--seeds", "0",
                        "-o", str(tmp_path / "x")], capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "--seeds" in r.stderr


@pytest.mark.skipif(not sys.platform.startswith("linux") or not os.path.isdir("/proc/self"),
                    reason="needs Linux /proc")
def test_analyze_unwritable_output_fails_before_simulating():
    """/proc takes no new folders, not even from root: exit 2 with one line,
    in seconds (the paper preset would simulate for about a minute)."""
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "treesway.cli", "analyze", "--preset", "paper", "--no-progress",
                        "-o", "/proc/an"], capture_output=True, text=True, timeout=60)
    wall = time.perf_counter() - t0
    assert r.returncode == 2, r.stderr
    err = r.stderr.strip()
    assert err.startswith("treesway analyze: error: -o: cannot create ") and "'/proc/an'" in err
    assert "\n" not in err and "Traceback" not in r.stderr
    assert r.stdout == ""
    assert wall < 10.0, wall


def test_analyze_output_that_is_a_file_is_refused(tmp_path, capsys):
    from treesway.cli import main

    f = tmp_path / "taken"
    f.write_text("x")
    assert main(["analyze", "--preset", "small", "--no-progress", "-o", str(f)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"treesway analyze: error: -o: got {str(f)!r}, which is a file; expected a folder"


def test_analyze_crash_is_not_a_failed_claim(tmp_path, capsys, monkeypatch):
    """Exit 1 means a claim failed; an internal error exits 3 with its traceback."""
    from treesway.analysis import run
    from treesway.cli import main

    def boom(*a, **k):
        raise RuntimeError("simulated crash")

    monkeypatch.setattr(run, "run_analysis", boom)
    out = tmp_path / "an"
    assert main(["analyze", "--preset", "small", "--no-progress", "-o", str(out)]) == 3
    err = capsys.readouterr().err
    assert "RuntimeError: simulated crash" in err and "internal error" in err
    # the folder, created up front, is removed again: nothing half-written, no empty folder left
    assert not out.exists()


def test_import_treesway_does_not_load_matplotlib():
    code = "import sys, treesway, treesway.cli.analyze; print('matplotlib' in sys.modules)"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert r.stdout.strip() == "False"


def test_neighbour_opposition_signs():
    from treesway.analysis.contacts import neighbour_opposition

    t = np.linspace(0, 10, 200)
    s = np.sin(t)[:, None]
    tips = np.zeros((200, 3, 3))
    tips[:, 0, 0] = s[:, 0]
    tips[:, 1, 0] = s[:, 0]  # moves with 0
    tips[:, 2, 0] = -s[:, 0]  # against 0
    r = neighbour_opposition(tips, np.array([[0, 1], [0, 2]]), dt=0.05)
    assert r["n_pairs"] == 2 and r["opposite_share"] == 0.5
    assert r["mean_correlation"] == pytest.approx(0.0, abs=1e-9)


def test_segment_distance():
    from treesway.analysis.contacts import segment_distance

    p0, p1 = np.array([0.0, 0, 0]), np.array([1.0, 0, 0])
    assert segment_distance(p0, p1, np.array([0.5, 1, 0]), np.array([0.5, 2, 0])) == pytest.approx(1.0)
    assert segment_distance(p0, p1, np.array([2.0, 0, 1]), np.array([3.0, 0, 1])) == pytest.approx(math.sqrt(2))
    assert segment_distance(p0, p1, np.array([0.5, -1, 0.2]), np.array([0.5, 1, 0.2])) == pytest.approx(0.2)
    # parallel segments
    assert segment_distance(p0, p1, np.array([0.0, 0.3, 0]), np.array([1.0, 0.3, 0])) == pytest.approx(0.3)


def test_pluck_matches_single_branch_frequency():
    from treesway.analysis.common import AnalysisParams
    from treesway.analysis.probes import pluck
    from treesway.model import build_model

    m = build_model(np.array([-1, 0]), np.array([[0.0, 0, 0], [0, 1, 0]]), np.array([[0.0, 1, 0], [1, 0, 0]]),
                    np.array([1.0, 0.5]), np.array([0.05, 0.005]))
    r, x = pluck(m, 1, AnalysisParams())
    assert r["ratio_to_model"] == pytest.approx(1.0, abs=0.02)
    assert np.isfinite(x).all()


def _tangled_frames(model, frames=12, scale=1.5, seed=1):
    """Rest pose plus growing random displacements: segments cross each other."""
    rng = np.random.default_rng(seed)
    grow = np.linspace(0.0, 1.0, frames)[:, None, None]
    base = model.branch_base[None] + scale * grow * rng.normal(size=(frames, model.n_branch, 3))
    tip = model.branch_tip[None] + scale * grow * rng.normal(size=(frames, model.n_branch, 3))
    return base, tip


@pytest.mark.parametrize("budget", [64, 1])
def test_interpenetration_matches_the_every_pair_reference(small, monkeypatch, budget):
    from treesway.analysis.contacts import Interpenetration, interpenetration_reference

    monkeypatch.setattr(Interpenetration, "PAIR_BUDGET_PER_POINT", budget)  # 1: the skin shrinks to nothing
    base, tip = _tangled_frames(small)
    got = Interpenetration(small).count(base, tip, 0.1)
    want = interpenetration_reference(small, base, tip, 0.1)
    assert want["events"] > 5  # the test has collisions to find
    assert got["events"] == want["events"]
    assert got["overlapping_pairs_mean"] == pytest.approx(want["overlapping_pairs_mean"])
    assert got["candidate_rebuilds"] >= 2


def test_interpenetration_counts_a_pass_through_between_frames():
    """Two thin limbs of two trees: one passes through the other between two
    frames and overlaps at neither: no overlap event, one crossing."""
    from treesway.analysis.contacts import Interpenetration
    from treesway.model import build_model

    base = np.array([[0.0, 0, 0], [0, 1, 0], [0.5, 0, -0.5], [0.5, 1.2, -0.5]])  # limb 3 20 cm above limb 1
    axis = np.array([[0.0, 1, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    m = build_model(np.array([-1, 0, -1, 2]), base, axis, np.array([1.0, 1.0, 1.2, 1.0]),
                    np.array([0.05, 0.005, 0.05, 0.005]))
    frames_b, frames_t = np.repeat(base[None], 3, 0), np.repeat(m.branch_tip[None], 3, 0)
    for f, dy in enumerate((0.03, 0.03, -0.03)):  # limb 1 lifted to 3 cm below limb 3, then 3 cm above it
        frames_b[f, 1, 1] = frames_t[f, 1, 1] = 1.2 - dy
    r = Interpenetration(m).count(frames_b, frames_t, 0.1)
    assert r["events"] == 0 and r["crossings"] == 1
    r = Interpenetration(m).count(frames_b[:2], frames_t[:2], 0.1)
    assert r["crossings"] == 0


def test_interpenetration_memory_is_bounded_by_the_tree_on_a_long_floppy_chain():
    """A 600-segment chain coiling into a tight helix: every segment comes
    near every other over the run. The search must not list all pairs (the
    earlier one peaked at 160 MB here, and at 17 GB on 10,000 segments)."""
    import tracemalloc

    from treesway.analysis.contacts import Interpenetration
    from treesway.model import build_model

    n, seg = 600, 0.05
    m = build_model(np.arange(-1, n - 1), np.c_[np.zeros(n), np.arange(n) * seg, np.zeros(n)],
                    np.tile([0.0, 1.0, 0.0], (n, 1)), np.full(n, seg), np.full(n, 0.004))
    s = np.arange(n + 1) * seg
    base, tip = np.empty((8, n, 3)), np.empty((8, n, 3))
    for f in range(8):
        k = 0.5 + f  # curvature, 1/m: the coil tightens
        pts = np.c_[np.cos(k * s) / k, s * 0.002 * (f + 1), np.sin(k * s) / k]
        base[f], tip[f] = pts[:-1], pts[1:]
    ip = Interpenetration(m)
    tracemalloc.start()
    try:
        r = ip.count(base, tip, 0.04)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 48e6, f"{peak / 1e6:.0f} MB"
    assert r["events"] == 0 and r["candidate_pairs"] > 0


def test_a_failing_timing_goal_is_reported_but_does_not_set_the_exit_status():
    """The contact pass's share of the aero step is a timing of the machine:
    its FAIL line is printed, but only the claims and the physics goals set
    exit 1."""
    from treesway.cli.analyze import all_passed

    claims = [{"passed": True}]
    timing_fails = {"claims": claims, "goals": [{"passed": True}, {"passed": False, "timing": True}]}
    physics_fails = {"claims": claims, "goals": [{"passed": False}, {"passed": True, "timing": True}]}
    claim_fails = {"claims": [{"passed": False}], "goals": []}
    assert all_passed(timing_fails)
    assert not all_passed(physics_fails) and not all_passed(claim_fails)


def test_a_signal_wrapped_by_a_c_callback_is_a_signal_not_a_crash(tmp_path):
    """A KeyboardInterrupt that comes back as the cause of a SystemError (numba's
    unpickler interrupted while loading a kernel) propagates from the reports'
    measure-and-write step, undoing the folder the run made; a real crash is
    exit 3 (None)."""
    from treesway.cli.analyze import _made_here, _report
    from treesway.signals import Terminated

    def wrapped():
        try:
            raise Terminated(15)
        except KeyboardInterrupt as e:
            raise SystemError("returned a result with an exception set") from e

    out = tmp_path / "new"
    made = _made_here(out)
    out.mkdir()
    with pytest.raises(SystemError):
        _report(wrapped, made, "treesway analyze")
    assert not out.exists()

    def crash():
        raise ValueError("boom")

    assert _report(crash, _made_here(tmp_path / "other"), "treesway analyze") is None
