"""HTML tables of an analysis (no plotting library): the report and a
notebook's view of :class:`~treesway.analysis.common.AnalysisResult` share them."""

from __future__ import annotations

import html
from typing import Any

from . import CASE_NAMES

COLORS = {
    "aero-leafy": "#2b7a3d",
    "aero-leafless": "#8c6d46",
    "spring-leafy": "#3a6fb0",
    "spring-leafless": "#9aa9bf",
    "aero-leafy-nolift": "#d08a1e",
}
"""One colour per case, in plots and tables."""


def case_table(cases: dict[str, Any]) -> str:
    """Tip motion per case (RMS per axis in cm, ratios, mean deflection), one
    row per case; each cell's tooltip lists the per-seed values."""
    cols = [("rms_downwind_m", "downwind cm", 100), ("rms_crosswind_m", "crosswind cm", 100),
            ("rms_vertical_m", "vertical cm", 100), ("rms_total_m", "total cm", 100),
            ("vertical_ratio", "vertical_ratio", 1), ("perpendicular_ratio", "perpendicular_ratio", 1),
            ("mean_deflection_m", "mean deflection cm", 100), ("motion_to_deflection", "RMS / deflection", 1)]
    head = "<tr><th>case</th>" + "".join(f"<th>{h}</th>" for _, h, _ in cols) + "</tr>"
    rows = []
    for c in CASE_NAMES:
        v = cases[c]
        cells = "".join(
            f"<td title='per seed: {', '.join(f'{x * s:.3f}' for x in v['per_seed'][k])}'>{v[k] * s:.3f}</td>"
            for k, _, s in cols)
        rows.append(f"<tr><td style='color:{COLORS[c]};font-weight:600'>{c}</td>{cells}</tr>")
    return f"<table>{head}{''.join(rows)}</table>"


def claims_list(claims: list[dict[str, Any]]) -> str:
    """The claims (or the collision goals), one line each, marked PASS or FAIL."""
    def color(c: dict[str, Any]) -> str:  # a timing that misses (SLOW) is amber, not the red of a FAIL
        return "#1d6b2f" if c["passed"] else "#9a6700" if c.get("timing") else "#a2261b"

    items = "".join(f"<li style='color:{color(c)}'>{html.escape(c['line'])}</li>" for c in claims)
    return f"<ul>{items}</ul>"


def result_html(metrics: dict[str, Any]) -> str:
    """A short view of a result: the settings, the claims and the case table."""
    s = metrics.get("settings", {})
    w = s.get("wind", {})
    head = ""
    if s:
        head = (f"<p><b>treesway analyze</b>: tree {html.escape(str(s.get('tree')))} ({s.get('n_branch')} branches, "
                f"{s.get('n_leaf')} leaves); wind {w.get('speed_mps', float('nan')):g} m/s, turbulence "
                f"{w.get('turbulence_mps', float('nan')):g} m/s, beta {w.get('beta', float('nan')):g}; "
                f"{s.get('seeds')} seed(s) x {s.get('seconds', float('nan')):g} s</p>")
    parts = [head]
    if "claims" in metrics:
        parts.append(claims_list(metrics["claims"]))
    if metrics.get("goals"):
        parts.append(claims_list(metrics["goals"]))
    if "cases" in metrics:
        parts.append(case_table(metrics["cases"]))
    return "".join(parts)
