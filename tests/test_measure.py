"""The tip statistics ``simulate`` and ``analyze`` report (treesway.measure)."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from treesway import measure
from treesway.measure import TipStats, wind_axes


def test_tip_rms_is_the_rms_about_each_tips_mean_on_the_wind_axes():
    rng = np.random.default_rng(0)
    frames = rng.normal(size=(40, 30, 3)) * np.array([0.3, 0.1, 0.2]) + rng.normal(size=(30, 3)) * 5
    d = np.array([1.0, 0.0, 1.0])
    r = measure.axis_rms(frames, d)
    x = np.einsum("fnj,aj->fna", frames, wind_axes(d))
    want = np.sqrt(((x - x.mean(0)) ** 2).mean(axis=(0, 1)))
    np.testing.assert_allclose([r["rms_downwind_m"], r["rms_crosswind_m"], r["rms_vertical_m"]], want, rtol=1e-9)
    assert r["rms_total_m"] == pytest.approx(np.sqrt((want ** 2).sum()), rel=1e-9)


def test_a_forest_sized_frame_accumulates_on_every_thread_with_the_same_bits():
    """From PARALLEL_ROWS tips on the rows go to the threads: the sums are
    the serial pass's, bit for bit, on any thread count; ``add`` says whether
    every tip was finite."""
    rng = np.random.default_rng(1)
    n = measure.PARALLEL_ROWS + 7
    frames = rng.normal(size=(4, n, 3)) * 2 + 10
    sums = []
    before = numba.get_num_threads()
    try:
        for threads in sorted({1, numba.config.NUMBA_NUM_THREADS}):
            numba.set_num_threads(threads)
            s = TipStats(np.array([1.0, 0.0, 0.3]))
            assert all(s.add(f) for f in frames)
            sums.append((s._sum.copy(), s._sumsq.copy()))
    finally:
        numba.set_num_threads(before)
    serial = [np.zeros((n, 3)), np.zeros((n, 3))]
    for f in frames:
        measure._accumulate(f, frames[0], wind_axes(np.array([1.0, 0.0, 0.3])), *serial)
    for got in sums:
        np.testing.assert_array_equal(got[0], serial[0])
        np.testing.assert_array_equal(got[1], serial[1])
    assert np.abs(serial[1]).max() > 0  # the frames moved: the check can fail
    for rows in (10, n):  # the serial and the parallel pass both see a tip that is not finite
        s = TipStats(np.array([1.0, 0.0, 0.0]))
        assert s.add(frames[0][:rows])
        bad = frames[1][:rows].copy()
        bad[rows // 2, 1] = np.nan
        assert not s.add(bad)
        bad[rows // 2, 1] = np.inf
        assert not s.add(bad)


def test_top_sway_of_a_known_motion_is_its_offset_and_its_rms():
    """A top 0.3 m downwind of rest (wind toward +Z) swaying 0.2 m
    sinusoidally across and 0.1 m along: lean 0.3 m, RMS sqrt(0.2^2/2 +
    0.1^2/2); a second tree still at rest: lean 0, RMS 0."""
    from treesway.measure import TopSway

    rest = np.array([[1.0, 10.0, 2.0], [5.0, 8.0, 0.0]])
    sway = TopSway(rest, np.array([0.0, 0.0, 1.0]))
    for k in range(400):
        ph = 2 * np.pi * k / 40
        sway.add(rest + np.array([[0.2 * np.sin(ph), 0.0, 0.3 + 0.1 * np.cos(ph)], [0.0, 0.0, 0.0]]))
    r = sway.result()
    want = np.sqrt(0.2**2 / 2 + 0.1**2 / 2)
    assert r["top_lean_downwind_m"] == pytest.approx(0.3 / 2, abs=1e-12)  # the mean over the two trees
    assert r["top_rms_max_m"] == pytest.approx(want, rel=1e-9)
    assert r["top_rms_m"] == pytest.approx(want / 2, rel=1e-9)


def test_tree_tops_are_each_trees_highest_tip():
    from treesway import forest, preset
    from treesway.measure import tree_tops

    a, b = preset("small"), preset("sapling")
    m = forest([a, b], np.array([[0.0, 0, 0], [8.0, 0, 0]]))
    term = m.terminal
    top = tree_tops(m, term)
    assert top.shape == (2,)
    for t in range(2):
        mine = term[m.branch_tree[term] == t]
        assert term[top[t]] == mine[np.argmax(m.branch_tip[mine, 1])]


def test_simulate_reports_the_tree_tops_lean_downwind_in_a_steady_wind():
    """Steady wind (no turbulence) from either side: the top leans downwind
    (a positive lean along the wind's own axis) and hardly sways about it."""
    from treesway import DynamicsParams, Scene, WindParams, preset
    from treesway.cli.simulate import run_summary

    m = preset("small")
    leans = []
    for deg in (0.0, 180.0):
        sc = Scene(m, WindParams(speed=6.0, turbulence=0.0, direction_deg=deg), DynamicsParams())
        out = run_summary(sc, 6.0, 1 / 30, warmup=3.0, progress=False)
        assert out["top_lean_downwind_m"] > 0.01, out
        assert out["top_rms_m"] < 0.2 * out["top_lean_downwind_m"], out
        assert out["top_rms_max_m"] == pytest.approx(out["top_rms_m"])  # one tree
        leans.append(out["top_lean_downwind_m"])
    calm = run_summary(Scene(m, WindParams(speed=0.0, turbulence=0.0), DynamicsParams()), 3.0, 1 / 30,
                       warmup=1.0, progress=False)
    assert abs(calm["top_lean_downwind_m"]) < 0.1 * min(leans), (calm, leans)
