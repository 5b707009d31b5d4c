"""The wind report's numbers (``treesway analyze --wind``): sample a wind
field on rows of points over time and compare it with what the atmosphere
does -- spectra and crosswind coherence against Mann's (1994) tensor, the
model the box is synthesised from (IEC 61400-1's exponential coherence beside
it, for reference), no loop in the autocorrelation, gusts that travel at the
convection speed and the mean height profile. No plotting here
(:mod:`treesway.analysis.wind_report` draws and writes).

Every goal is a number with a PASS/FAIL line; see :data:`WIND_GOALS`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from treesway import validate
from treesway.dynamics import DynamicsParams, Simulator
from treesway.model import forest
from treesway.trees.presets import make_tree
from treesway.wind import (
    SIGMA_RATIOS,
    WindField,
    WindParams,
    log_profile_shape,
    mann_length_scale,
    named_wind_intensity,
    sample_atmos_many,
    sample_wind_many,
)

F64 = NDArray[np.float64]

WIND_GOALS = {
    "spectra": "the Welch spectra of u, v and w at the canopy top within 20 % of the target (Mann 1994's 1-D spectra "
               "of the box's tensor, holding the variance sigma^2 over the frequencies the box resolves) in every "
               "band of 0.02-2 Hz",
    "coherence": "crosswind coherence of u within 0.1 of Mann's (1994) tensor -- the model the box is synthesised "
                 "from, with the same L, Gamma and U_c, continuous and without the box's bounds -- at 5, 20, 40 and "
                 "80 m, at each of the report's frequencies (IEC 61400-1's exponential model is shown beside it, "
                 "for reference: at a canopy a few metres high the two disagree by more than 0.1)",
    "no_loop": "the autocorrelation of u below 0.2 at every lag from 30 s to 10 min",
    "gust_travel": "a gust arrives 40 m downwind at 40 m / U_c +- 20 % (the lag of the peak cross-correlation of u)",
    "profile": "the mean along-wind speed at half the canopy height within 10 % of the profile formula",
    "tree_row": "trees in a row across the wind, 40 m apart, no longer sway together: the squared coherence of "
                "neighbours' crown sway along the wind (the mean along-wind displacement of each tree's branch "
                "tips), averaged over 0.1-0.5 Hz and over the neighbour pairs, below 0.3 (60 s of sway of 5 "
                "saplings; the estimator gives about 0.1 for two unrelated series of that length)",
}
"""The report's goals, as the report states them."""

SPECTRA_TOL = 0.2
SPECTRA_BAND_HZ = (0.02, 2.0)
COHERENCE_TOL = 0.1
COHERENCE_SEPARATIONS_M = (5.0, 20.0, 40.0, 80.0)
COHERENCE_FREQS_HZ = (0.05, 0.1, 0.2, 0.5, 1.0)
LOOP_MAX = 0.2
LOOP_LAGS_S = (30.0, 600.0)
GUST_DISTANCE_M = 40.0
GUST_TOL = 0.2
PROFILE_TOL = 0.1
ROW_PRESET = "sapling"
ROW_TREES = 5
ROW_SPACING_M = 40.0
ROW_SECONDS = 60.0
ROW_WARMUP_S = 10.0
ROW_DT = 1.0 / 24.0
ROW_SEGMENT_S = 10.0
ROW_BAND_HZ = (0.1, 0.5)
ROW_MAX = 0.3

DEFAULT_SECONDS = 3600.0
"""Seconds of wind the report samples (an hour: the autocorrelation to 10 min needs several times that)."""
DT = 0.1
"""Sample step, s (Nyquist 5 Hz, above the 2 Hz the spectra goal reaches)."""
MIN_SECONDS = 120.0
SETTLED_SECONDS = 1200.0
"""Below this many seconds sampled the spectra and the coherence are estimates too noisy for their tolerances
(measured in fresh breeze: at 120, 300 and 600 s the spectra failed, at 1200 s every goal passed); a failure
then gets a note that says so."""

IEC_COHERENCE_A = 12.0
IEC_COHERENCE_B = 0.12
"""IEC 61400-1 (ed. 3, Annex B) exponential coherence
``exp(-a sqrt((f r / U)^2 + (b r / L_c)^2))``, ``L_c = 8.1 Lambda_1``."""


@dataclass(frozen=True)
class WindReportParams:
    """What the report samples. ``seconds``: wind sampled, s, 120-86400
    (default 3600); ``dt``: the sample step, s (default 0.1)."""

    seconds: float = DEFAULT_SECONDS
    dt: float = DT

    def validated(self) -> WindReportParams:
        validate.number("--seconds", self.seconds, min=MIN_SECONDS, max=86400.0, unit="s")
        validate.number("sample step", self.dt, min=0.01, max=0.2, unit="s")
        return self


@dataclass
class WindReportResult:
    """The report's metrics (JSON-ready) and the series its plots need."""

    metrics: dict[str, Any]
    series: dict[str, Any] = field(default_factory=dict)


# ---------------------------------------------------------------------------
# targets
# ---------------------------------------------------------------------------


