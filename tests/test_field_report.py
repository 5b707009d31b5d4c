"""``treesway analyze --field``: the species against the field bands
(src/treesway/analysis/field.py). The whole report (five species, three wind
seeds) takes minutes; here the sapling, one seed, short runs, and the
measuring tools against analytic cases."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from treesway.analysis.field import (
    BANDS_TEXT,
    FieldParams,
    crown_spread,
    log_decrement_damping,
    percentile_of_hist,
    pluck_damping,
)
from treesway.cli.main import main
from treesway.trees import make_tree
from treesway.validate import ParameterError

KEYS = {"species", "quantity", "value", "low", "high", "source", "pass"}


def test_log_decrement_recovers_the_damping_of_a_damped_sinusoid():
    for zeta, tol in ((0.02, 0.01), (0.1, 0.01), (0.3, 0.05)):
        f, dt = 0.5, 1 / 60
        t = np.arange(int(20 / dt)) * dt
        wd = 2 * math.pi * f * math.sqrt(1 - zeta**2)
        q = np.exp(-zeta * 2 * math.pi * f * t) * np.cos(wd * t) + 0.3
        assert log_decrement_damping(q) == pytest.approx(zeta, rel=tol)
    assert math.isnan(log_decrement_damping(np.linspace(1.0, 0.0, 100)))  # no ringing, no figure


def test_percentile_of_binned_turns():
    values = np.concatenate([np.full(980, 3.2), np.full(20, 50.5)])
    hist = np.bincount(values.astype(int), minlength=180)
    assert percentile_of_hist(hist, 50) == 4.0 and percentile_of_hist(hist, 99) == 51.0


def test_crown_spread_of_a_known_tree():
    m = make_tree("broadleaf")
    pts = np.vstack([m.branch_base, m.branch_tip])
    assert crown_spread(m) == pytest.approx(0.5 * (np.ptp(pts[:, 0]) + np.ptp(pts[:, 2])))


def test_pluck_rings_at_the_first_mode_and_the_wind_damps_it():
    """The pluck in the first mode's shape rings at the eigen-solve's first
    frequency (zero crossings, within 3 %), with at least the structural
    damping in still air and more in an 8 m/s wind (aerodynamic damping)."""
    from treesway.trees.modes import mode_shapes

    m = make_tree("sapling")
    f1 = float(mode_shapes(m, 1)[0][0])
    p = FieldParams(species=("sapling",), seeds=1, seconds=5.0, settle_s=6.0)
    z0, q, dt = pluck_damping(m, 0.0, p)
    x = q - q[q.size // 2:].mean()
    up = np.flatnonzero((x[:-1] < 0) & (x[1:] >= 0))
    f_meas = (up.size - 1) / ((up[-1] - up[0]) * dt)
    assert f_meas == pytest.approx(f1, rel=0.03)
    z1, _, _ = pluck_damping(m, 8.0, p)
    assert 0.02 <= z0 <= 0.06 and z1 > 1.5 * z0


def test_sapling_field_bands(tmp_path):
    """The command writes field.json with the band rows, the plots and the
    page; the exit status says whether every band passed."""
    out = tmp_path / "field"
    rc = main(["analyze", "--field", "--species", "sapling", "--seeds", "1", "--seconds", "5", "--no-progress",
               "-o", str(out)])
    d = json.loads((out / "field.json").read_text())
    bands = d["bands"]
    assert bands and all(KEYS <= set(b) for b in bands)
    assert {b["quantity"] for b in bands} >= {"f1_hz", "damping_still", "damping_wind", "n_leafy", "n_leafless",
                                              "load_ratio", "twig_turn_fresh_deg", "twig_turn_gale_deg",
                                              "own_bend_gale_deg", "stress_ratio"}
    assert {b["quantity"] for b in bands} <= set(BANDS_TEXT)
    for b in bands:
        assert b["pass"] == (b["low"] <= b["value"] <= b["high"])
    assert rc == (0 if all(b["pass"] for b in bands) else 1)
    assert {p.name for p in out.iterdir()} >= {"field.json", "field.html", "field_spectra.png", "field_moments.png",
                                               "field_decays.png", "field_twigs.png"}
    assert "sapling-leafless" in {b["species"] for b in bands}
    n = {b["quantity"]: b["value"] for b in bands}
    assert n["n_leafless"] > n["n_leafy"]  # the leafy crown streamlines, the bare one does not


def test_field_params_and_flags_are_checked(tmp_path, capsys):
    with pytest.raises(ParameterError, match="species"):
        FieldParams(species=("oak",)).validated()
    with pytest.raises(ParameterError, match="seeds"):
        FieldParams(seeds=0).validated()
    for argv, msg in ((["--species", "oak"], "--species: got 'oak'"), (["--seeds", "0"], "--seeds"),
                      (["--seconds", "2"], "--seconds"), (["--wind", "gale"], "--wind: not with --field"),
                      # options that cannot apply were dropped: a PASS report about other trees than asked
                      (["--preset", "paper"], "--preset: not with --field"),
                      (["--tree", "t.json"], "--tree: not with --field"),
                      (["--wind-speed", "20"], "--wind-speed: not with --field"),
                      (["--beta", "2"], "--beta: not with --field"),
                      (["--no-full"], "--no-full: not with --field"),
                      (["--dt", "0.2"], "--dt: got 0.2, expected a number <= 0.1")):
        assert main(["analyze", "--field", *argv, "-o", str(tmp_path / "f")]) == 2
        assert msg in capsys.readouterr().err
        assert not (tmp_path / "f").exists()
    assert main(["analyze", "--species", "sapling", "-o", str(tmp_path / "g")]) == 2
    assert "only with --field" in capsys.readouterr().err
