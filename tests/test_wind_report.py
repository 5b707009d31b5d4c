"""The wind report, ``treesway analyze --wind``: its files, its PASS/FAIL
lines, a goal that can fail (the paper's field loops), and ``--wind NAME``
keeping its meaning for the paper's analysis."""

from __future__ import annotations

import json

import pytest

from treesway.cli import main, options
from treesway.cli.main import build_parser

KEYS = {"settings", "goals", "goals_text", "notes", "spectra", "coherence", "autocorrelation", "gust_travel",
        "profile", "tree_row"}
GOALS = ["spectra", "coherence", "no_loop", "gust_travel", "profile", "tree_row"]


def _report(tmp_path, capsys, *extra: str) -> tuple[int, dict, str]:
    out = tmp_path / "w"
    rc = main(["analyze", "--wind", "-o", str(out), "--seconds", "300", *extra])
    text = capsys.readouterr().out
    return rc, json.loads((out / "wind.json").read_text()), text


def test_the_wind_report_writes_its_files_and_a_line_per_goal(tmp_path, capsys):
    rc, m, text = _report(tmp_path, capsys)
    assert set(m) >= KEYS
    assert [g["name"] for g in m["goals"]] == GOALS
    assert m["settings"]["model"] == "atmospheric" and m["settings"]["speed_m_s"] == pytest.approx(9.35)
    lines = [ln for ln in text.splitlines() if ln.startswith(("PASS wind", "FAIL wind"))]
    assert len(lines) == len(GOALS)
    assert rc == (0 if all(g["passed"] for g in m["goals"]) else 1)
    for name in ("wind.html", "wind_spectra.png", "wind_coherence.png", "wind_autocorrelation.png",
                 "wind_profile.png", "wind_gust.png", "wind_tree_row.png"):
        assert (tmp_path / "w" / name).stat().st_size > 1000
    by = {g["name"]: g for g in m["goals"]}
    # what the atmospheric model holds by construction, even in 5 minutes
    assert by["no_loop"]["passed"] and by["gust_travel"]["passed"] and by["profile"]["passed"]
    # the coherence goal is against Mann's tensor, the model the box is synthesised from; IEC's beside it
    c = m["coherence"]
    assert c["model"] == "mann"
    worst = max(max(abs(a - b) for a, b in zip(r["measured"], r["mann"])) for r in c["goal_rows"])
    assert by["coherence"]["value"] == pytest.approx(worst)
    assert "Mann's tensor" in by["coherence"]["line"] and "IEC 61400-1" in by["coherence"]["line"]
    # at a 10 m canopy the two models of IEC 61400-1 disagree (5 m, 0.2 Hz: Mann 0.06, IEC 0.28)
    assert c["mann_vs_iec_worst"] > 0.15
    assert any(n.startswith("IEC 61400-1's exponential coherence") for n in m["notes"])
    # trees 40 m apart across the wind no longer sway together (measured 0.08; the paper's wind 0.98)
    row = m["tree_row"]
    assert by["tree_row"]["passed"] and row["runs"]["atmospheric"]["msc_40m"] < 0.3
    assert row["runs"]["paper"]["msc_40m"] > 0.8
    assert row["trees"] == 5 and row["seconds"] == pytest.approx(60.0)


def test_the_paper_fields_loop_fails_the_no_loop_check(tmp_path, capsys):
    rc, m, text = _report(tmp_path, capsys, "--wind-model", "paper")
    by = {g["name"]: g for g in m["goals"]}
    assert rc == 1
    assert not by["no_loop"]["passed"]
    assert by["no_loop"]["value"] > 0.8  # 128 m / 9.35 m/s: the field comes back every 13.7 s
    assert not by["profile"]["passed"]  # no height profile either
    # the paper's textures do not change across the wind: a row of trees 40 m apart sways as one
    assert not by["tree_row"]["passed"] and by["tree_row"]["value"] > 0.8
    assert "FAIL wind no loop" in text


