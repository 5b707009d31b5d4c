"""Numbers of ``treesway analyze``: the cases, their tip-motion statistics, the
noise-exponent check, the pluck and gust tests, the open problems, the claims.

Every definition used here is written out in :data:`DEFINITIONS` (the report
prints it). All quantities are SI: metres, seconds, newtons, hertz.

Typical use::

    params = AnalysisParams(seconds=40, seeds=3)
    result = run_analysis(preset("paper"), WindParams(), params)
    result.metrics["cases"]["aero-leafy"]["rms_vertical_m"]
    for claim in result.metrics["claims"]: print(claim["line"])
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from treesway import seeds, validate
from treesway.aero import plane_force
from treesway.dynamics import DynamicsParams, Simulator
from treesway.leaves import LeafParams
from treesway.measure import axis_rms, wind_axes
from treesway.model import TreeModel, without_leaves
from treesway.noise import NoiseBank, fit_spectral_exponent, welch_spectrum
from treesway.wind import WindField, WindParams

from . import CASE_NAMES

F64 = NDArray[np.float64]

CASES: dict[str, tuple[bool, str, bool]] = {
    # name: (leafy, method, lift)
    "aero-leafy": (True, "aero", True),
    "aero-leafless": (False, "aero", True),
    "spring-leafy": (True, "spring", True),
    "spring-leafless": (False, "spring", True),
    "aero-leafy-nolift": (True, "aero", False),
}
assert tuple(CASES) == CASE_NAMES

PAPER_WIND = WindParams()
"""The paper's wind: |W1| = 3.8 m/s, turbulence 2.2 m/s, beta = 3."""


@dataclass(frozen=True)
class AnalysisParams:
    """What ``analyze`` simulates and how it measures.

    Attributes:
        seconds: simulated time per case and seed after the warm-up, s. Default 40.
        warmup: simulated time discarded before measuring, s. Default 8 (a few
            decay times of the slowest limbs, about 1 Hz with 4 % damping plus
            aerodynamic damping).
        seeds: number of seeds (0 .. seeds-1) per case; each seed changes the
            wind textures and the baseline's noise, the tree stays. Default 3.
        dt: frame step, s (the dynamics sub-steps inside). Default 1/24.
        calm_factor: the calm comparison's turbulence as a fraction of the
            configured one. Default 0.2 (a fifth).
        calm: also run the calm comparison. Default True.
        neighbour_radius_m: two terminal branches are neighbours when one's rest
            tip is the other's nearest terminal tip and they are closer than
            this, m. Default 0.5.
        gust_seconds: length of the step gust of the propagation test, s. Default 3.
        gust_dt: sampling step of the gust and pluck tests, s. Default 1/240.
        gust_speed: size of the step gust, m/s; None means the configured
            turbulence amplitude (2.2 m/s for the paper's wind). Default None.
        pluck_deflection: pluck force as a fraction of ``k L`` (the force that
            would deflect the branch by that fraction of its length). Default 0.02.
        trajectory_tips: number of terminal tips drawn in the trajectory plots. Default 8.
    """

    seconds: float = 40.0
    warmup: float = 8.0
    seeds: int = 3
    dt: float = 1.0 / 24.0
    calm_factor: float = 0.2
    calm: bool = True
    neighbour_radius_m: float = 0.5
    gust_seconds: float = 3.0
    gust_dt: float = 1.0 / 240.0
    gust_speed: float | None = None
    pluck_deflection: float = 0.02
    trajectory_tips: int = 8

    def validated(self) -> AnalysisParams:
        validate.positive("--seconds", self.seconds, "s")
        validate.non_negative("--warmup", self.warmup, "s")
        validate.integer("--seeds", self.seeds, min=1, max=100)
        validate.number("--dt", self.dt, min=1e-4, max=0.5, unit="s")
        if self.seconds / self.dt < 16:
            raise validate.ParameterError(
                f"--seconds: got {self.seconds:g} s, expected at least 16 frames "
                f"({16 * self.dt:g} s at dt {self.dt:g} s)")
        validate.number("calm factor", self.calm_factor, min=0.0, max=1.0)
        validate.positive("neighbour radius", self.neighbour_radius_m, "m")
        validate.positive("gust seconds", self.gust_seconds, "s")
        validate.positive("gust dt", self.gust_dt, "s")
        if self.gust_speed is not None:
            validate.non_negative("gust speed", self.gust_speed, "m/s")
        validate.number("pluck deflection", self.pluck_deflection, min=1e-5, max=0.2)
        validate.integer("trajectory tips", self.trajectory_tips, min=1, max=64)
        return self