def _mann_diag(k1: float, k2: F64, k3: F64, length: float, gamma: float) -> F64:
    """The diagonal ``Phi_uu, Phi_vv, Phi_ww`` (3, ...) of Mann's (1994) sheared
    tensor, up to one constant, at wavenumbers (k1, k2, k3), rad/m: the rows of
    the matrix ``C(k)`` that :func:`treesway.wind.mann_box` multiplies the
    noise by, squared and summed."""
    from scipy.special import hyp2f1

    tab = np.linspace(-3.0, 4.0, 2049)
    kt = 10.0 ** tab
    bt = gamma * kt ** (-2.0 / 3.0) / np.sqrt(hyp2f1(1.0 / 3.0, 17.0 / 6.0, 4.0 / 3.0, -kt ** -2.0))
    ksq = k1 * k1 + k2 * k2 + k3 * k3
    beta = np.interp(np.log10(np.maximum(np.sqrt(ksq) * length, 1e-3)), tab, bt)
    k30 = k3 + beta * k1
    k0sq = k1 * k1 + k2 * k2 + k30 * k30
    kh2 = k1 * k1 + k2 * k2
    c1 = beta * k1 * k1 * (k0sq - 2 * k30 * k30 + beta * k1 * k30) / (ksq * kh2)
    c2 = k2 * k0sq / kh2 ** 1.5 * np.arctan2(beta * k1 * np.sqrt(kh2), k0sq - k30 * k1 * beta)
    z1 = c1 - k2 / k1 * c2
    z2 = k2 / k1 * c1 + c2
    kl0 = np.sqrt(k0sq) * length
    amp2 = kl0 ** 4 / (1.0 + kl0 * kl0) ** (17.0 / 6.0) / k0sq ** 2
    kk = k0sq / ksq
    return np.stack([amp2 * ((k2 * z1) ** 2 + (k30 - k1 * z1) ** 2 + k2 * k2),
                     amp2 * ((k2 * z2 - k30) ** 2 + (k1 * z2) ** 2 + k1 * k1),
                     amp2 * kk * kk * (k2 * k2 + k1 * k1)])


def mann_spectra(k1: F64, length: float, gamma: float, box: tuple[F64, F64] | None = None) -> F64:
    """Mann's 1-D spectra ``F_u, F_v, F_w`` (3, len(k1)), up to one constant,
    at along-wind wavenumbers ``k1`` > 0: the tensor integrated over the
    crosswind and vertical wavenumbers on a fine grid (the continuous model),
    or summed over ``box = (k2, k3)``, the wavenumbers a box holds (what the
    box's ensemble gives)."""
    if box is None:
        s = np.linspace(-16.0, 16.0, 321)
        g = 1e-3 * np.sinh(s) / length
        wg = 1e-3 * np.cosh(s) / length * (s[1] - s[0])
        k2, k3 = np.meshgrid(g, g, indexing="ij")
        w = wg[:, None] * wg[None, :]
    else:
        k2, k3 = np.meshgrid(box[0], box[1], indexing="ij")
        w = np.full(k2.shape, (box[0][1] - box[0][0]) * (box[1][1] - box[1][0]))
    out = np.empty((3, len(k1)))
    for i, k in enumerate(np.asarray(k1, np.float64)):
        out[:, i] = (_mann_diag(float(k), k2, k3, length, gamma) * w).sum(axis=(1, 2))
    return out


def kaimal_spectra(f: F64, speed: float, sigma: tuple[float, float, float], lam: float) -> F64:
    """IEC 61400-1 Kaimal spectra (3, len(f)), m^2/s^2/Hz:
    ``sigma^2 4 L / U / (1 + 6 f L / U)^(5/3)``, ``L = 8.1, 2.7, 0.66 Lambda_1``."""
    f = np.asarray(f, np.float64)
    lk = np.array([8.1, 2.7, 0.66])[:, None] * lam
    s = np.asarray(sigma, np.float64)[:, None]
    out: F64 = s * s * 4 * lk / speed / (1.0 + 6.0 * f[None, :] * lk / speed) ** (5.0 / 3.0)
    return out


def mann_coherence(freqs: F64, seps: F64, speed: float, length: float, gamma: float) -> F64:
    """Coherence magnitude of u across the wind (len(seps), len(freqs)) in
    Mann's continuous tensor -- what a box without bounds would give: the
    tensor at ``k1 = 2 pi f / speed`` summed over k2 with ``cos(k2 r)`` (a
    uniform grid 16 times the largest separation long, so no image of it comes
    back) and over k3 (a sinh-spaced grid), over the same without the cosine."""
    seps = np.asarray(seps, np.float64)
    s = np.linspace(-16.0, 16.0, 161)
    g3 = 1e-3 * np.sinh(s) / length
    w3 = 1e-3 * np.cosh(s) / length * (s[1] - s[0])
    dk = 2 * np.pi / (16.0 * max(float(seps.max()), length))
    n = int(math.ceil(40.0 / length / dk))
    g2 = (np.arange(-n, n + 1) + 0.5) * dk  # off k2 = 0 (the tensor's formula divides by k1^2 + k2^2 there)
    k2, k3 = np.meshgrid(g2, g3, indexing="ij")
    out = np.empty((len(seps), len(np.atleast_1d(freqs))))
    for j, f in enumerate(np.atleast_1d(freqs)):
        phi = np.nan_to_num(_mann_diag(2 * np.pi * float(f) / speed, k2, k3, length, gamma)[0]) * w3[None, :]
        line = phi.sum(axis=1)  # over k3
        tot = line.sum()
        out[:, j] = np.abs(np.cos(np.outer(seps, g2)) @ line) / tot
    return out


