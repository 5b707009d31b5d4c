"""The field report: each species preset (and its leafless twin) in the
default mechanics (``full``, the trunk free) measured against the published
bands of whole-tree motion (``treesway analyze --field -o DIR``; the bands
and their sources in :data:`BANDS_TEXT` and docs/analysis.md).

What is measured, per species:

- ``f1``: the first whole-tree mode (:func:`treesway.trees.modes.mode_shapes`,
  the eigen-solve ``treesway info`` reports);
- crown spread / DBH: the mean of the crown's extents along x and z at rest
  over the trunk's diameter (trees of 10-25 m: the band is for grown trees);
- damping: a pluck in the first mode's shape (the trunk turned by
  :data:`PLUCK_RAD`) rings down in still air and in a steady 8 m/s wind; the
  ratio from the logarithmic decrement of the first mode's coordinate
  ``phi^T M u`` (which the other modes do not enter, to first order);
- ``n`` of the trunk-base moment ``M ~ U^n`` in steady winds of 3-10 m/s
  (:mod:`treesway.analysis.reconfiguration`, trunk held as the field
  measures it), leafy and leafless, and the leafy / leafless moment at
  :data:`LOAD_RATIO_SPEED`;
- in named (atmospheric) winds, several wind seeds: the tree top's sway (RMS
  of the horizontal displacement of the highest tip about its mean) in a
  fresh breeze, the turn of the terminal twigs' axes from rest (p99 over
  twigs and frames) in a fresh breeze and a gale, the largest bend of any
  branch on its own joint (``|u| / L``: a twig never folds past its parent)
  in a gale, and the trunk-base stress ``32 M / (pi d^3)`` in a strong
  breeze against the green wood's bending strength.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from treesway import validate
from treesway.dynamics import DynamicsParams, Simulator
from treesway.model import TreeModel, stem_links
from treesway.trees import make_tree
from treesway.trees.modes import joint_axes, mode_shapes
from treesway.trees.species import BROADLEAF_SWAY_HZ, SPECIES, conifer_band
from treesway.wind import WindField, WindParams, named_wind

from .common import F64
from .reconfiguration import base_moment, moment_exponent

PLUCK_RAD = 0.03
"""The trunk's turn at the start of a pluck, rad (about 1.7 degrees: the top
of a 17 m tree moves by some tens of centimetres, as in field plucks): its
top's displacement over its height (a trunk in links as a whole, not its
lowest link's turn)."""

DAMPING_WIND_M_S = 8.0
"""The steady wind of the in-wind pluck, m/s."""

LOAD_RATIO_SPEED = 8.0
"""The wind speed at which the leafy / leafless trunk-base moment is compared, m/s."""

SPEEDS = (3.0, 4.0, 5.0, 6.0, 8.0, 10.0)
"""The steady winds of the moment exponent, m/s."""

GREEN_MOR_PA = {
    "broadleaf": (51e6, "bigleaf maple, green: 51 MPa (Wood Handbook, USDA FPL 2010, table 5-3a)"),
    "birch": (44e6, "paper birch, green: 44 MPa (Wood Handbook, USDA FPL 2010, table 5-3a)"),
    "beech": (59e6, "American beech, green: 59 MPa (Wood Handbook, USDA FPL 2010, table 5-3a)"),
    "conifer": (39e6, "Sitka spruce, green: 39 MPa (Wood Handbook, USDA FPL 2010, table 5-3a)"),
    "sapling": (51e6, "a young maple, as bigleaf maple green: 51 MPa (Wood Handbook, USDA FPL 2010)"),
}
"""Green-wood modulus of rupture (bending strength) of each species' model, Pa, and its source."""

JACKSON = "Jackson et al. 2019 (temperate broadleaves 0.17-0.26 Hz), widened"
MILNE = "the conifer line f = 487 m/s x DBH/H^2 (Moore & Maguire 2004 form, Milne 1991) +- 30 %"
MOORE = "Moore & Maguire 2005; Milne 1991 (intact crowns 0.08 to near critical, mostly aerodynamic)"
ANGELOU = "Angelou et al. 2019 (oak: leafy 1.60-1.68, leafless 1.90-2.01), Vogel 1989"
RUDNICKI = "Rudnicki, Mitchell & Novak 2004 (conifer crowns, about 1-1.5)"
BEAUFORT = "Beaufort 5 (a 15-20 m tree's top sways by tens of centimetres)"
SPREAD = "Hemery, Savill & Pryor 2005; Coombes et al. 2019 (open-grown broadleaves)"

