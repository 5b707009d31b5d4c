"""1/f^beta noise by spectral synthesis, and a fit of the spectral exponent.

Synthesis follows Timmer & Koenig (1995): every Fourier coefficient gets a
Gaussian real and imaginary part scaled by ``f^(-beta/2)``, so both the
amplitude (Rayleigh) and the phase (uniform) are random, then an inverse FFT.
The result is periodic, so a table can be read with wrap-around and a texture
shifted cyclically without a seam.

Every generator returns noise scaled so that ``max |x| = 1``: the paper's
amplitudes (largest leaf angle, largest turbulence value) multiply it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from . import validate

F64 = NDArray[np.float64]


def _check_beta(beta: float) -> float:
    return validate.number("beta", beta, min=0.0, max=6.0)


def noise_1d(n: int, beta: float, rng: np.random.Generator, count: int | None = None) -> F64:
    """Periodic 1/f^beta series of ``n`` samples, ``max |x| = 1`` per series.

    With ``count`` given, returns ``(count, n)`` independent series.
    The power spectrum of each falls as ``f^-beta``.
    """
    beta = _check_beta(beta)
    n = validate.integer("noise length", n, min=4)
    rows = 1 if count is None else validate.integer("noise count", count, min=1)
    f = np.fft.rfftfreq(n)
    amp = np.zeros_like(f)
    amp[1:] = f[1:] ** (-beta / 2.0)
    coef = (rng.standard_normal((rows, f.size)) + 1j * rng.standard_normal((rows, f.size))) * amp
    if n % 2 == 0:  # the Nyquist coefficient of a real signal is real
        coef[:, -1] = coef[:, -1].real
    x = np.fft.irfft(coef, n=n, axis=1)
    x /= np.max(np.abs(x), axis=1, keepdims=True)
    return x[0] if count is None else x


def noise_2d(n: int, beta: float, rng: np.random.Generator) -> F64:
    """Periodic ``(n, n)`` 1/f^beta texture, ``max |x| = 1``.

    The 2D power spectrum falls as ``|k|^-(beta + 1)``, so a 1D cut through
    the texture (what a point moving through the field sees) has spectral
    exponent ``beta``.
    """
    beta = _check_beta(beta)
    n = validate.integer("texture size", n, min=4)
    kx = np.fft.fftfreq(n)[:, None]
    ky = np.fft.rfftfreq(n)[None, :]
    k = np.sqrt(kx**2 + ky**2)
    amp = np.zeros_like(k)
    amp[k > 0] = k[k > 0] ** (-(beta + 1.0) / 2.0)
    coef = (rng.standard_normal(k.shape) + 1j * rng.standard_normal(k.shape)) * amp
    x = np.fft.irfft2(coef, s=(n, n))
    x /= np.max(np.abs(x))
    return x


def welch_spectrum(x: F64, fs: float = 1.0, nperseg: int = 4096) -> tuple[F64, F64]:
    """One-sided power spectral density by Welch's method (Hann window,
    linear detrend, 50 % overlap). Returns ``(f, psd)``; averages over rows of a
    2D input."""
    from scipy.signal import welch

    x = np.atleast_2d(np.asarray(x, np.float64))
    nperseg = min(nperseg, x.shape[1])
    f, p = welch(x, fs=fs, window="hann", nperseg=nperseg, detrend="linear", axis=1)
    return f, np.mean(p, axis=0)


def fit_spectral_exponent(
    x: F64, fs: float = 1.0, nperseg: int = 4096, band: tuple[float, float] = (0.005, 0.1)
) -> float:
    """Fit ``beta`` in ``S(f) ~ f^-beta`` to a series (or rows of series).

    Welch spectrum with a Hann window, then a least-squares line in log-log
    over ``band`` given as fractions of the sampling rate (default: away from
    the lowest bins, which hold few segments' worth of averaging, and from the
    Nyquist end, where steep spectra hit the window's leakage floor).
    """
    f, p = welch_spectrum(x, fs=fs, nperseg=nperseg)
    lo, hi = band[0] * fs, band[1] * fs
    sel = (f >= lo) & (f <= hi) & (p > 0)
    if sel.sum() < 4:
        raise validate.ParameterError(
            f"spectral fit: only {int(sel.sum())} frequency bins in the band {lo:g}-{hi:g} Hz, "
            "expected at least 4 (use a longer series)"
        )
    slope = np.polyfit(np.log(f[sel]), np.log(p[sel]), 1)[0]
    return float(-slope)


ROWS_CHUNK = 65536
"""Entities whose noise rows :meth:`NoiseBank.rows_of` draws at a time."""


def replay_rows(draw, n: int, rows: NDArray[np.int64], out: NDArray, chunk: int = ROWS_CHUNK) -> NDArray:
    """``out`` = the rows ``rows`` (sorted) of ``draw(n)``, made by calling
    ``draw(k)`` on successive chunks of at most ``chunk`` (a generator's
    draws taken in pieces: the same values as in one call) and keeping only
    those rows: the memory of one chunk, the time of all ``n``."""
    cuts = np.searchsorted(rows, np.arange(0, n + chunk, chunk))
    for i, c0 in enumerate(range(0, n, chunk)):
        got = draw(min(chunk, n - c0))
        a, b = cuts[i], cuts[i + 1]
        out[a:b] = got[rows[a:b] - c0]
    return out


class NoiseBank:
    """Independent 1/f^beta noise for many entities (leaves, branches) at once.

    ``n_tables`` periodic series of ``length`` samples, read at ``rate_hz``
    samples per second; each (entity, channel) reads its own random table at
    its own random offset, so every leaf has its own noise without a table
    each. Values lie in [-1, 1].

    Attributes:
        tables: (n_tables, length) float64.
        index: (n_entities, n_channels) int32, table of each channel.
        offset: (n_entities, n_channels) float64, start offset in samples.
        rate_hz: samples per second of simulated time.
    """

    def __init__(self, n_entities: int, n_channels: int, beta: float, rate_hz: float,
                 rng: np.random.Generator, n_tables: int = 64, length: int = 4096):
        self.tables = noise_1d(length, beta, rng, count=n_tables)
        self._drawn_from = (type(rng.bit_generator), rng.bit_generator.state)  # where the rows' draws start
        self.index = rng.integers(0, n_tables, size=(n_entities, n_channels)).astype(np.int32)
        self.offset = rng.uniform(0.0, length, size=(n_entities, n_channels))
        self.rate_hz = float(rate_hz)

    def rows_of(self, n_entities: int, rows: NDArray[np.int64],
                chunk: int = ROWS_CHUNK) -> tuple[NDArray[np.int32], F64]:
        """The ``index`` and ``offset`` rows ``rows`` (sorted, distinct) of the
        bank a generator in the same state as this one's would give
        ``n_entities`` entities: its draws replayed ``chunk`` entities at a
        time and only those rows kept (memory of ``chunk`` rows plus the rows
        asked for, time of all ``n_entities``). The tables do not depend on
        the entity count, so a bank of some entities of a larger set (a
        worker's trees of a forest) takes the larger set's rows from here."""
        n_tab, length = self.tables.shape
        n_ch = self.index.shape[1]
        rows = np.asarray(rows, np.int64)
        if rows.size and (rows[0] < 0 or rows[-1] >= n_entities or np.any(np.diff(rows) <= 0)):
            raise validate.ParameterError(f"noise rows: expected sorted distinct rows in [0, {n_entities}), got "
                                          f"{rows.size} rows from {rows[0]} to {rows[-1]}")
        kind, state = self._drawn_from
        bitgen = kind()
        bitgen.state = state
        rng = np.random.Generator(bitgen)
        index = replay_rows(lambda k: rng.integers(0, n_tab, size=(k, n_ch)).astype(np.int32), n_entities, rows,
                            np.empty((rows.size, n_ch), np.int32), chunk)
        offset = replay_rows(lambda k: rng.uniform(0.0, length, size=(k, n_ch)), n_entities, rows,
                             np.empty((rows.size, n_ch)), chunk)
        return index, offset

    @property
    def period_s(self) -> float:
        """The noise repeats after this many seconds."""
        return self.tables.shape[1] / self.rate_hz

    def sample(self, t: float, scale: F64 | None = None, out: F64 | None = None) -> F64:
        """(n_entities, n_channels) noise at time ``t`` s, times ``scale`` per channel."""
        n_ch = self.index.shape[1]
        sc = np.ones(n_ch) if scale is None else np.asarray(scale, np.float64)
        if out is None:
            out = np.empty(self.index.shape)
        sample_noise_bank(self.tables, self.rate_hz, self.index, self.offset, sc, float(t), out)
        return out


# fast math without reassociation (as in kernels.py): with it, the kernel compiled in
# this process and the one loaded from numba's cache could round differently
@njit(cache=True, fastmath={"nsz", "arcp", "contract", "afn"})
def sample_noise_bank(tables, rate, index, offset, scale, t, out):
    """``out[e, c] = scale * table[index[e, c]](t * rate + offset[e, c])``,
    linear interpolation with wrap-around, for entities e and channels c."""
    n_tab_len = tables.shape[1]
    for e in range(index.shape[0]):
        for c in range(index.shape[1]):
            x = t * rate + offset[e, c]
            f = math.floor(x)
            w = x - f
            j0 = int(f) % n_tab_len
            j1 = (j0 + 1) % n_tab_len
            tb = index[e, c]
            out[e, c] = scale[c] * (tables[tb, j0] * (1.0 - w) + tables[tb, j1] * w)
