"""The paper's three claims and the goals of branch-branch contact, as
``treesway analyze`` checks them (per seed), each with a printable PASS/FAIL
line; see :data:`~treesway.analysis.common.DEFINITIONS`."""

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


GOAL_REDUCTION = 5.0
"""Collisions must cut the interpenetrations per second at least this many times."""
GOAL_COST_SHARE = 0.25
"""The contact pass may cost at most this share of the aero step it follows."""


def check_goals(collisions: dict[str, Any], overlapping_at_rest: int, claims: list[dict[str, Any]],
                cost: dict[str, Any] | None, case: str = "aero-leafy") -> list[dict[str, Any]]:
    """The goals of branch-branch contact, judged on ``case`` (the paper's
    method) per seed: interpenetrations per second at least
    :data:`GOAL_REDUCTION` times fewer than without collisions; no pair of
    branches overlapping at rest; the claims still passing with collisions;
    the contact pass at most :data:`GOAL_COST_SHARE` of the aero step;
    neighbouring branches moving in opposite directions still 0 % of pairs.
    Each entry: name, passed, its numbers and a printable line."""
    c = collisions.get(case)
    out: list[dict[str, Any]] = []
    if c is not None:
        on, off = c["interpenetrations_per_s"]["per_seed_on"], c["interpenetrations_per_s"]["per_seed_off"]
        ok = [a <= b / GOAL_REDUCTION for a, b in zip(on, off)]
        cross = c.get("crossings_per_s", {})
        out.append({
            "name": "collisions cut interpenetrations", "passed": bool(ok) and all(ok), "per_seed_passed": ok,
            "per_seed_on": on, "per_seed_off": off,
            "line": f"goal 1 (collisions: interpenetrations/s >= {GOAL_REDUCTION:g}x fewer than without, {case}): "
                    + "; ".join(f"seed {i}: {b:.2f}/s -> {a:.2f}/s" for i, (a, b) in enumerate(zip(on, off)))
                    + (f" (passes between frames {cross['off']:.2f}/s -> {cross['on']:.2f}/s)" if cross else ""),
        })
    out.append({
        "name": "no pairs overlapping at rest", "passed": overlapping_at_rest == 0,
        "overlapping_at_rest": int(overlapping_at_rest),
        "line": f"goal 2 (branch pairs overlapping at rest: 0): {int(overlapping_at_rest)}",
    })
    passed = [bool(x["passed"]) for x in claims]
    out.append({
        "name": "the claims pass with collisions", "passed": all(passed) and bool(passed),
        "line": f"goal 3 (the three claims pass with collisions on): {sum(passed)} of {len(passed)} pass",
    })
    if cost is not None:
        share = float(cost["share_of_aero_step"])
        out.append({
            "name": "the contact pass is cheap", "passed": share <= GOAL_COST_SHARE, "share": share,
            # a timing on this machine, not physics: reported, but it does not set the exit status
            "timing": True,
            "line": f"goal 4 (contact pass <= {GOAL_COST_SHARE * 100:g} % of the aero step): {share * 100:.1f} % "
                    f"({cost['contact_pass_ms_per_frame']:.3f} ms against {cost['aero_step_ms_per_frame']:.3f} ms "
                    f"a frame of {cost['dt_s'] * 1e3:.1f} ms, {cost['substeps_per_frame']} sub-steps; a timing "
                    "on this machine: not in the exit status)",
        })
    if c is not None:
        sh_on, sh_off = c["opposite_share"]["per_seed_on"], c["opposite_share"]["per_seed_off"]
        out.append({
            "name": "neighbours do not move in opposite directions", "passed": all(x == 0.0 for x in sh_on),
            "per_seed_on": sh_on, "per_seed_off": sh_off,
            "line": f"goal 5 (neighbouring pairs moving in opposite directions: 0 %, {case}): "
                    + "; ".join(f"seed {i}: {a * 100:.1f} % (without collisions {b * 100:.1f} %)"
                                for i, (a, b) in enumerate(zip(sh_on, sh_off))),
        })
    for g in out:  # a timing is no physics: SLOW, not FAIL, when it misses (the exit status leaves it out)
        g["line"] = ("PASS " if g["passed"] else "SLOW " if g.get("timing") else "FAIL ") + str(g["line"])
    return out
