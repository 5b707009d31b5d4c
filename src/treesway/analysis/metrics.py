"""The numbers of ``treesway analyze``, under the names they had when they all
lived in this one module. They now live by what they measure:

- :mod:`treesway.analysis.common`: the cases, :class:`AnalysisParams`,
  :data:`DEFINITIONS`, :class:`AnalysisResult`;
- :mod:`treesway.analysis.cases`: one case and seed (:func:`run_case`), means over seeds;
- :mod:`treesway.analysis.probes`: noise exponents, the pluck and gust tests;
- :mod:`treesway.analysis.contacts`: the open problems (neighbours moving in
  opposite directions, interpenetration) and the collision comparison;
- :mod:`treesway.analysis.claims`: the paper's claims and the collision goals;
- :mod:`treesway.analysis.run`: :func:`run_analysis`, all of it in one call.

Typical use::

    params = AnalysisParams(seconds=40, seeds=3)
    result = run_analysis(preset("paper"), WindParams(), params)
    result.metrics["cases"]["aero-leafy"]["rms_vertical_m"]
    for claim in result.metrics["claims"]: print(claim["line"])
"""

from __future__ import annotations

from .cases import plane_diagnostics, run_case, summarize
from .claims import check_claims
from .common import (
    CASES,
    DEFINITIONS,
    PAPER_WIND,
    AnalysisParams,
    AnalysisResult,
    CaseRun,
    leafy_and_leafless,
    paper_wind,
)
from .contacts import (
    Interpenetration,
    interpenetration_reference,
    neighbour_opposition,
    neighbour_pairs,
    segment_distance,
)
from .probes import gust_test, noise_check, pick_pluck_branches, pluck, pluck_schedule, xcorr_lag_by_depth
from .run import n_ticks, run_analysis

__all__ = [
    "CASES", "DEFINITIONS", "PAPER_WIND", "AnalysisParams", "AnalysisResult", "CaseRun", "Interpenetration",
    "check_claims", "gust_test", "interpenetration_reference", "leafy_and_leafless", "n_ticks",
    "neighbour_opposition", "neighbour_pairs", "noise_check", "paper_wind", "pick_pluck_branches",
    "plane_diagnostics", "pluck", "pluck_schedule", "run_analysis", "run_case", "segment_distance", "summarize",
    "xcorr_lag_by_depth",
]