DEFINITIONS: dict[str, str] = {
    "cases": "aero-leafy: the paper's method (lift and drag on one plane per leaf cluster, loads passed tips to trunk, "
             "Newton + Euler). aero-leafless: the same on the bare skeleton (cylinder drag on the wood, no planes, "
             "so no lift). spring-leafy / spring-leafless: the earlier method (quasi-static Hooke springs under a "
             "horizontal drag load plus a 1/f^beta noise load). aero-leafy-nolift: the aero method with C_L = 0 "
             "everywhere (drag unchanged): the ablation that isolates lift. All cases use the same tree skeleton, "
             "the same wind textures and the same seeds.",
    "rms": "Tip RMS: for every terminal branch (no children), its tip position over the measured frames minus its own "
           "time mean, projected on downwind (the horizontal mean-wind direction), crosswind (horizontal, "
           "perpendicular: up x downwind) and vertical; rms_axis_m = sqrt(mean over tips and frames of the squared "
           "projection); rms_total_m = sqrt(sum of the three squares). Means over seeds; per-seed lists beside them.",
    "ratios": "vertical_ratio = rms_vertical_m / rms_downwind_m. perpendicular_ratio = sqrt(rms_crosswind_m^2 + "
              "rms_vertical_m^2) / rms_downwind_m. Both are computed per seed, then averaged.",
    "deflection": "mean_deflection_m: the mean over terminal tips of |time-mean tip position - rest tip position|, "
                  "the steady bend in the mean wind. motion_to_deflection = rms_total_m / mean_deflection_m: how much "
                  "a tree keeps moving compared with how far it bends and holds.",
    "spectra": "Power spectra: Welch (Hann window, linear detrend, 50 % overlap) of each terminal tip's displacement "
               "per axis and of the wind at each terminal tip, averaged over tips, seed 0.",
    "noise": "Spectral exponents: the wind's beta is fitted to the series a point moving through each texture at the "
             "mean speed sees (every row of the three textures along their shift axis, 1 sample per texel); the "
             "leaf noise's beta to the leaf noise tables (Welch + Hann, log-log line over 0.5 %-10 % of the sampling "
             "rate). Each is compared with its configured beta (wind: --beta; leaves: LeafParams.beta).",
    "pluck": "Pluck test: in still air, a world force perpendicular to the branch (its first bending axis) of "
             "pluck_deflection * k * L is applied at the tip of one branch through State.force_ext until the tree "
             "settles, then released; the branch's own bending u (in its pre-swing frame) rings freely. The "
             "frequency is the mean period between zero crossings of u, checked against the FFT peak; it is "
             "compared with model.branch_frequency_hz (the branch alone on its spring, with the effective mass of "
             "all it carries). The damping ratio comes from the logarithmic decrement of the peaks. limb: the "
             "thickest branch above the trunk; twig: the terminal branch of median natural frequency.",
    "gust": "Gust (load-propagation) test, per seed, aero-leafy: after the warm-up in the turbulent wind, the state "
            "is copied into two simulators with the same turbulence; in one the mean wind steps up by gust_speed "
            "downwind. The response of a branch is the difference between the two runs of its own bending "
            "(u_x e_x + u_z e_z, its tip displacement relative to its own base) projected on downwind, averaged "
            "per depth level, and normalised by its mean over the last third of the gust. t_half is the first "
            "time that response reaches half its final value. 'Tips' are the terminal branches; 'trunk side' "
            "the branches of depth 1-2 (the first limbs above the trunk).",
    "xcorr": "Cross-correlation lag by depth, aero-leafy seed 0: the per-depth mean downwind own bending against the "
             "crown-mean downwind wind at the terminal tips; lag of the largest correlation within 0-2 s, refined by "
             "a parabola through the three samples around the peak.",
    "neighbours": "Neighbouring terminal pairs: for each terminal branch, its nearest other terminal tip at rest, kept "
                  "if closer than neighbour_radius_m; each unordered pair counted once. Opposite directions: the "
                  "correlation over time of the two tips' velocity vectors, sum_t v_i.v_j / sqrt(sum_t |v_i|^2 "
                  "sum_t |v_j|^2), is negative. opposite_share: the share of pairs with a negative correlation; "
                  "opposite_frame_share: the share of (pair, frame) samples with v_i.v_j < 0 (0.5 for unrelated "
                  "motion).",
    "interpenetration": "Interpenetration: two branch segments that do not share a joint (neither parent and child nor "
                        "siblings) and are not already overlapping at rest, whose axes come closer than the sum of "
                        "their base radii at a frame. Exact segment-segment distances are computed at every frame "
                        "for the candidate pairs of a Verlet list: the pairs within 2 x skin of each other in the "
                        "pose of the last rebuild, rebuilt whenever a segment has moved more than the skin since "
                        "(the skin shrinks until the search fits a memory budget proportional to the tree's size). "
                        "An event is a pair starting to overlap; interpenetrations_per_s = events / measured "
                        "seconds; overlapping_pairs_mean = mean number of overlapping pairs per frame; "
                        "candidate_pairs = the largest candidate list; candidate_rebuilds = how often it was made.",
    "claims": "Claim 1 (lift makes branches rise and sink): aero-leafy's rms_vertical_m >= 1.2 x aero-leafy-nolift's "
              "AND aero-leafy's vertical_ratio > spring-leafy's. Claim 2 (leafless trees sway and flap less): "
              "aero-leafless's rms_total_m <= 0.7 x aero-leafy's AND aero-leafless's vertical_ratio < aero-leafy's. "
              "Claim 3 (load propagates): in the gust test the trunk-side t_half > the tips' t_half AND the "
              "trunk-side final response is downwind, like the tips'. Each is checked in every seed.",
    "diagnostics": "Plane diagnostics (aero-leafy, seed 0): normal_up_mean = mean vertical component of the "
                   "leaf-cluster plane normals at rest (leaves face the sky: near 1); normal_down_share = share "
                   "facing down; lift_coherence = std over time of the crown-summed vertical lift / sum over planes of "
                   "each plane's std (1: all clusters lift together; near 0: their lifts cancel in the loads that "
                   "limbs carry). lift_per_vertical_gust = mean over planes of the regression slope of the plane's "
                   "vertical lift on the vertical wind at it, N per m/s, against q S dC_L/dalpha / U for a plane "
                   "facing up.",
}


@dataclass
class CaseRun:
    """Raw series of one case and seed kept for the plots (seed 0 only)."""

    tips: F64  # (frames, n_term, 3) terminal tip positions, m
    wind: F64  # (frames, n_term, 3) wind at terminal tips, m/s
    depth_bend: F64  # (frames, n_level) mean downwind own bending per depth, m
    dt: float


@dataclass
class AnalysisResult:
    """Everything ``analyze`` measured. A notebook shows it as the claims and
    a table of the tip motion per case.

    Attributes:
        metrics: what ``metrics.json`` holds (SI units; see :data:`DEFINITIONS`).
        series: arrays for the plots.
    """

    metrics: dict[str, Any]
    series: dict[str, Any] = field(default_factory=dict)

    def _repr_html_(self) -> str:
        from .tables import result_html

        return result_html(self.metrics)


# ---------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------


def _wind_field(wind: WindParams, seed: int) -> WindField:
    """The wind of a seed, as :class:`treesway.scene.Scene` builds it."""
    return WindField(replace(wind, seed=seeds.wind_seed(wind.seed, seed)))


def _own_bending(state) -> F64:
    """(n, 3) each branch's tip displacement relative to its own base (its own bending), world, m."""
    return state.u[:, 0:1] * state.ex + state.u[:, 1:2] * state.ez


def _finite(x: float) -> float:
    x = float(x)
    return x if math.isfinite(x) else 0.0


