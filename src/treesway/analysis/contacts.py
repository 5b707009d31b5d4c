"""The paper's two open problems as ``treesway analyze`` measures them:
neighbouring terminal branches moving in opposite directions
(:func:`neighbour_opposition`), and branches passing through each other
(:class:`Interpenetration`, independent of the contact model it judges: a
k-d tree and numpy distances, not :mod:`treesway.contacts`); and the contact
model against them: the cases with and without collisions side by side
(:func:`collision_comparison`) and what the contact pass costs
(:func:`collision_cost`). See :data:`~treesway.analysis.common.DEFINITIONS`."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from treesway.dynamics import DynamicsParams, Simulator
from treesway.model import TreeModel
from treesway.wind import WindParams

from .common import F64, AnalysisParams, ratio, wind_field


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
    return np.linalg.norm(segment_closest(p0, p1, q0, q1)[0], axis=-1)


def segment_closest(p0: F64, p1: F64, q0: F64, q1: F64) -> tuple[F64, F64, F64]:
    """Closest points of segments ``p0-p1`` and ``q0-q1`` (..., 3): the vector
    between them (from the second to the first, m) and their fractions s, t
    along each (0 at ``p0`` / ``q0``, 1 at ``p1`` / ``q1``)."""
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
    return cp - cq, s, t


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
        self._prev_base: F64 | None = None  # the previous frame's pose
        self._prev_tip: F64 | None = None
        self._crossings = 0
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
            self._prev_base, self._prev_tip = base.copy(), tip.copy()
            return
        dist = self._distance(self._cand, base, tip)
        over = dist < self._cand_limit
        keys = self._cand_key[over]
        self._events += int(keys.size - np.isin(keys, self._prev, assume_unique=True).sum())
        self._overlap_sum += int(keys.size)
        if self._prev_base is not None and self._prev_tip is not None:
            self._crossings += self._crossed(dist, over, base, tip)
        self._prev = keys
        self._prev_base, self._prev_tip = base.copy(), tip.copy()

    def _crossed(self, dist: F64, over: NDArray[np.bool_], base: F64, tip: F64) -> int:
        """Candidate pairs apart at this frame and the previous one that passed
        through each other in between: the vector between their closest points
        turned by more than 90 degrees while those points lay inside both
        segments, at both frames."""
        assert self._cand is not None and self._prev_base is not None and self._prev_tip is not None
        step = max(float(np.max(np.linalg.norm(base - self._prev_base, axis=1))),
                   float(np.max(np.linalg.norm(tip - self._prev_tip, axis=1))))
        near = ~over & (dist < self._cand_limit + 2.0 * step)  # close enough now to have passed through
        if not near.any():
            return 0
        i, j = self._cand[near, 0], self._cand[near, 1]
        v1, s1, t1 = segment_closest(base[i], tip[i], base[j], tip[j])
        v0, s0, t0 = segment_closest(self._prev_base[i], self._prev_tip[i], self._prev_base[j], self._prev_tip[j])
        inside = (s1 > 0) & (s1 < 1) & (t1 > 0) & (t1 < 1) & (s0 > 0) & (s0 < 1) & (t0 > 0) & (t0 < 1)
        apart_before = np.linalg.norm(v0, axis=1) >= self._cand_limit[near]
        return int(np.sum(inside & apart_before & (np.sum(v0 * v1, axis=1) < 0)))

    def result(self, dt: float) -> dict[str, float]:
        """The counts of the run since :meth:`begin`, frames ``dt`` s apart."""
        frames = max(self._frames, 1)
        return {
            "interpenetrations_per_s": self._events / (frames * dt),
            "events": self._events,
            "crossings_per_s": self._crossings / (frames * dt),
            "crossings": self._crossings,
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
# the collision comparison
# ---------------------------------------------------------------------------


def time_contact_split(sim: Simulator, dt: float, warm: int, frames: int,
                       tick: Callable[[int], None] | None = None, single_list: bool = False) -> dict[str, float]:
    """Step ``sim`` (collisions off) with a separate contact pass after each
    frame -- what ``Simulator.step`` runs with collisions on -- for ``warm``
    frames, then ``frames`` frames with the two parts timed apart in CPU time
    of this process (less disturbed than the wall clock by other work on the
    machine; for a forest, both threads' time). ``tick(1)`` after the warm-up
    and after the measurement. ``single_list``: a forest's contact with one
    candidate list over all its trees (:class:`~treesway.contacts.Contacts`,
    the pass before :class:`~treesway.contacts.ForestContacts`), for
    comparison."""
    import time

    from treesway.contacts import Contacts, make_contacts

    make = Contacts if single_list else make_contacts
    contacts = make(sim.model, sim.params.contact, fix_roots=bool(sim.params.fix_roots),
                    whole_chains=sim.params.model == "full")
    st = sim.state
    for _ in range(warm):
        sim.step(dt)
        contacts.resolve(st)
    if tick:
        tick(1)
    t_step = t_pass = 0.0
    n0, r0 = contacts.total_contacts, contacts.rebuilds
    for _ in range(frames):
        t0 = time.process_time()
        sim.step(dt)  # the kernels: every aero sub-step of the frame
        t1 = time.process_time()
        contacts.resolve(st)  # what Simulator.step runs next when collisions are on
        t2 = time.process_time()
        t_step += t1 - t0
        t_pass += t2 - t1
    if tick:
        tick(1)
    return {
        "frames": frames, "dt_s": dt, "substeps_per_frame": sim.substeps(dt)[0],
        "aero_step_ms_per_frame": 1e3 * t_step / frames, "contact_pass_ms_per_frame": 1e3 * t_pass / frames,
        "share_of_aero_step": ratio(t_pass, t_step),
        "contacts_per_frame": (contacts.total_contacts - n0) / frames,
        "rebuilds_per_frame": (contacts.rebuilds - r0) / frames,
        "candidate_pairs": contacts.max_candidates,
    }


def collision_cost(model: TreeModel, wind: WindParams, params: AnalysisParams, seed: int = 0,
                   tick: Callable[[int], None] | None = None) -> dict[str, float]:
    """Computing time of the contact pass against the aero step it follows
    (DEFINITIONS['collisions']): aero-leafy with collisions, each frame split
    in its two parts (:func:`time_contact_split`)."""
    dyn = DynamicsParams(method="aero", model="paper", collisions=False)
    sim = Simulator(model, wind_field(wind, seed), dyn, seed=seed)
    dt = params.dt
    return time_contact_split(sim, dt, int(round(params.warmup / dt)), max(16, int(round(params.cost_seconds / dt))),
                              tick=tick)


def collision_comparison(cases: dict[str, Any], no_contact: dict[str, Any]) -> dict[str, Any]:
    """Per case, the interpenetrations, contacts, tip RMS and opposite-direction
    share with collisions (``cases``) and without (``no_contact``), side by side."""
    out: dict[str, Any] = {}
    for case, on in cases.items():
        off = no_contact.get(case)
        if off is None:
            continue
        ip_on, ip_off = on.get("interpenetration", {}), off.get("interpenetration", {})
        on_rate, off_rate = ip_on.get("per_seed_per_s", []), ip_off.get("per_seed_per_s", [])
        out[case] = {
            "interpenetrations_per_s": {"on": ip_on.get("interpenetrations_per_s", 0.0),
                                        "off": ip_off.get("interpenetrations_per_s", 0.0),
                                        "per_seed_on": on_rate, "per_seed_off": off_rate},
            "crossings_per_s": {"on": ip_on.get("crossings_per_s", 0.0), "off": ip_off.get("crossings_per_s", 0.0)},
            "overlapping_pairs_mean": {"on": ip_on.get("overlapping_pairs_mean", 0.0),
                                       "off": ip_off.get("overlapping_pairs_mean", 0.0)},
            "contacts_per_s": ip_on.get("contacts_per_s", 0.0),
            "rms_total_m": {"on": on["rms_total_m"], "off": off["rms_total_m"]},
            "vertical_ratio": {"on": on["vertical_ratio"], "off": off["vertical_ratio"]},
            "opposite_share": {"on": on["neighbours"]["opposite_share"], "off": off["neighbours"]["opposite_share"],
                               "per_seed_on": on["neighbours"]["per_seed_opposite_share"],
                               "per_seed_off": off["neighbours"]["per_seed_opposite_share"]},
        }
    return out