def iec_coherence(f: F64 | float, r: F64 | float, speed: float, lam: float) -> F64:
    """IEC 61400-1 coherence of u at separation ``r`` m across the wind, frequency ``f`` Hz."""
    lc = 8.1 * lam
    out: F64 = np.exp(-IEC_COHERENCE_A * np.sqrt((np.asarray(f) * np.asarray(r) / speed) ** 2
                                                  + (IEC_COHERENCE_B * np.asarray(r) / lc) ** 2))
    return out


# ---------------------------------------------------------------------------
# sampling
# ---------------------------------------------------------------------------


def _sample_series(wf: WindField, pts: F64, n: int, dt: float) -> NDArray[np.float32]:
    """The wind (n, m, 3) float32 at points (m, 3) at t = 0, dt, ... (the compiled lookups)."""
    pts = np.ascontiguousarray(pts, np.float64)
    out = np.empty((n, pts.shape[0], 3), np.float32)
    buf = np.empty_like(pts)
    if wf.model == 1:
        for i in range(n):
            sample_atmos_many(wf.box_lookup, wf.offsets, wf.gust_table, wf.atm, i * dt, pts, buf)
            out[i] = buf
    else:
        for i in range(n):
            sample_wind_many(wf.textures, np.asarray(wf.mean_at(i * dt)), wf.shift, wf.texel, i * dt, pts, buf)
            out[i] = buf
    return out