def test_wind_report_flag_and_wind_name_keep_their_meanings():
    p = build_parser()
    a = p.parse_args(["analyze", "--wind", "-o", "x"])
    assert a.wind == options.WIND_REPORT
    a = p.parse_args(["analyze", "--wind", "gentle-breeze", "-o", "x"])
    assert a.wind == "gentle-breeze" and not a.wind_report  # the paper's analysis, in that wind
    a = p.parse_args(["analyze", "--wind-report", "--wind", "gale", "-o", "x"])
    assert a.wind == "gale" and a.wind_report
    a = p.parse_args(["analyze", "-o", "x", "--wind"])
    assert a.wind == options.WIND_REPORT


def test_the_report_refuses_a_short_run_in_one_line(tmp_path, capsys):
    assert main(["analyze", "--wind", "-o", str(tmp_path / "w"), "--seconds", "10"]) == 2
    err = capsys.readouterr().err
    assert "--seconds" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "w").exists()


@pytest.mark.parametrize("argv, msg", [
    (["--seeds", "2"], "--seeds: not with the wind report"),
    (["--no-calm"], "--no-calm: not with the wind report"),
    (["--warmup", "3"], "--warmup: not with the wind report"),
    (["--dt", "0.5"], "--dt: got 0.5, expected a number <= 0.2"),
])
def test_the_claims_options_are_refused_by_the_wind_report(tmp_path, capsys, argv, msg):
    assert main(["analyze", "--wind-report", *argv, "-o", str(tmp_path / "w")]) == 2
    err = capsys.readouterr().err.strip()
    assert msg in err and "\n" not in err
    assert not (tmp_path / "w").exists()


def test_a_short_sample_that_fails_says_it_is_short():
    from treesway.analysis.windfield import SETTLED_SECONDS, WindReportParams, measure_wind
    from treesway.wind import named_wind

    m = measure_wind(named_wind("fresh breeze"), WindReportParams(seconds=120.0)).metrics
    failed = {g["name"] for g in m["goals"] if not g["passed"]}
    short = [n for n in m["notes"] if "is a short sample" in n]
    assert bool(short) == bool(failed & {"spectra", "coherence"})
    assert 120.0 < SETTLED_SECONDS


def test_the_row_coherence_estimator_tells_shared_sway_from_unrelated_sway():
    import numpy as np

    from treesway.analysis.windfield import _msc

    rng = np.random.default_rng(3)
    n, nseg = 1440, 240  # 60 s at 24 frames/s, 10 s segments: as the tree row
    common = rng.standard_normal(n)
    x = np.stack([common + 0.1 * rng.standard_normal(n), common + 0.1 * rng.standard_normal(n),
                  rng.standard_normal(n)])
    c = _msc(x, [(0, 1), (0, 2)], nseg)[:, 1:60]
    assert c[0].mean() > 0.95  # the same sway
    assert 0.03 < c[1].mean() < 0.2  # unrelated: the estimator's floor for 11 segments, about 0.1


def test_seed_picks_the_wind_reports_field_and_is_refused_elsewhere(tmp_path, capsys):
    """``--seed N`` is the sampled field's seed (``--seeds`` is the claims' count,
    which argparse used to take ``--seed`` for); the claims and the field
    report refuse it, naming --seeds."""
    from treesway.cli.main import main

    assert main(["analyze", "--wind", "--seed", "2", "--seconds", "120", "-o", str(tmp_path / "w")]) in (0, 1)
    m = json.loads((tmp_path / "w" / "wind.json").read_text())
    assert m["settings"]["seed"] == 2
    capsys.readouterr()
    for argv in (["analyze", "--seed", "1"], ["analyze", "--field", "--seed", "1"]):
        assert main([*argv, "-o", str(tmp_path / "x")]) == 2
        assert "--seed: only with the wind report" in capsys.readouterr().err
        assert not (tmp_path / "x").exists()
    assert main(["analyze", "--wind", "--seed", "-1", "-o", str(tmp_path / "y")]) == 2
    assert "--seed" in capsys.readouterr().err
