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