BANDS_TEXT = {
    "f1_hz": "the first whole-tree mode: broadleaves 0.15-0.6 Hz (" + JACKSON + "); conifers " + MILNE
             + "; the sapling its species band",
    "spread_over_dbh": "crown spread / DBH 20-30 for grown trees, 10-25 m (" + SPREAD + ")",
    "damping_still": "damping ratio of the first mode in still air >= 0.03 (" + MOORE + ")",
    "damping_wind": f"damping ratio in a steady {DAMPING_WIND_M_S:g} m/s wind 0.08-0.5, leafy (" + MOORE + ")",
    "n_leafy": "trunk-base moment exponent, leafy: broadleaves 1.5-1.8 (" + ANGELOU + "), conifers 1.0-1.6 ("
               + RUDNICKI + ")",
    "n_leafless": "trunk-base moment exponent, leafless 1.85-2.05 (" + ANGELOU + ")",
    "load_ratio": f"leafy / leafless trunk-base moment at {LOAD_RATIO_SPEED:g} m/s 2-3, deciduous",
    "top_rms_m": "tree-top sway RMS in a fresh breeze <= 0.5 m, trees of 10-25 m (" + BEAUFORT + ")",
    "twig_turn_fresh_deg": "terminal twigs' axis turn from rest, p99, fresh breeze <= 45 degrees",
    "twig_turn_gale_deg": "terminal twigs' axis turn from rest, p99, gale <= 70 degrees",
    "own_bend_gale_deg": "largest bend of a branch on its own joint in a gale < 90 degrees (never folds past "
                         "its parent)",
    "stress_ratio": "trunk-base bending stress / green-wood bending strength in a strong breeze < 1",
}


@dataclass(frozen=True)
class FieldParams:
    """Settings of the field report.

    Attributes:
        species: the species measured (names of
            :data:`treesway.trees.species.SPECIES`). Default all.
        seeds: wind seeds of the named-wind runs (0..seeds-1), 1-10. Default 3.
        seconds: simulated seconds measured per named-wind run, after
            ``warmup``, 5-600. Default 30.
        warmup: simulated seconds discarded first, 0-120. Default 5.
        dt: frame step, s. Default 1/30.
        dynamics: the mechanics measured. Default ``DynamicsParams(model="full",
            fix_roots=False)`` (contact on).
        settle_s, average_s: the moment runs' settling and averaging times, s.
            Default 15 and 8.
    """

    species: tuple[str, ...] = tuple(SPECIES)
    seeds: int = 3
    seconds: float = 30.0
    warmup: float = 5.0
    dt: float = 1.0 / 30.0
    dynamics: DynamicsParams = field(default_factory=lambda: DynamicsParams(model="full", fix_roots=False))
    settle_s: float = 15.0
    average_s: float = 8.0

    def validated(self) -> FieldParams:
        if not self.species:
            raise validate.ParameterError("species: got none, expected at least one species name")
        for s in self.species:
            validate.choice("species", s, tuple(SPECIES))
        validate.integer("seeds", self.seeds, min=1, max=10)
        validate.number("seconds", self.seconds, min=5.0, max=600.0, unit="s")
        validate.number("warmup", self.warmup, min=0.0, max=120.0, unit="s")
        validate.number("dt", self.dt, min=1e-3, max=0.1, unit="s")
        self.dynamics.validated()
        return self


def band_row(species: str, quantity: str, value: float, low: float, high: float, source: str,
             **extra: Any) -> dict:
    ok = bool(math.isfinite(value) and low <= value <= high)
    return {"species": species, "quantity": quantity, "value": float(value), "low": float(low),
            "high": float(high), "source": source, "pass": ok, **extra}


def crown_spread(model: TreeModel) -> float:
    """The mean of the crown's extents along x and z at rest, m."""
    pts = np.vstack([model.branch_base, model.branch_tip])
    return float(0.5 * (np.ptp(pts[:, 0]) + np.ptp(pts[:, 2])))


def f1_band(name: str, model: TreeModel) -> tuple[float, float, str]:
    if name == "conifer":
        lo, hi = conifer_band(float(model.branch_tip[:, 1].max()), 2.0 * float(model.branch_radius[0]))
        return lo, hi, MILNE
    b = SPECIES[name].sway_band_hz
    return b[0], b[1], JACKSON if b == BROADLEAF_SWAY_HZ else SPECIES[name].relation