def _ratio(a: float, b: float) -> float:
    return float(a / b) if b > 0 else 0.0


def leafy_and_leafless(model: TreeModel) -> tuple[TreeModel, TreeModel]:
    """The leafy tree and the same skeleton without leaves."""
    bare = without_leaves(model) if model.has_leaves else model
    return model, bare


def neighbour_pairs(rest_tips: F64, radius: float) -> NDArray[np.int64]:
    """(p, 2) unordered pairs (i < j) of tips where one is the other's nearest
    tip at rest and they are closer than ``radius`` m."""
    from scipy.spatial import cKDTree

    if rest_tips.shape[0] < 2:
        return np.zeros((0, 2), np.int64)
    d, j = cKDTree(rest_tips).query(rest_tips, k=2)
    i = np.arange(rest_tips.shape[0])
    keep = d[:, 1] < radius
    pairs = np.sort(np.stack([i[keep], j[keep, 1]], axis=1), axis=1)
    return np.unique(pairs, axis=0).astype(np.int64) if pairs.size else np.zeros((0, 2), np.int64)


def neighbour_opposition(tips: F64, pairs: NDArray[np.int64], dt: float) -> dict[str, float]:
    """Opposite-direction statistics of neighbouring terminal tips (see DEFINITIONS['neighbours'])."""
    if pairs.shape[0] == 0 or tips.shape[0] < 3:
        return {"n_pairs": 0, "opposite_share": 0.0, "opposite_frame_share": 0.0, "mean_correlation": 0.0,
                "p10_correlation": 0.0, "min_correlation": 0.0}
    vel = np.diff(tips, axis=0) / dt
    vi, vj = vel[:, pairs[:, 0]], vel[:, pairs[:, 1]]
    dots = np.sum(vi * vj, axis=2)  # (frames, pairs)
    corr = dots.sum(0) / np.sqrt(np.sum(vi**2, axis=(0, 2)) * np.sum(vj**2, axis=(0, 2)) + 1e-300)
    return {
        "n_pairs": int(pairs.shape[0]),
        "opposite_share": float(np.mean(corr < 0)),
        "opposite_frame_share": float(np.mean(dots < 0)),
        "mean_correlation": float(np.mean(corr)),
        "p10_correlation": float(np.percentile(corr, 10)),
        "min_correlation": float(np.min(corr)),
    }


