"""The paper's three claims as ``treesway analyze`` checks them, per seed,
each with a printable PASS/FAIL line; see
:data:`~treesway.analysis.common.DEFINITIONS`."""

from __future__ import annotations

from typing import Any

from .common import ratio


def check_claims(cases: dict[str, Any], gust: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The issue's three claims, per seed. Each entry: name, passed, per-seed values and a printable line."""
    def ps(case: str, key: str) -> list[float]:
        return list(cases[case]["per_seed"][key])

    n = len(ps("aero-leafy", "rms_vertical_m"))
    out: list[dict[str, Any]] = []
    a_v, n_v = ps("aero-leafy", "rms_vertical_m"), ps("aero-leafy-nolift", "rms_vertical_m")
    a_vr, s_vr = ps("aero-leafy", "vertical_ratio"), ps("spring-leafy", "vertical_ratio")
    lift_ratio = [ratio(a, b) for a, b in zip(a_v, n_v)]
    ok1 = [lift_ratio[i] >= 1.2 and a_vr[i] > s_vr[i] for i in range(n)]
    out.append({
        "name": "lift makes branches rise and sink", "passed": all(ok1), "per_seed_passed": ok1,
        "aero_over_nolift_vertical": lift_ratio, "aero_vertical_ratio": a_vr, "spring_vertical_ratio": s_vr,
        "line": "claim 1 (lift: aero vertical >= 1.2x nolift, vertical_ratio aero > spring): "
                + "; ".join(f"seed {i}: {lift_ratio[i]:.2f}x, {a_vr[i]:.2f} vs {s_vr[i]:.2f}" for i in range(n)),
    })
    l_t, a_t = ps("aero-leafless", "rms_total_m"), ps("aero-leafy", "rms_total_m")
    l_vr = ps("aero-leafless", "vertical_ratio")
    tot = [ratio(a, b) for a, b in zip(l_t, a_t)]
    ok2 = [tot[i] <= 0.7 and l_vr[i] < a_vr[i] for i in range(n)]
    out.append({
        "name": "leafless trees sway less and flap less", "passed": all(ok2), "per_seed_passed": ok2,
        "leafless_over_leafy_total": tot, "leafless_vertical_ratio": l_vr, "leafy_vertical_ratio": a_vr,
        "line": "claim 2 (leafless: total <= 0.7x leafy, vertical_ratio leafless < leafy): "
                + "; ".join(f"seed {i}: {tot[i]:.2f}x, {l_vr[i]:.2f} vs {a_vr[i]:.2f}" for i in range(n)),
    })
    ok3 = [g["t_half_trunk_side_s"] > g["t_half_tips_s"] and g["final_downwind_trunk_side_m"] > 0
           and g["final_downwind_tips_m"] > 0 for g in gust]
    out.append({
        "name": "load propagates from tips to trunk", "passed": all(ok3) and len(ok3) > 0, "per_seed_passed": ok3,
        "t_half_tips_s": [g["t_half_tips_s"] for g in gust],
        "t_half_trunk_side_s": [g["t_half_trunk_side_s"] for g in gust],
        "line": "claim 3 (gust: trunk side later than tips, both downwind): "
                + "; ".join(f"seed {i}: {g['t_half_trunk_side_s'] * 1e3:.0f} ms vs {g['t_half_tips_s'] * 1e3:.0f} ms, "
                            f"{'downwind' if g['final_downwind_trunk_side_m'] > 0 else 'UPWIND'}"
                            for i, g in enumerate(gust)),
    })
    for c in out:
        c["line"] = ("PASS " if c["passed"] else "FAIL ") + str(c["line"])
    return out