def log_decrement_damping(q: F64) -> float:
    """The damping ratio from the positive peaks of a ringing signal ``q``
    (its mean removed): the logarithmic decrement over the first six peaks
    (or as many as there are, at least 3). NaN if it does not ring."""
    x = q - q[q.size // 2:].mean()
    pk = np.flatnonzero((x[1:-1] > x[:-2]) & (x[1:-1] >= x[2:]) & (x[1:-1] > 0)) + 1
    pk = pk[:6]
    if pk.size < 3 or x[pk[-1]] <= 0:
        return float("nan")
    d = math.log(x[pk[0]] / x[pk[-1]]) / (pk.size - 1)
    return d / math.sqrt(4 * math.pi**2 + d * d)


def trunk_top_move(model: TreeModel, u: F64, moving: NDArray[np.int64]) -> F64:
    """(3,) the displacement of the first tree's trunk top (the tip of its
    top link, :func:`treesway.model.stem_links`) for small joint
    coordinates ``u`` ((len(moving), 2), the state's ``u`` rows of the
    branches ``moving``), m, to first order."""
    full = np.zeros((model.n_branch, 2))
    full[moving] = u
    links = np.flatnonzero(stem_links(model) & (model.branch_tree == 0))
    w = joint_axes(model)
    top = model.branch_tip[links[-1]]
    move = np.zeros(3)
    for j in links:  # the top's velocity per unit rate of each link's two coordinates
        arm = top - model.branch_base[j]
        move += np.cross(w[j, 0], arm) * full[j, 0] + np.cross(w[j, 1], arm) * full[j, 1]
    return move


def pluck_scale(model: TreeModel, shape: F64, moving: NDArray[np.int64]) -> float:
    """The factor that turns the trunk by :data:`PLUCK_RAD` in the mode
    ``shape`` ((len(moving), 2)): its top moves by ``PLUCK_RAD`` times its
    length (a trunk of one link: its own turn, ``|u| / L``)."""
    root = shape[0] if moving[0] == 0 else np.zeros(2)
    links = np.flatnonzero(stem_links(model) & (model.branch_tree == 0))
    if links.size > 1 and moving[0] == 0:  # a trunk in links: as a whole, not its lowest link's turn
        length = float(model.branch_length[links].sum())
        root = np.array([float(np.linalg.norm(trunk_top_move(model, shape, moving))), 0.0]) * float(
            model.branch_length[0]) / length
    scale = PLUCK_RAD * float(model.branch_length[0]) / max(float(np.linalg.norm(root)), 1e-12)
    if not np.isfinite(scale) or np.linalg.norm(root) < 1e-12:
        scale = PLUCK_RAD * float(model.branch_length[0]) / float(np.abs(shape).max())
    return scale


def pluck_damping(model: TreeModel, speed: float, params: FieldParams) -> tuple[float, F64, float]:
    """A pluck in the first mode's shape about the equilibrium in a steady
    wind of ``speed`` m/s (0: still air): (damping ratio, the first mode's
    coordinate against time, sample step s)."""
    f, phi, M, moving = mode_shapes(model, 1, fix_roots=False)
    dyn = replace(params.dynamics, collisions=False)
    sim = Simulator(model, WindField(WindParams(speed=speed, turbulence=0.0)), dyn)
    dt = min(params.dt, 1.0 / (30.0 * float(f[0])))
    st = sim.state
    if speed > 0:
        for _ in range(int(round(params.settle_s / dt))):
            sim.step(dt)
    shape = phi[:, 0].reshape(-1, 2)
    st.u[moving] += pluck_scale(model, shape, moving) * shape
    mphi = M @ phi[:, 0]
    norm = float(phi[:, 0] @ mphi)
    n = int(round(max(8.0 / float(f[0]), 6.0) / dt))
    q = np.empty(n)
    for i in range(n):
        sim.step(dt)
        q[i] = float(st.u[moving].reshape(-1) @ mphi) / norm
    return log_decrement_damping(q), q, dt


def wind_run(model: TreeModel, wind: WindParams, params: FieldParams) -> dict[str, Any]:
    """One named-wind run: the top's horizontal displacement (frames, 2), the
    histogram of the terminal twigs' axis turns (1-degree bins, 0-180), the
    largest own-joint bend (degrees) and the largest trunk-base moment (N m)."""
    sim = Simulator(model, WindField(wind), params.dynamics)
    st = sim.state
    term = np.flatnonzero(model.branch_n_children == 0)
    ax0 = st.tip[term] - st.pos[term]
    ax0 /= np.linalg.norm(ax0, axis=1)[:, None]
    top = int(np.argmax(st.tip[:, 1]))
    top0 = st.tip[top].copy()
    hist = np.zeros(180, np.int64)
    tops, own_max, m_max = [], 0.0, 0.0
    dt = params.dt
    n_warm, n_meas = int(round(params.warmup / dt)), int(round(params.seconds / dt))
    for i in range(n_warm + n_meas):
        sim.step(dt)
        if i < n_warm:
            continue
        tops.append((st.tip[top] - top0)[[0, 2]])
        ax = st.tip[term] - st.pos[term]
        ax /= np.linalg.norm(ax, axis=1)[:, None]
        turn = np.degrees(np.arccos(np.clip(np.sum(ax * ax0, axis=1), -1.0, 1.0)))
        hist += np.bincount(np.minimum(turn.astype(np.int64), 179), minlength=180)
        own_max = max(own_max, float(np.degrees(np.max(np.linalg.norm(st.u, axis=1) / model.branch_length))))
        m_max = max(m_max, base_moment(model, sim))
    if not np.isfinite(st.tip).all():
        raise FloatingPointError("the field report's run went non-finite")
    return {"top": np.asarray(tops), "turn_hist": hist, "own_bend_max_deg": own_max, "moment_max_n_m": m_max,
            "dt": dt}


def percentile_of_hist(hist: F64, q: float) -> float:
    """The ``q``-th percentile of values binned in 1-degree bins (the bin's upper edge)."""
    c = np.cumsum(hist)
    return float(np.searchsorted(c, q / 100.0 * c[-1]) + 1)


@dataclass
class FieldResult:
    """What the report writes: ``metrics`` (field.json) and ``series`` (the plots)."""

    metrics: dict[str, Any]
    series: dict[str, Any]


def measure_species(name: str, params: FieldParams, tick: Callable[[], None] | None = None) -> tuple[list, dict]:
    """The bands of one species and its series for the plots."""
    tick = tick or (lambda: None)
    sp = SPECIES[name]
    model = make_tree(name)
    bare = make_tree(f"{name}-leafless")
    rows: list[dict] = []
    series: dict[str, Any] = {}
    height = float(model.branch_tip[:, 1].max())
    dbh = 2.0 * float(model.branch_radius[0])
    freqs, _, _, _ = mode_shapes(model, 5, fix_roots=False)
    series["modes_hz"] = freqs
    lo, hi, src = f1_band(name, model)
    rows.append(band_row(name, "f1_hz", float(freqs[0]), lo, hi, src))
    grown = 10.0 <= height <= 25.0
    if grown:
        rows.append(band_row(name, "spread_over_dbh", crown_spread(model) / dbh, 20.0, 30.0, SPREAD))
    tick()
    z0, q0, dt0 = pluck_damping(model, 0.0, params)
    z1, q1, dt1 = pluck_damping(model, DAMPING_WIND_M_S, params)
    series["decay"] = {"still": (q0, dt0, z0), "wind": (q1, dt1, z1)}
    rows.append(band_row(name, "damping_still", z0, 0.03, 1.0, MOORE))
    rows.append(band_row(name, "damping_wind", z1, 0.08, 0.5, MOORE))
    tick()
    held = replace(params.dynamics, fix_roots=True, collisions=False)
    kw = {"settle_s": params.settle_s, "average_s": params.average_s, "dt": params.dt}
    n_leafy, m_leafy = moment_exponent(model, held, SPEEDS, **kw)
    tick()
    n_bare, m_bare = moment_exponent(bare, held, SPEEDS, **kw)
    tick()
    series["moments"] = {"speeds": np.asarray(SPEEDS), "leafy": m_leafy, "leafless": m_bare,
                         "n_leafy": n_leafy, "n_leafless": n_bare}
    nb = (1.0, 1.6, RUDNICKI) if sp.params.get("architecture") == "excurrent" else (1.5, 1.8, ANGELOU)
    rows.append(band_row(name, "n_leafy", n_leafy, nb[0], nb[1], nb[2]))
    rows.append(band_row(f"{name}-leafless", "n_leafless", n_bare, 1.85, 2.05, ANGELOU))
    if sp.params.get("architecture") != "excurrent":
        k = SPEEDS.index(LOAD_RATIO_SPEED)
        rows.append(band_row(name, "load_ratio", float(m_leafy[k] / m_bare[k]), 2.0, 3.0, ANGELOU))
    runs: dict[str, list] = {"fresh breeze": [], "gale": [], "strong breeze": []}
    for wname in runs:
        for seed in range(params.seeds):
            runs[wname].append(wind_run(model, named_wind(wname, seed=seed), params))
            tick()
    fresh, gale, strong = runs["fresh breeze"], runs["gale"], runs["strong breeze"]
    top_rms = [float(np.sqrt(np.mean(np.sum((r["top"] - r["top"].mean(0)) ** 2, axis=1)))) for r in fresh]
    if grown:
        rows.append(band_row(name, "top_rms_m", max(top_rms), 0.0, 0.5, BEAUFORT, per_seed=top_rms))
    tf = [percentile_of_hist(r["turn_hist"], 99) for r in fresh]
    tg = [percentile_of_hist(r["turn_hist"], 99) for r in gale]
    rows.append(band_row(name, "twig_turn_fresh_deg", max(tf), 0.0, 45.0, "Beaufort 5", per_seed=tf))
    rows.append(band_row(name, "twig_turn_gale_deg", max(tg), 0.0, 70.0, "Beaufort 8", per_seed=tg))
    own = [r["own_bend_max_deg"] for r in gale]
    rows.append(band_row(name, "own_bend_gale_deg", max(own), 0.0, 90.0, "a twig never folds past its parent",
                         per_seed=own))
    mor, mor_src = GREEN_MOR_PA[name]
    stress = [32.0 * r["moment_max_n_m"] / (math.pi * dbh**3) for r in strong]
    rows.append(band_row(name, "stress_ratio", max(stress) / mor, 0.0, 1.0, mor_src,
                         stress_pa=max(stress)))
    series["top"] = fresh[0]["top"]
    series["top_dt"] = fresh[0]["dt"]
    series["turn_fresh"] = np.sum([r["turn_hist"] for r in fresh], axis=0)
    series["turn_gale"] = np.sum([r["turn_hist"] for r in gale], axis=0)
    series["size"] = {"height_m": height, "dbh_m": dbh, "spread_m": crown_spread(model)}
    return rows, series


def n_ticks(params: FieldParams) -> int:
    return len(params.species) * (4 + 3 * params.seeds)


def measure_field(params: FieldParams, tick: Callable[[], None] | None = None) -> FieldResult:
    """Every band of every species in ``params`` (see the module docstring)."""
    params = params.validated()
    rows: list[dict] = []
    series: dict[str, Any] = {}
    for name in params.species:
        r, s = measure_species(name, params, tick)
        rows += r
        series[name] = s
    settings = {"model": params.dynamics.model, "trunk": "held" if params.dynamics.fix_roots else "free",
                "collisions": params.dynamics.collisions, "seeds": params.seeds, "seconds": params.seconds,
                "warmup_s": params.warmup, "dt_s": params.dt, "wind_model": "atmospheric (named winds)",
                "species": list(params.species)}
    metrics = {"settings": settings, "bands": rows, "bands_text": BANDS_TEXT,
               "sizes": {k: v["size"] for k, v in series.items()}}
    return FieldResult(metrics, series)


def band_line(b: dict) -> str:
    """The report's PASS/FAIL line of a band."""
    v = b["value"]
    hi = "" if b["high"] >= 1.0 and b["quantity"] == "damping_still" else f"-{b['high']:g}"
    # a twig turn is a 1-degree bin's upper edge (:func:`percentile_of_hist`): whole degrees, not 3 decimals
    q = b["quantity"]
    unit = next((u for end, u in (("_hz", " Hz"), ("_deg", " deg"), ("_m", " m")) if q.endswith(end)), "")
    shown = f"{v:4.0f} deg" if q.startswith("twig_turn") else f"{v:8.3f}{unit}"
    return (f"{'PASS' if b['pass'] else 'FAIL'}  {b['species']:<18} {b['quantity']:<20} {shown}   "
            f"band {b['low']:g}{hi if hi else '+'}")