def segment_distance(p0: F64, p1: F64, q0: F64, q1: F64) -> F64:
    """Shortest distances between segments ``p0-p1`` and ``q0-q1`` (..., 3), m
    (closest points with clamping, Ericson, Real-Time Collision Detection §5.1.9)."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a = np.sum(d1 * d1, -1)
    e = np.sum(d2 * d2, -1)
    f = np.sum(d2 * r, -1)
    c = np.sum(d1 * r, -1)
    b = np.sum(d1 * d2, -1)
    denom = a * e - b * b
    s = np.where(denom > 1e-12 * a * e, np.clip((b * f - c * e) / np.maximum(denom, 1e-300), 0.0, 1.0), 0.0)
    t = (b * s + f) / np.maximum(e, 1e-300)
    inv_a = 1.0 / np.maximum(a, 1e-300)
    s = np.where(t < 0, np.clip(-c * inv_a, 0.0, 1.0), np.where(t > 1, np.clip((b - c) * inv_a, 0.0, 1.0), s))
    t = np.clip(t, 0.0, 1.0)
    cp = p0 + d1 * s[..., None]
    cq = q0 + d2 * t[..., None]
    return np.linalg.norm(cp - cq, axis=-1)


class Interpenetration:
    """Counts branch-branch interpenetrations over a run (see DEFINITIONS['interpenetration']).

    Build once per model; then per run :meth:`begin`, :meth:`add` each frame's
    base and tip positions, and :meth:`result` (or :meth:`count` for arrays
    of frames). Memory is bounded by the input size: nothing is stored per
    frame, and the broad phase is a Verlet list -- sample points along every
    segment, the pairs of points closer than ``2 r_max + h + 2 skin`` in the
    pose of the last rebuild, rebuilt when any segment has moved more than
    ``skin`` since. The skin halves until the point pairs fit
    ``PAIR_BUDGET_PER_POINT`` per sample point (counted first, without
    making the list), and grows again when rebuilds come often. Whether a
    pair is at a joint is decided from ``branch_parent`` per candidate, never
    from a table of all sibling pairs.
    """

    PAIR_BUDGET_PER_POINT = 64
    POINTS_PER_BRANCH = 16  # on average at most; a long segment gets a coarser spacing

    _cand: NDArray[np.int64] | None
    _skin: float
    _frames_since: int
    _rebuilds: int
    _max_cand: int

    def __init__(self, model: TreeModel):
        self.model = model
        self.parent = model.branch_parent.astype(np.int64)
        self.radius = model.branch_radius
        self.base0 = model.branch_base
        self.tip0 = model.branch_tip
        self.r_max = float(self.radius.max())
        n = model.n_branch
        length = model.branch_length
        h = max(0.02, 0.5 * float(np.median(length)) / 4)
        if np.sum(np.ceil(length / h) + 1) > self.POINTS_PER_BRANCH * n + 1000:
            h = float(length.sum()) / (self.POINTS_PER_BRANCH * n)
        k = np.maximum(2, np.ceil(length / h).astype(np.int64) + 1)
        self._gaps = k - 1  # sample points along branch i: k[i], so k[i] - 1 gaps
        self.h = float(np.max(length / self._gaps))  # the largest spacing of sample points along a segment
        self._owner = np.repeat(np.arange(n), k)
        start = np.concatenate([[0], np.cumsum(k)[:-1]])
        self._s = (np.arange(int(k.sum())) - np.repeat(start, k)) / np.repeat(k - 1, k)  # 0..1 along the owner
        extent = float(np.ptp(np.concatenate([self.base0, self.tip0]), axis=0).max()) if n else 0.0
        self._skin0 = max(self.h, 0.05 * extent)
        rest = self._search(self.base0, self.tip0, 0.0)
        d0 = self._distance(rest, self.base0, self.tip0)
        self.overlapping_at_rest = int(np.sum(d0 < self.radius[rest[:, 0]] + self.radius[rest[:, 1]]))
        self.begin()

    # -- broad phase ---------------------------------------------------------

    def _points(self, base: F64, tip: F64) -> F64:
        o = self._owner
        return base[o] + self._s[:, None] * (tip[o] - base[o])

    @staticmethod
    def _distance(pairs: NDArray[np.int64], base: F64, tip: F64) -> F64:
        i, j = pairs[:, 0], pairs[:, 1]
        return segment_distance(base[i], tip[i], base[j], tip[j])

    def _tree(self, base: F64, tip: F64):
        """A k-d tree of the sample points in this pose, and the radius of the
        point-pair search for skin 0 (sample spacing from this pose: a
        segment keeps its length in a simulation, but not in every input)."""
        from scipy.spatial import cKDTree

        h = float(np.max(np.linalg.norm(tip - base, axis=1) / self._gaps))
        return cKDTree(self._points(base, tip)), 2 * self.r_max + max(h, self.h)

    def _search(self, base: F64, tip: F64, skin: float, tree=None) -> NDArray[np.int64]:
        """Branch pairs (i < j), not at a joint, whose segments (as capsules
        of their radii) are within ``2 skin`` of each other in this pose."""
        tree, r0 = self._tree(base, tip) if tree is None else tree
        raw = tree.query_pairs(r0 + 2 * skin, output_type="ndarray")
        if raw.size == 0:
            return np.zeros((0, 2), np.int64)
        o = self._owner
        a, b = o[raw[:, 0]], o[raw[:, 1]]
        del raw
        keep = a != b
        n = self.model.n_branch
        key = np.unique(np.minimum(a, b)[keep] * n + np.maximum(a, b)[keep])
        del a, b, keep
        pairs = np.stack([key // n, key % n], axis=1)
        p = self.parent
        i, j = pairs[:, 0], pairs[:, 1]
        joint = (p[j] == i) | (p[i] == j) | ((p[i] == p[j]) & (p[i] >= 0))
        pairs = pairs[~joint]
        if pairs.size == 0:
            return np.zeros((0, 2), np.int64)
        d = self._distance(pairs, base, tip)
        return pairs[d < self.radius[pairs[:, 0]] + self.radius[pairs[:, 1]] + 2 * skin].astype(np.int64)

    def _fits(self, tree, skin: float) -> bool:
        """The point pairs of this skin fit the budget (counted, not listed)."""
        kd, r0 = tree
        n_pairs = (int(kd.count_neighbors(kd, r0 + 2 * skin)) - kd.n) // 2
        return n_pairs <= self.PAIR_BUDGET_PER_POINT * kd.n

    def _rebuild(self, base: F64, tip: F64) -> None:
        if self._frames_since < 4:
            self._skin *= 2.0  # rebuilt often: a wider skin, if it fits
        skin = self._skin
        tree = self._tree(base, tip)
        while skin > 1e-3 * self.h and not self._fits(tree, skin):
            skin *= 0.5
        if skin <= 1e-3 * self.h:
            skin = 0.0
        self._skin = max(skin, 1e-3 * self.h)
        self._cand_skin = skin
        cand = self._search(base, tip, skin, tree)
        d_rest = self._distance(cand, self.base0, self.tip0)
        cand = cand[d_rest >= self.radius[cand[:, 0]] + self.radius[cand[:, 1]]]  # not overlapping at rest
        self._cand = cand
        self._cand_key = cand[:, 0] * self.model.n_branch + cand[:, 1]
        self._cand_limit = self.radius[cand[:, 0]] + self.radius[cand[:, 1]]
        self._ref_base, self._ref_tip = base.copy(), tip.copy()
        self._frames_since = 0
        self._rebuilds += 1
        self._max_cand = max(self._max_cand, int(cand.shape[0]))

    # -- per run ---------------------------------------------------------------

    def begin(self) -> None:
        """Start counting a new run."""
        self._skin = self._skin0
        self._cand = None
        self._frames_since = 1 << 30
        self._rebuilds = 0
        self._max_cand = 0
        self._prev = np.zeros(0, np.int64)  # keys of the pairs overlapping at the previous frame
        self._events = 0
        self._overlap_sum = 0
        self._frames = 0

    def add(self, base: F64, tip: F64) -> None:
        """One frame: ``base``, ``tip`` (n_branch, 3) positions, m."""
        if self._cand is None:
            self._rebuild(base, tip)
        else:
            moved = max(float(np.max(np.abs(base - self._ref_base).sum(1))),
                        float(np.max(np.abs(tip - self._ref_tip).sum(1))))  # >= the distance moved
            if moved > self._cand_skin:
                self._rebuild(base, tip)
        assert self._cand is not None
        self._frames_since += 1
        self._frames += 1
        if self._cand.shape[0] == 0:
            self._prev = np.zeros(0, np.int64)
            return
        over = self._distance(self._cand, base, tip) < self._cand_limit
        keys = self._cand_key[over]
        self._events += int(keys.size - np.isin(keys, self._prev, assume_unique=True).sum())
        self._overlap_sum += int(keys.size)
        self._prev = keys

    def result(self, dt: float) -> dict[str, float]:
        """The counts of the run since :meth:`begin`, frames ``dt`` s apart."""
        frames = max(self._frames, 1)
        return {
            "interpenetrations_per_s": self._events / (frames * dt),
            "events": self._events,
            "overlapping_pairs_mean": self._overlap_sum / frames,
            "candidate_pairs": self._max_cand,
            "candidate_rebuilds": self._rebuilds,
            "overlapping_at_rest": self.overlapping_at_rest,
        }

    def count(self, base: F64, tip: F64, dt: float) -> dict[str, float]:
        """``base``, ``tip``: (frames, n_branch, 3) positions, m."""
        self.begin()
        for f in range(base.shape[0]):
            self.add(base[f], tip[f])
        return self.result(dt)


def interpenetration_reference(model: TreeModel, base: F64, tip: F64, dt: float) -> dict[str, float]:
    """Plain version of :meth:`Interpenetration.count` (every pair, every
    frame; for small trees in tests): events and mean overlapping pairs."""
    n = model.n_branch
    par = model.branch_parent
    r = model.branch_radius
    b0, t0 = model.branch_base, model.branch_tip
    events = overlap = 0
    prev: set[tuple[int, int]] = set()
    for f in range(base.shape[0]):
        now = set()
        for i in range(n):
            for j in range(i + 1, n):
                if par[j] == i or par[i] == j or (par[i] == par[j] and par[i] >= 0):
                    continue
                if segment_distance(b0[i], t0[i], b0[j], t0[j]) < r[i] + r[j]:
                    continue  # overlapping at rest
                if segment_distance(base[f, i], tip[f, i], base[f, j], tip[f, j]) < r[i] + r[j]:
                    now.add((i, j))
        events += len(now - prev)
        overlap += len(now)
        prev = now
    frames = base.shape[0]
    return {"events": events, "overlapping_pairs_mean": overlap / frames,
            "interpenetrations_per_s": events / (frames * dt)}


# ---------------------------------------------------------------------------
# one case
# ---------------------------------------------------------------------------


def run_case(model: TreeModel, wind: WindParams, case: str, seed: int, params: AnalysisParams,
             tick: Callable[[int], None] | None = None, keep_series: bool = False,
             collisions: Interpenetration | None = None) -> tuple[dict[str, Any], CaseRun | None]:
    """Simulate one case and seed; return its metrics (and its raw series when asked)."""
    leafy, method, lift = CASES[case]
    field_ = _wind_field(wind, seed)
    sim = Simulator(model, field_, DynamicsParams(method=method, lift=lift), seed=seed)
    dt = params.dt
    n_warm = int(round(params.warmup / dt))
    n_meas = max(16, int(round(params.seconds / dt)))
    term = model.terminal
    axes = wind_axes(wind.direction)
    down = axes[0]
    depth = model.branch_depth
    n_level = model.n_level
    level_count = np.maximum(np.bincount(depth, minlength=n_level), 1)
    tips = np.empty((n_meas, term.size, 3))
    winds = np.empty((n_meas, term.size, 3)) if keep_series else None
    depth_bend = np.empty((n_meas, n_level))
    if collisions is not None:
        collisions.begin()  # fed frame by frame: nothing of all branches is stored per frame
    planes_n = np.empty((n_meas, model.n_plane, 3)) if (keep_series and model.n_plane and method == "aero") else None
    planes_w = np.empty_like(planes_n) if planes_n is not None else None
    for _ in range(n_warm):
        sim.step(dt)
        if tick:
            tick(1)
    st = sim.state
    for k in range(n_meas):
        sim.step(dt)
        tips[k] = st.tip[term]
        depth_bend[k] = np.bincount(depth, weights=_own_bending(st) @ down, minlength=n_level) / level_count
        if winds is not None:
            winds[k] = st.wind_at[term]
        if collisions is not None:
            collisions.add(st.pos, st.tip)
        if planes_n is not None and planes_w is not None:
            planes_n[k] = np.einsum("nij,nj->ni", st.rot[model.plane_branch], model.plane_normal)
            planes_w[k] = st.wind_at[model.plane_branch]
        if tick:
            tick(1)
    out: dict[str, Any] = axis_rms(tips, wind.direction)
    out["vertical_ratio"] = _ratio(out["rms_vertical_m"], out["rms_downwind_m"])
    out["perpendicular_ratio"] = _ratio(math.hypot(out["rms_crosswind_m"], out["rms_vertical_m"]),
                                        out["rms_downwind_m"])
    defl = np.linalg.norm(tips.mean(0) - model.branch_tip[term], axis=1)
    out["mean_deflection_m"] = float(defl.mean())
    out["motion_to_deflection"] = _ratio(out["rms_total_m"], out["mean_deflection_m"])
    out["finite"] = bool(np.isfinite(tips).all())
    pairs = neighbour_pairs(model.branch_tip[term], params.neighbour_radius_m)
    out["neighbours"] = neighbour_opposition(tips, pairs, dt)
    if collisions is not None:
        out["interpenetration"] = collisions.result(dt)
    if planes_n is not None and planes_w is not None:
        out["plane_diagnostics"] = plane_diagnostics(model, planes_n, planes_w, sim.params)
    series = None
    if keep_series:
        assert winds is not None
        series = CaseRun(tips=tips, wind=winds, depth_bend=depth_bend, dt=dt)
    return out, series


def plane_diagnostics(model: TreeModel, normals: F64, winds: F64, dyn: DynamicsParams) -> dict[str, float]:
    """How the leaf-cluster planes face and how coherently their lift adds up (DEFINITIONS['diagnostics'])."""
    rest_n = np.einsum("nij,nj->ni", model.branch_frame[model.plane_branch], model.plane_normal)
    area = np.broadcast_to(model.plane_area, normals.shape[:2])
    kw = dict(air_density=dyn.air_density, reconfig_speed=dyn.reconfig_speed, vogel_exponent=dyn.vogel_exponent)
    lift_y = (plane_force(normals, winds, area, dyn.coefficients, lift=True, **kw)
              - plane_force(normals, winds, area, dyn.coefficients, lift=False, **kw))[..., 1]
    per = lift_y.std(0)
    wy = winds[..., 1] - winds[..., 1].mean(0)
    ly = lift_y - lift_y.mean(0)
    slope = np.sum(wy * ly, 0) / np.maximum(np.sum(wy * wy, 0), 1e-300)
    speed = float(np.linalg.norm(winds, axis=2).mean())
    a = np.radians([-1.0, 1.0])
    dcl = float(np.diff(np.asarray(dyn.coefficients.cl(a), np.float64))[0] / np.diff(a)[0])
    return {
        "normal_up_mean": float(rest_n[:, 1].mean()),
        "normal_down_share": float(np.mean(rest_n[:, 1] < 0)),
        "lift_coherence": _ratio(float(lift_y.sum(1).std()), float(per.sum())),
        "lift_per_vertical_gust_N_per_mps": float(slope.mean()),
        "lift_per_vertical_gust_facing_up_N_per_mps":
            0.5 * dyn.air_density * speed * float(model.plane_area.mean()) * dcl,
    }


def summarize(per_seed: list[dict[str, Any]]) -> dict[str, Any]:
    """Means over seeds of the scalar metrics, plus per-seed lists."""
    keys = ["rms_downwind_m", "rms_crosswind_m", "rms_vertical_m", "rms_total_m", "vertical_ratio",
            "perpendicular_ratio", "mean_deflection_m", "motion_to_deflection"]
    out: dict[str, Any] = {k: float(np.mean([r[k] for r in per_seed])) for k in keys}
    out["per_seed"] = {k: [float(r[k]) for r in per_seed] for k in keys}
    out["finite"] = all(r["finite"] for r in per_seed)
    nb = [r["neighbours"] for r in per_seed]
    out["neighbours"] = {k: float(np.mean([x[k] for x in nb])) for k in nb[0]}
    out["neighbours"]["n_pairs"] = int(nb[0]["n_pairs"])
    out["neighbours"]["per_seed_opposite_share"] = [float(x["opposite_share"]) for x in nb]
    if "interpenetration" in per_seed[0]:
        ip = [r["interpenetration"] for r in per_seed]
        out["interpenetration"] = {k: float(np.mean([x[k] for x in ip])) for k in ip[0]}
        out["interpenetration"]["per_seed_per_s"] = [float(x["interpenetrations_per_s"]) for x in ip]
    if "plane_diagnostics" in per_seed[0]:
        out["plane_diagnostics"] = per_seed[0]["plane_diagnostics"]
    return out


# ---------------------------------------------------------------------------
# noise exponents
# ---------------------------------------------------------------------------


def noise_check(wind: WindParams, leaves: LeafParams | None = None, seed: int = 0) -> tuple[dict[str, Any], dict]:
    """Fitted spectral exponents of the wind turbulence and the leaf noise against their configured beta."""
    lp = (leaves or LeafParams()).validated()
    field_ = _wind_field(wind, seed)
    tex = field_.textures
    # rows along each texture's shift axis: A along x (axis 0), B along z (axis 1), C along z (axis 0)
    rows = np.concatenate([tex[0], tex[1].T, tex[2]], axis=0)
    n = rows.shape[1]
    fs_wind = max(wind.speed, 1e-9) / field_.texel  # samples per second a point sees
    if wind.turbulence > 0:
        beta_w = fit_spectral_exponent(rows, fs=fs_wind, nperseg=n)
        fw, pw = welch_spectrum(rows, fs=fs_wind, nperseg=n)
    else:
        beta_w, fw, pw = float("nan"), np.zeros(1), np.zeros(1)
    rng = seeds.rng(seed, "leaves")
    bank = NoiseBank(1, 1, lp.beta, lp.rate_hz, rng, n_tables=64, length=4096)
    beta_l = fit_spectral_exponent(bank.tables, fs=lp.rate_hz, nperseg=4096)
    fl, pl = welch_spectrum(bank.tables, fs=lp.rate_hz, nperseg=4096)
    out = {
        "wind": {"configured_beta": float(wind.beta), "fitted_beta": _finite(beta_w),
                 "error": _finite(beta_w - wind.beta), "series": int(rows.shape[0]), "samples_per_series": int(n)},
        "leaves": {"configured_beta": float(lp.beta), "fitted_beta": float(beta_l),
                   "error": float(beta_l - lp.beta), "series": int(bank.tables.shape[0]),
                   "samples_per_series": int(bank.tables.shape[1])},
    }
    return out, {"wind": (fw, pw), "leaves": (fl, pl)}


# ---------------------------------------------------------------------------
# pluck test
# ---------------------------------------------------------------------------


def pick_pluck_branches(model: TreeModel) -> dict[str, int]:
    """limb: the thickest non-root branch; twig: the terminal of median natural frequency."""
    nonroot = np.flatnonzero(model.branch_parent >= 0)
    if nonroot.size == 0:
        return {}
    limb = int(nonroot[np.argmax(model.branch_radius[nonroot])])
    term = model.terminal
    f = model.branch_frequency_hz[term]
    twig = int(term[np.argsort(f)[f.size // 2]])
    return {"limb": limb, "twig": twig}


def _zero_crossing_frequency(x: F64, dt: float) -> float:
    s = np.signbit(x)
    idx = np.flatnonzero(s[1:] != s[:-1])
    if idx.size < 3:
        return 0.0
    # linear interpolation of crossing times
    t = (idx + x[idx] / (x[idx] - x[idx + 1])) * dt
    return float((idx.size - 1) / (2.0 * (t[-1] - t[0])))


def pluck(model: TreeModel, branch: int, params: AnalysisParams,
          tick: Callable[[int], None] | None = None) -> tuple[dict[str, float], F64]:
    """Pluck one branch in still air; its free-oscillation frequency and damping."""
    f_model = float(model.branch_frequency_hz[branch])
    calm = WindField(WindParams(speed=0.0, turbulence=0.0))
    sim = Simulator(model, calm, DynamicsParams(method="aero"), seed=0)
    st = sim.state
    k = float(model.branch_stiffness[branch])
    length = float(model.branch_length[branch])
    dt = min(params.gust_dt, 1.0 / (40.0 * max(f_model, 1e-3)))
    f_slow = max(float(model.branch_frequency_hz[model.branch_parent >= 0].min()), 0.2)
    hold = 6.0 / f_slow
    ring = max(3.0, 10.0 / max(f_model, 0.1))
    st.force_ext[branch] = params.pluck_deflection * k * length * st.ex[branch]
    for _ in range(int(hold / 0.05)):
        sim.step(0.05)
    if tick:
        tick(1)
    st.force_ext[branch] = 0.0
    n = int(ring / dt)
    x = np.empty(n)
    for i in range(n):
        sim.step(dt)
        x[i] = st.u[branch, 0]
    f_zc = _zero_crossing_frequency(x - x[n // 2:].mean(), dt)
    pad = 1 << int(math.ceil(math.log2(8 * n)))
    spec = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(n), pad))
    freqs = np.fft.rfftfreq(pad, dt)
    f_fft = float(freqs[1 + np.argmax(spec[1:])])
    peaks = np.flatnonzero((x[1:-1] > x[:-2]) & (x[1:-1] >= x[2:]) & (x[1:-1] > 0)) + 1
    zeta = 0.0
    if peaks.size >= 3 and x[peaks[0]] > 0 and x[peaks[-1]] > 0:
        delta = math.log(x[peaks[0]] / x[peaks[-1]]) / (peaks.size - 1)
        zeta = delta / math.sqrt(4 * math.pi**2 + delta**2)
    if tick:
        tick(1)
    out = {"branch": int(branch), "depth": int(model.branch_depth[branch]),
           "radius_m": float(model.branch_radius[branch]), "length_m": length,
           "frequency_hz": f_zc if f_zc > 0 else f_fft, "frequency_fft_hz": f_fft,
           "model_frequency_hz": f_model, "ratio_to_model": _ratio(f_zc if f_zc > 0 else f_fft, f_model),
           "damping_ratio": float(zeta), "sample_dt_s": dt}
    return out, x


# ---------------------------------------------------------------------------
# gust test: load propagation
# ---------------------------------------------------------------------------


def gust_test(model: TreeModel, wind: WindParams, seed: int, params: AnalysisParams,
              tick: Callable[[int], None] | None = None) -> tuple[dict[str, Any], F64]:
    """Step gust on top of the turbulent wind, twin-run difference (DEFINITIONS['gust'])."""
    gust = wind.turbulence if params.gust_speed is None else params.gust_speed
    gust = max(gust, 0.5)  # a calm configured wind still gets a measurable gust
    field_a = _wind_field(wind, seed)
    dyn = DynamicsParams(method="aero", lift=True)
    sim = Simulator(model, field_a, dyn, seed=seed)
    n_warm = int(round(params.warmup / params.dt))
    for _ in range(n_warm):
        sim.step(params.dt)
    if tick:
        tick(1)
    axes = wind_axes(wind.direction)
    down = axes[0]
    # the step gust: the same wind, with W1 stronger downwind from the end of the warm-up on
    field_b = _wind_field(replace(wind, step_gust_mps=gust, step_gust_time_s=sim.state.time), seed)
    sim_b = Simulator(model, field_b, dyn, seed=seed, state=sim.state.copy())
    sim_a = Simulator(model, field_a, dyn, seed=seed, state=sim.state.copy())
    n = int(round(params.gust_seconds / params.gust_dt))
    depth = model.branch_depth
    n_level = model.n_level
    cnt = np.maximum(np.bincount(depth, minlength=n_level), 1)
    term = model.terminal
    resp = np.empty((n, n_level))
    resp_term = np.empty(n)
    vec_term = np.zeros(3)
    vec_trunk = np.zeros(3)
    trunk_side = (depth >= 1) & (depth <= 2)
    if not trunk_side.any():
        trunk_side = depth >= 0
    for i in range(n):
        sim_a.step(params.gust_dt)
        sim_b.step(params.gust_dt)
        d = _own_bending(sim_b.state) - _own_bending(sim_a.state)
        dd = d @ down
        resp[i] = np.bincount(depth, weights=dd, minlength=n_level) / cnt
        resp_term[i] = dd[term].mean()
        if i >= 2 * n // 3:
            vec_term += d[term].mean(0)
            vec_trunk += d[trunk_side].mean(0)
    if tick:
        tick(1)
    t = (np.arange(n) + 1) * params.gust_dt
    tail = slice(2 * n // 3, n)

    def t_half(x: F64) -> float:
        final = float(x[tail].mean())
        if final == 0:
            return float("nan")
        hit = np.flatnonzero(x / final >= 0.5)
        return float(t[hit[0]]) if hit.size else float("nan")

    trunk_resp = resp[:, np.unique(depth[trunk_side])].mean(1)
    per_depth = [t_half(resp[:, d]) for d in range(n_level)]
    out = {
        "gust_speed_mps": float(gust),
        "t_half_tips_s": _finite(t_half(resp_term)),
        "t_half_trunk_side_s": _finite(t_half(trunk_resp)),
        "t_half_by_depth_s": [_finite(x) for x in per_depth],
        "final_downwind_tips_m": float(resp_term[tail].mean()),
        "final_downwind_trunk_side_m": float(trunk_resp[tail].mean()),
        "direction_cosine": _ratio(float(vec_term @ vec_trunk),
                                   float(np.linalg.norm(vec_term) * np.linalg.norm(vec_trunk))),
    }
    strip = np.concatenate([resp, resp_term[:, None]], axis=1)
    return out, strip


def xcorr_lag_by_depth(depth_bend: F64, wind_down: F64, dt: float, max_lag_s: float = 2.0) -> list[float]:
    """Lag (s) of the largest correlation of each depth's bending with the wind, within 0..max_lag_s."""
    w = wind_down - wind_down.mean()
    n = w.size
    max_lag = max(2, min(int(max_lag_s / dt), n // 4))
    lags = []
    for d in range(depth_bend.shape[1]):
        x = depth_bend[:, d] - depth_bend[:, d].mean()
        den = math.sqrt(float(np.sum(x * x) * np.sum(w * w)))
        if den == 0:
            lags.append(0.0)
            continue
        c = np.array([np.sum(w[: n - k] * x[k:]) for k in range(max_lag + 1)]) / den
        j = int(np.argmax(c))
        frac = 0.0
        if 0 < j < max_lag:
            a, b, cc = c[j - 1], c[j], c[j + 1]
            den2 = a - 2 * b + cc
            frac = 0.5 * (a - cc) / den2 if den2 != 0 else 0.0
        lags.append(float((j + frac) * dt))
    return lags


# ---------------------------------------------------------------------------
# claims
# ---------------------------------------------------------------------------


def check_claims(cases: dict[str, Any], gust: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The issue's three claims, per seed. Each entry: name, passed, per-seed values and a printable line."""
    def ps(case: str, key: str) -> list[float]:
        return list(cases[case]["per_seed"][key])

    n = len(ps("aero-leafy", "rms_vertical_m"))
    out: list[dict[str, Any]] = []
    a_v, n_v = ps("aero-leafy", "rms_vertical_m"), ps("aero-leafy-nolift", "rms_vertical_m")
    a_vr, s_vr = ps("aero-leafy", "vertical_ratio"), ps("spring-leafy", "vertical_ratio")
    lift_ratio = [_ratio(a, b) for a, b in zip(a_v, n_v)]
    ok1 = [lift_ratio[i] >= 1.2 and a_vr[i] > s_vr[i] for i in range(n)]
    out.append({
        "name": "lift makes branches rise and sink", "passed": all(ok1), "per_seed_passed": ok1,
        "aero_over_nolift_vertical": lift_ratio, "aero_vertical_ratio": a_vr, "spring_vertical_ratio": s_vr,
        "line": "claim 1 (lift: aero vertical >= 1.2x nolift, vertical_ratio aero > spring): "
                + "; ".join(f"seed {i}: {lift_ratio[i]:.2f}x, {a_vr[i]:.2f} vs {s_vr[i]:.2f}" for i in range(n)),
    })
    l_t, a_t = ps("aero-leafless", "rms_total_m"), ps("aero-leafy", "rms_total_m")
    l_vr = ps("aero-leafless", "vertical_ratio")
    tot = [_ratio(a, b) for a, b in zip(l_t, a_t)]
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


# ---------------------------------------------------------------------------
# the whole analysis
# ---------------------------------------------------------------------------


def n_ticks(params: AnalysisParams, n_pluck: int) -> int:
    """Progress units of :func:`run_analysis`: one per simulated frame of the cases, two per pluck and gust."""
    per = int(round(params.warmup / params.dt)) + max(16, int(round(params.seconds / params.dt)))
    n_runs = len(CASES) * params.seeds * (2 if params.calm else 1)
    return per * n_runs + 2 * n_pluck + 2 * params.seeds


def run_analysis(model: TreeModel, wind: WindParams, params: AnalysisParams | None = None,
                 progress: bool = True) -> AnalysisResult:
    """Run every case, test and check; see the module docstring."""
    from tqdm import tqdm

    p = (params or AnalysisParams()).validated()
    wind = wind.validated()
    leafy, bare = leafy_and_leafless(model)
    models = {True: leafy, False: bare}
    plucks = pick_pluck_branches(leafy)
    n_pluck = 2 * len(plucks)
    bar = tqdm(total=n_ticks(p, n_pluck), desc="analyze", unit="frame", disable=not progress, leave=False,
               dynamic_ncols=True)
    tick = bar.update
    collide = {True: Interpenetration(leafy), False: Interpenetration(bare)}
    metrics: dict[str, Any] = {}
    series: dict[str, Any] = {"case_runs": {}, "calm_runs": {}}
    try:
        variants = [("cases", wind)]
        if p.calm:
            variants.append(("calm", replace(wind, turbulence=wind.turbulence * p.calm_factor)))
        for key, w in variants:
            block: dict[str, Any] = {}
            for case, (is_leafy, _method, _lift) in CASES.items():
                bar.set_description(f"{key}: {case}")
                per_seed = []
                for seed in range(p.seeds):
                    keep = seed == 0
                    r, s = run_case(models[is_leafy], w, case, seed, p, tick=tick, keep_series=keep,
                                    collisions=collide[is_leafy] if key == "cases" else None)
                    per_seed.append(r)
                    if s is not None:
                        series["case_runs" if key == "cases" else "calm_runs"][case] = s
                block[case] = summarize(per_seed)
            metrics[key] = block
        bar.set_description("gust test")
        gust, strips = [], []
        for seed in range(p.seeds):
            g, strip = gust_test(leafy, wind, seed, p, tick=tick)
            gust.append(g)
            strips.append(strip)
        series["gust_strip"] = strips[0]
        series["gust_dt"] = p.gust_dt
        bar.set_description("pluck test")
        pl: dict[str, Any] = {}
        series["pluck"] = {}
        for which, b in plucks.items():
            for is_leafy in (True, False):
                name = f"{which}-{'leafy' if is_leafy else 'leafless'}"
                r, x = pluck(models[is_leafy], b, p, tick=tick)
                pl[name] = r
                series["pluck"][name] = x
        bar.set_description("noise check")
        noise, spectra = noise_check(wind)
        series["noise_spectra"] = spectra
    finally:
        bar.close()
    run0 = series["case_runs"]["aero-leafy"]
    down = wind_axes(wind.direction)[0]
    lags = xcorr_lag_by_depth(run0.depth_bend, (run0.wind @ down).mean(1), run0.dt)
    metrics["noise"] = noise
    metrics["pluck"] = pl
    metrics["propagation"] = {
        "gust": {k: ([g[k] for g in gust]) for k in gust[0]},
        "xcorr_lag_by_depth_s": lags,
    }
    metrics["open_problems"] = {
        case: {"neighbours": metrics["cases"][case]["neighbours"],
               "interpenetration": metrics["cases"][case].get("interpenetration", {})}
        for case in CASES
    }
    metrics["claims"] = check_claims(metrics["cases"], gust)
    metrics["settings"] = {
        "tree": model.name, "n_branch": model.n_branch, "n_terminal": int(model.terminal.size),
        "n_leaf": model.n_leaf, "n_plane": model.n_plane,
        "wind": {"speed_mps": wind.speed, "direction_deg": wind.direction_deg, "turbulence_mps": wind.turbulence,
                 "beta": wind.beta},
        "calm_turbulence_mps": wind.turbulence * p.calm_factor if p.calm else None,
        "seconds": p.seconds, "warmup_s": p.warmup, "seeds": p.seeds, "dt_s": p.dt,
        "neighbour_radius_m": p.neighbour_radius_m, "trajectory_tips": p.trajectory_tips,
        "gust_seconds": p.gust_seconds, "gust_dt_s": p.gust_dt,
        "is_paper_setup": bool(model.name == "paper" and paper_wind(wind) and p.seeds >= 3),
    }
    metrics["definitions"] = DEFINITIONS
    return AnalysisResult(metrics=metrics, series=series)


def paper_wind(wind: WindParams) -> bool:
    """The configured wind is the paper's (speed, turbulence and beta)."""
    return (math.isclose(wind.speed, PAPER_WIND.speed) and math.isclose(wind.turbulence, PAPER_WIND.turbulence)
            and math.isclose(wind.beta, PAPER_WIND.beta))