def _segments(x: F64, nseg: int) -> NDArray[np.complex128]:
    """Hann-windowed FFTs (..., k, nseg // 2 + 1) of 50 %-overlapping segments of ``x`` (..., n), mean removed."""
    n = x.shape[-1]
    starts = np.arange(0, n - nseg + 1, nseg // 2)
    idx = starts[:, None] + np.arange(nseg)[None, :]
    seg = x[..., idx]
    seg = seg - seg.mean(axis=-1, keepdims=True)
    win = np.hanning(nseg)
    out: NDArray[np.complex128] = np.fft.rfft(seg * win, axis=-1)
    return out


def _bands(f: F64, lo: float, hi: float, per_decade: int = 8) -> list[tuple[float, float, float]]:
    edges = 10.0 ** np.arange(math.log10(lo), math.log10(hi) + 1e-9, 1.0 / per_decade)
    if edges[-1] < hi * 0.999:
        edges = np.append(edges, hi)
    return [(float(a), float(b), float(math.sqrt(a * b))) for a, b in zip(edges[:-1], edges[1:])]


# ---------------------------------------------------------------------------
# the report
# ---------------------------------------------------------------------------


def measure_wind(wind: WindParams, params: WindReportParams | None = None) -> WindReportResult:
    """Build the wind field of ``wind`` and measure the report's goals (see
    :data:`WIND_GOALS`); the metrics hold every number, each goal's value and
    a printable PASS/FAIL line."""
    params = (params or WindReportParams()).validated()
    wind = wind.validated()
    wf = WindField(wind)
    h = wf.canopy_height
    uc = wf.convection_speed
    speed = float(wind.speed)
    z_ref = float(wind.reference_height_m if wind.reference_height_m is not None else h)
    shape_ref = float(log_profile_shape(z_ref, h))
    u_h = speed * float(log_profile_shape(h, h)) / shape_ref
    intensity = wind.intensity if wind.intensity is not None else named_wind_intensity(speed)
    sigma_u = intensity * speed
    sigma = (float(SIGMA_RATIOS[0] * sigma_u), float(SIGMA_RATIOS[1] * sigma_u), float(SIGMA_RATIOS[2] * sigma_u))
    lam = 0.7 * min(h, 60.0)
    length = wind.length_scale_m if wind.length_scale_m is not None else mann_length_scale(h)
    dt = params.dt
    n = int(round(params.seconds / dt))
    d = np.array([math.cos(math.radians(wind.direction_deg)), math.sin(math.radians(wind.direction_deg))])

    def world(along: F64, cross: F64, up: F64) -> F64:
        along, cross, up = np.broadcast_arrays(along, cross, up)
        return np.stack([along * d[0] - cross * d[1], up, along * d[1] + cross * d[0]], axis=-1).reshape(-1, 3)

    # the points: a row across the wind and one along it at the canopy top, a
    # column of heights at a few crosswind places
    cross_step = 5.0
    cross_row: F64 = np.arange(32, dtype=np.float64) * cross_step
    along_row = np.array([0.0, 5.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 80.0])
    heights = h * np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.25, 1.5, 2.0, 3.0])
    prof_cross = np.array([0.0, 20.0, 45.0, 70.0])
    groups = {
        "cross": world(np.zeros_like(cross_row), cross_row, np.full_like(cross_row, h)),
        "along": world(along_row, np.zeros_like(along_row), np.full_like(along_row, h)),
        "profile": world(np.zeros((len(heights), len(prof_cross))), np.broadcast_to(prof_cross, (len(heights), 4)),
                         np.broadcast_to(heights[:, None], (len(heights), 4))),
    }
    pts = np.concatenate(list(groups.values()))
    raw = _sample_series(wf, pts, n, dt)
    # components along the wind, across it and up
    comp = np.stack([raw[..., 0] * d[0] + raw[..., 2] * d[1], -raw[..., 0] * d[1] + raw[..., 2] * d[0],
                     raw[..., 1]], axis=0).astype(np.float64)  # (3, n, m)
    comp = np.moveaxis(comp, 1, 2)  # (3, m, n)
    i0 = 0
    sl: dict[str, slice] = {}
    for k, v in groups.items():
        sl[k] = slice(i0, i0 + len(v))
        i0 += len(v)
    cross = comp[:, sl["cross"]]
    along = comp[:, sl["along"]]
    prof = comp[:, sl["profile"]].reshape(3, len(heights), len(prof_cross), n)

    goals: list[dict[str, Any]] = []
    metrics: dict[str, Any] = {
        "settings": {"model": wind.model, "speed_m_s": speed, "direction_deg": float(wind.direction_deg),
                     "canopy_height_m": h, "reference_height_m": z_ref, "speed_at_canopy_m_s": u_h,
                     "convection_speed_m_s": uc, "intensity": float(intensity), "sigma_m_s": list(sigma),
                     "length_scale_m": float(length), "lambda_1_m": lam, "shear_gamma": float(wind.shear_gamma),
                     "box_cells": [int(c) for c in wind.box_cells], "box_cell_m": list(wf.cell),
                     "evolve_s": wf.evolve_s, "seconds": n * dt, "dt_s": dt, "seed": int(wind.seed)},
        "goals_text": dict(WIND_GOALS),
    }

    # ---- spectra --------------------------------------------------------------
    nseg = int(2 ** round(math.log2(204.8 / dt)))
    nseg = min(nseg, 2 ** int(math.log2(n)))
    fr: F64 = np.fft.rfftfreq(nseg, dt).astype(np.float64)
    win = np.hanning(nseg)
    scale = 2.0 * dt / float((win * win).sum())
    psd = np.empty((3, len(fr)))
    for c in range(3):
        segs = _segments(cross[c], nseg)
        psd[c] = (np.abs(segs) ** 2).mean(axis=(0, 1)) * scale
    var = cross.var(axis=-1).mean(axis=1)
    # the target: Mann's 1-D spectra (continuous tensor) holding the variance the field has over
    # the wavenumbers the box resolves; and the box's own ensemble (its discrete k2, k3)
    fbox = uc / (wind.box_cells[0] * wf.cell[0])  # the box's lowest along-wind frequency
    f_hi = min(0.5 / dt, uc / (2 * wf.cell[0]))
    ft = 10.0 ** np.linspace(math.log10(0.5 * fbox), math.log10(f_hi), 48)
    k1 = 2 * np.pi * ft / uc
    cont = mann_spectra(k1, length, wind.shear_gamma)
    n2, n3 = int(wind.box_cells[1]), int(wind.box_cells[2])
    kb2 = 2 * np.pi * np.fft.fftshift(np.fft.fftfreq(n2, wf.cell[1]))
    kb3 = 2 * np.pi * np.fft.fftshift(np.fft.fftfreq(n3, wf.cell[2]))
    ens = mann_spectra(k1, length, wind.shear_gamma, box=(kb2, kb3))
    sig2 = np.asarray(sigma) ** 2
    target = np.empty_like(cont)
    boxexp = np.empty_like(ens)
    for c in range(3):
        target[c] = cont[c] * sig2[c] / np.trapezoid(cont[c], ft)
        boxexp[c] = ens[c] * sig2[c] / np.trapezoid(ens[c], ft)
    bands = _bands(fr, *SPECTRA_BAND_HZ)
    band_rows = []
    worst = 0.0
    for lo, hi, fc in bands:
        sel = (fr >= lo) & (fr < hi)
        if not sel.any():
            continue
        meas = psd[:, sel].mean(axis=1)
        tgt = np.array([np.interp(fr[sel], ft, target[c]).mean() for c in range(3)])
        bx = np.array([np.interp(fr[sel], ft, boxexp[c]).mean() for c in range(3)])
        r = meas / tgt
        worst = max(worst, float(np.max(np.abs(r - 1.0))))
        band_rows.append({"f_lo_hz": lo, "f_hi_hz": hi, "f_hz": fc, "measured": meas, "target": tgt,
                          "box_ensemble": bx, "ratio": r, "bins": int(sel.sum())})
    ratios = np.array([b["ratio"] for b in band_rows])
    metrics["spectra"] = {"bands": band_rows, "variance_m2_s2": var, "target_variance_m2_s2": sig2,
                          "worst_relative_error": worst, "nperseg": nseg}
    names = "uvw"
    worst_at = np.unravel_index(np.argmax(np.abs(ratios - 1.0)), ratios.shape)
    goals.append(_goal("spectra", worst <= SPECTRA_TOL, worst,
                       f"spectra of u, v, w within {SPECTRA_TOL * 100:.0f} % of Mann's in "
                       f"{SPECTRA_BAND_HZ[0]:g}-{SPECTRA_BAND_HZ[1]:g} Hz: worst {worst * 100:.0f} % "
                       f"({names[worst_at[1]]} at {band_rows[worst_at[0]]['f_hz']:.3g} Hz; ratios u "
                       f"{ratios[:, 0].min():.2f}-{ratios[:, 0].max():.2f}, v {ratios[:, 1].min():.2f}-"
                       f"{ratios[:, 1].max():.2f}, w {ratios[:, 2].min():.2f}-{ratios[:, 2].max():.2f})"))

    # ---- coherence --------------------------------------------------------------
    ncoh = int(2 ** round(math.log2(51.2 / dt)))
    fc_bins = np.fft.rfftfreq(ncoh, dt)
    coh: dict[str, Any] = {"freqs_hz": list(COHERENCE_FREQS_HZ)}

    def coherence(segs: NDArray[np.complex128], pairs: list[tuple[int, int]]) -> F64:
        out = np.empty(len(COHERENCE_FREQS_HZ))
        for j, f0 in enumerate(COHERENCE_FREQS_HZ):
            sel = (fc_bins >= f0 / 1.2) & (fc_bins <= f0 * 1.2)
            # per frequency bin (a delay turns the cross-spectrum's phase across a band), then the band's mean
            sxy = sum((segs[a][:, sel] * np.conj(segs[b][:, sel])).sum(axis=0) for a, b in pairs)
            sxx = sum((np.abs(segs[a][:, sel]) ** 2).sum(axis=0) for a, _ in pairs)
            syy = sum((np.abs(segs[b][:, sel]) ** 2).sum(axis=0) for _, b in pairs)
            out[j] = float(np.mean(np.abs(sxy) / np.sqrt(sxx * syy)))
        return out

    seg_c = _segments(cross[0], ncoh)
    seps_c: F64 = np.arange(1, 20, dtype=np.float64) * cross_step
    cross_coh = np.array([coherence(seg_c, [(i, i + int(round(r / cross_step)))
                                            for i in range(len(cross_row) - int(round(r / cross_step)))])
                          for r in seps_c])  # (sep, freq)
    seg_a = _segments(along[0], ncoh)
    seps_a = along_row[1:]
    along_coh = np.array([coherence(seg_a, [(0, i + 1)]) for i in range(len(seps_a))])
    model_c = iec_coherence(np.asarray(COHERENCE_FREQS_HZ)[None, :], seps_c[:, None], u_h, lam)
    mann_c = mann_coherence(np.asarray(COHERENCE_FREQS_HZ), seps_c, uc, length, wind.shear_gamma)
    coh.update({"cross_separations_m": seps_c, "cross_measured": cross_coh, "cross_model_iec": model_c,
                "cross_model_mann": mann_c,
                "along_separations_m": seps_a, "along_measured": along_coh,
                "box_crosswind_period_m": wind.box_cells[1] * wf.cell[1] if wf.model == 1 else None})
    rows = []
    worst_c = 0.0
    worst_iec = 0.0
    mann_vs_iec = 0.0
    for r in COHERENCE_SEPARATIONS_M:
        i = int(np.argmin(np.abs(seps_c - r)))
        diff = cross_coh[i] - mann_c[i]
        worst_c = max(worst_c, float(np.max(np.abs(diff))))
        worst_iec = max(worst_iec, float(np.max(np.abs(cross_coh[i] - model_c[i]))))
        mann_vs_iec = max(mann_vs_iec, float(np.max(np.abs(mann_c[i] - model_c[i]))))
        rows.append({"separation_m": r, "measured": cross_coh[i], "model": mann_c[i], "difference": diff,
                     "mann": mann_c[i], "iec": model_c[i]})
    coh["goal_rows"] = rows
    coh["model"] = "mann"
    coh["worst_difference"] = worst_c
    coh["worst_difference_iec"] = worst_iec
    coh["mann_vs_iec_worst"] = mann_vs_iec
    metrics["coherence"] = coh
    txt = "; ".join(f"{row['separation_m']:g} m: " + "/".join(f"{v:.2f}" for v in row["measured"])
                    + " vs " + "/".join(f"{v:.2f}" for v in row["mann"]) for row in rows)
    goals.append(_goal("coherence", worst_c <= COHERENCE_TOL, worst_c,
                       f"crosswind coherence of u within {COHERENCE_TOL:g} of Mann's tensor (L {length:.3g} m, "
                       f"Gamma {wind.shear_gamma:g}) at {'/'.join(f'{f:g}' for f in COHERENCE_FREQS_HZ)} Hz: "
                       f"worst {worst_c:.2f} ({txt}); IEC 61400-1's exponential model, for reference: "
                       f"{worst_iec:.2f} off"))

    # ---- autocorrelation ---------------------------------------------------------
    x = cross[0] - cross[0].mean(axis=-1, keepdims=True)
    nfft = 1 << int(math.ceil(math.log2(2 * n)))
    spec = np.fft.rfft(x, nfft, axis=-1)
    ac = np.fft.irfft(np.abs(spec) ** 2, nfft, axis=-1)[:, :n]
    ac = (ac / ac[:, :1]).mean(axis=0)
    max_lag = min(LOOP_LAGS_S[1], 0.5 * n * dt)
    lags = np.arange(n) * dt
    sel = (lags >= LOOP_LAGS_S[0]) & (lags <= max_lag + 1e-9)
    peak = float(ac[sel].max()) if sel.any() else float("nan")
    peak_lag = float(lags[sel][np.argmax(ac[sel])]) if sel.any() else float("nan")
    keep = lags <= LOOP_LAGS_S[1] + 1e-9
    metrics["autocorrelation"] = {"lags_s": lags[keep][::5], "u": ac[keep][::5], "max_30s_10min": peak,
                                  "max_at_lag_s": peak_lag, "max_lag_checked_s": max_lag}
    short = "" if max_lag >= LOOP_LAGS_S[1] else f" (lags to {max_lag:g} s only: --seconds {n * dt:g} is short)"
    goals.append(_goal("no_loop", peak < LOOP_MAX, peak,
                       f"no loop: autocorrelation of u below {LOOP_MAX:g} from {LOOP_LAGS_S[0]:g} s to "
                       f"{LOOP_LAGS_S[1] / 60:g} min: largest {peak:.2f} at {peak_lag:.1f} s{short}"))

    # ---- gusts that travel -------------------------------------------------------
    xa = along[0] - along[0].mean(axis=-1, keepdims=True)
    fa = np.fft.rfft(xa, nfft, axis=-1)
    max_shift = int(round(3 * GUST_DISTANCE_M / max(uc, 0.5) / dt)) + 2
    arrivals = []
    for i in range(1, len(along_row)):
        cc = np.fft.irfft(np.conj(fa[0]) * fa[i], nfft)[:max_shift]
        j = int(np.argmax(cc))
        if 0 < j < max_shift - 1:  # parabolic peak
            a, b, c = cc[j - 1], cc[j], cc[j + 1]
            den = a - 2 * b + c
            jj = j + (0.5 * (a - c) / den if den != 0 else 0.0)
        else:
            jj = float(j)
        arrivals.append(jj * dt)
    arrivals_a = np.array(arrivals)
    i40 = int(np.argmin(np.abs(along_row[1:] - GUST_DISTANCE_M)))
    t40 = float(arrivals_a[i40])
    expect = GUST_DISTANCE_M / uc
    rel = t40 / expect - 1.0
    metrics["gust_travel"] = {"distances_m": along_row[1:], "arrival_s": arrivals_a, "expected_s": along_row[1:] / uc,
                              "arrival_40m_s": t40, "expected_40m_s": expect, "relative_error": rel}
    goals.append(_goal("gust_travel", abs(rel) <= GUST_TOL, rel,
                       f"gusts travel: {GUST_DISTANCE_M:g} m downwind in {t40:.2f} s, {GUST_DISTANCE_M:g} m / U_c = "
                       f"{expect:.2f} s ({rel * 100:+.0f} %, within {GUST_TOL * 100:.0f} %)"))

    # ---- the mean profile ----------------------------------------------------------
    mean_u = prof[0].mean(axis=(1, 2))
    formula = speed * log_profile_shape(heights, h) / shape_ref
    j = int(np.argmin(np.abs(heights - 0.5 * h)))
    rel_p = float(mean_u[j] / formula[j] - 1.0)
    metrics["profile"] = {"heights_m": heights, "mean_u_m_s": mean_u, "formula_m_s": formula,
                          "std_u_m_s": prof[0].std(axis=-1).mean(axis=1),
                          "half_canopy_m_s": float(mean_u[j]), "half_canopy_formula_m_s": float(formula[j]),
                          "relative_error": rel_p}
    goals.append(_goal("profile", abs(rel_p) <= PROFILE_TOL, rel_p,
                       f"profile: mean u at h/2 = {heights[j]:.3g} m {mean_u[j]:.2f} m/s, formula {formula[j]:.2f} m/s "
                       f"({rel_p * 100:+.0f} %, within {PROFILE_TOL * 100:.0f} %)"))
    # ---- a row of trees across the wind ----------------------------------------------
    row = measure_tree_row(wind)
    row_sway = {k: r.pop("sway_m") for k, r in row["runs"].items()}  # the series go to the plots, not the JSON
    metrics["tree_row"] = row
    mine = row["runs"][wind.model]
    other = row["runs"]["paper" if wind.model == "atmospheric" else "atmospheric"]
    goals.append(_goal("tree_row", mine["msc_40m"] < ROW_MAX, mine["msc_40m"],
                       f"trees {ROW_SPACING_M:g} m apart across the wind sway apart: squared coherence of their "
                       f"crowns' sway along the wind in {ROW_BAND_HZ[0]:g}-{ROW_BAND_HZ[1]:g} Hz "
                       f"{mine['msc_40m']:.2f} (pairs " + "/".join(f"{v:.2f}" for v in mine["msc_40m_pairs"])
                       + f"), below {ROW_MAX:g}; the wind at their crowns {mine['wind_msc_40m']:.2f}; "
                       f"{row['trees']} {ROW_PRESET}s, {row['seconds']:g} s; the {other['model']} wind "
                       f"{other['msc_40m']:.2f}; two unrelated series {row['floor']:.2f}"))
    metrics["goals"] = goals
    metrics["notes"] = _notes(wf, metrics)
    series = {"freqs_hz": fr, "psd": psd, "target_f_hz": ft, "target": target, "box_ensemble": boxexp,
              "kaimal": kaimal_spectra(ft, u_h, sigma, lam), "along_row_m": along_row,
              "along_u": along[0][:, : int(round(min(120.0, n * dt) / dt))], "dt": dt, "band_hz": SPECTRA_BAND_HZ,
              "tree_row_sway": row_sway}
    return WindReportResult(metrics=metrics, series=series)


def _msc(x: F64, pairs: list[tuple[int, int]], nseg: int) -> F64:
    """Squared coherence (len(pairs), nseg // 2 + 1) of rows ``x[a]``, ``x[b]``
    (Welch: Hann windows, 50 % overlap, each row's mean removed)."""
    seg = _segments(x, nseg)  # (rows, k, f)
    out = np.empty((len(pairs), seg.shape[-1]))
    for i, (a, b) in enumerate(pairs):
        sxy = (seg[a] * np.conj(seg[b])).sum(axis=0)
        sxx = (np.abs(seg[a]) ** 2).sum(axis=0)
        syy = (np.abs(seg[b]) ** 2).sum(axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            out[i] = np.where(sxx * syy > 0, np.abs(sxy) ** 2 / np.where(sxx * syy > 0, sxx * syy, 1.0), 0.0)
    return out


def measure_tree_row(wind: WindParams, seconds: float = ROW_SECONDS, trees: int = ROW_TREES,
                     preset: str = ROW_PRESET) -> dict[str, Any]:
    """Trees in a row across the wind, :data:`ROW_SPACING_M` apart
    (individuals 0, 1, ... of ``preset``, the paper's model: trunks held; no contact), swaying
    ``seconds`` after a warm-up in ``wind`` and in the same wind of the other
    model: the squared coherence of neighbours' crown sway along the wind
    (each tree's branch tips' mean displacement) and of the wind at their
    tips, averaged over :data:`ROW_BAND_HZ`; and the same estimator's value
    for two unrelated (seeded white-noise) series of that length, its floor."""
    wind = wind.validated()
    a = math.radians(wind.direction_deg)
    d = np.array([math.cos(a), 0.0, math.sin(a)])
    across = np.array([-math.sin(a), 0.0, math.cos(a)])
    models = [make_tree(preset, seed=k) for k in range(trees)]
    model = forest(models, np.outer(np.arange(trees) * ROW_SPACING_M, across))
    tips_top = model.branch_tip[:, 1] - model.tree_position[model.branch_tree, 1]
    top = np.zeros(trees)
    np.maximum.at(top, model.branch_tree, tips_top)
    canopy = float(wind.canopy_height_m) if wind.canopy_height_m is not None else float(min(max(top.mean(), 0.5),
                                                                                             200.0))
    term = model.terminal
    owner = model.branch_tree[term]
    count = np.bincount(owner, minlength=trees).astype(np.float64)
    dt = ROW_DT
    n_warm = int(round(ROW_WARMUP_S / dt))
    n = int(round(seconds / dt))
    nseg = int(round(ROW_SEGMENT_S / dt))
    f = np.fft.rfftfreq(nseg, dt)
    band = (f >= ROW_BAND_HZ[0] - 1e-9) & (f <= ROW_BAND_HZ[1] + 1e-9)
    pairs = [(k, k + 1) for k in range(trees - 1)]
    runs: dict[str, Any] = {}
    for m in (wind.model, "paper" if wind.model == "atmospheric" else "atmospheric"):
        wp = replace(wind, model=m, canopy_height_m=canopy)
        sim = Simulator(model, WindField(wp), DynamicsParams(method="aero", model="paper", collisions=False))
        for _ in range(n_warm):
            sim.step(dt)
        sway = np.empty((trees, n))
        gust = np.empty((trees, n))
        st = sim.state
        for k in range(n):
            sim.step(dt)
            sway[:, k] = np.bincount(owner, st.tip[term] @ d, minlength=trees) / count
            gust[:, k] = np.bincount(owner, st.wind_at[term] @ d, minlength=trees) / count
        msc = _msc(sway, pairs, nseg)
        wmsc = _msc(gust, pairs, nseg)
        runs[m] = {"model": m, "msc_40m": float(msc[:, band].mean()), "msc_40m_pairs": msc[:, band].mean(axis=1),
                   "wind_msc_40m": float(wmsc[:, band].mean()), "msc_spectrum": msc.mean(axis=0),
                   "wind_msc_spectrum": wmsc.mean(axis=0), "sway_rms_m": sway.std(axis=1),
                   "sway_m": (sway - sway.mean(axis=1, keepdims=True))}
    noise = np.random.default_rng(0).standard_normal((2 * 16, n))
    floor = float(_msc(noise, [(2 * k, 2 * k + 1) for k in range(16)], nseg)[:, band].mean())
    return {"preset": preset, "trees": trees, "spacing_m": ROW_SPACING_M, "seconds": n * dt, "dt_s": dt,
            "warmup_s": n_warm * dt, "segment_s": nseg * dt, "band_hz": list(ROW_BAND_HZ), "canopy_height_m": canopy,
            "freqs_hz": f, "floor": floor, "threshold": ROW_MAX, "runs": runs}


def _notes(wf: WindField, m: dict[str, Any]) -> list[str]:
    """Why a goal fails, where the report can tell, and how the field compares with IEC's coherence."""
    out = []
    by = {g["name"]: g for g in m["goals"]}
    if wf.model == 0:
        p = wf.params
        out.append(f"the paper's model (Eqs. 20-21): 2-D textures of {p.texture_size} texels of "
                   f"{p.spatial_scale_m:g} m "
                   f"shifted with the wind, so the field repeats every {p.texture_size * p.spatial_scale_m:g} m / U = "
                   f"{p.texture_size * p.spatial_scale_m / max(p.speed, 0.5):.1f} s; no height profile, no Mann "
                   "tensor; the targets are the atmospheric model's")
        return out
    seconds = float(m["settings"]["seconds"])
    noisy = [n for n in ("spectra", "coherence") if not by[n]["passed"]]
    if noisy and seconds < SETTLED_SECONDS:
        out.append(f"{seconds:g} s is a short sample: the {' and the '.join(noisy)} are averages over it, too noisy "
                   f"for their tolerances below about {SETTLED_SECONDS:g} s (default {DEFAULT_SECONDS:g} s, "
                   "--seconds); the failure may be the sample's, not the field's")
    period = m["coherence"]["box_crosswind_period_m"]
    if not by["coherence"]["passed"] and period is not None and period <= max(COHERENCE_SEPARATIONS_M) * 1.01:
        out.append(f"the box repeats across the wind every {period:.3g} m ({wf.params.box_cells[1]} cells of "
                   f"{wf.cell[1]:.3g} m): points that far apart see the same turbulence (coherence 1), and at low "
                   "frequencies the few crosswind wavenumbers of the box (k2 = 0 among them) hold the whole row "
                   "together; a wider box (box_cells, box_cell_m) moves both away, at 12 bytes a cell")
    # IEC 61400-1's exponential coherence, for reference (not the goal: the field is Mann's)
    rows = m["coherence"]["goal_rows"]
    gap = [(float(np.max(np.abs(np.asarray(r["mann"]) - np.asarray(r["iec"])))), r) for r in rows]
    worst_gap, row = max(gap, key=lambda x: x[0])
    j = int(np.argmax(np.abs(np.asarray(row["mann"]) - np.asarray(row["iec"]))))
    f0 = m["coherence"]["freqs_hz"][j]
    st = m["settings"]
    out.append(f"IEC 61400-1's exponential coherence (L_c = 8.1 Lambda_1 = {8.1 * st['lambda_1_m']:.3g} m), for "
               f"reference: the field is {m['coherence']['worst_difference_iec']:.2f} off it, and Mann's tensor "
               f"itself {worst_gap:.2f} (at {row['separation_m']:g} m and {f0:g} Hz Mann {row['mann'][j]:.2f}, IEC "
               f"{row['iec'][j]:.2f}). The two models of IEC 61400-1 differ: the exponential one is a fit that stays "
               "positive and falls monotonically on L_c; Mann's u-coherence across the wind follows from the sheared "
               f"tensor (incompressibility): it falls on L = {st['length_scale_m']:.3g} m and has a negative lobe, "
               "where |coherence| rises again. The goal compares the field with the model it is synthesised from")
    if not by["spectra"]["passed"]:
        rows = m["spectra"]["bands"]
        lo = [b for b in rows if b["f_hz"] < 0.06]
        bad_lo = lo and max(float(np.max(np.abs(np.asarray(b["ratio"]) - 1))) for b in lo) > SPECTRA_TOL
        if bad_lo:
            out.append(f"below 0.06 Hz a band holds only a few of the box's eddies (it is "
                       f"{wf.params.box_cells[0] * wf.cell[0]:.3g} m long, {wf.params.box_cells[1] * wf.cell[1]:.3g} "
                       f"m across and {wf.params.box_cells[2] * wf.cell[2]:.3g} m high): a longer or wider box "
                       "gives it more")
    return out


def _goal(name: str, passed: bool, value: float, line: str) -> dict[str, Any]:
    return {"name": name, "passed": bool(passed), "value": float(value),
            "line": ("PASS " if passed else "FAIL ") + "wind " + line}
