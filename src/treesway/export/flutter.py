"""Leaf flutter as morph targets shared by many leaves.

The simulation turns every leaf about its petiole with its own three angles
per frame (paper Eqs. 7-10). A mesh's morph targets share one weight track
per target, so a mesh with ``K`` targets can carry any motion of the form
``base + sum_k w_k(t) T_k``: a rank-``K`` approximation in time. The best one
(least squares over all corners and frames) takes for ``w_k`` the first
``K`` principal components *in time* of the corners' deviations from their
clip mean, and for ``T_k`` the deviations projected on them.

:func:`flutter_targets` computes it for any set of leaves without holding the
(frames x corners) matrix: it accumulates the (frames x frames) Gram matrix
chunk by chunk, takes its leading eigenvectors, then projects chunk by chunk.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from treesway import geometry

F64 = NDArray[np.float64]


@dataclass
class FlutterTargets:
    """Attributes:
        base: (k, 4, 3) mean corner positions over the clip, branch frame, m.
        targets: (K, k, 4, 3) displacement of each target at weight 1, branch frame, m.
        weights: (F, K) weight of each target per frame, in [-1, 1].
        total: sum over frames and corners of the squared deviation from the mean, m^2.
        kept: the part of ``total`` the targets reproduce, m^2.
    """

    base: F64
    targets: F64
    weights: F64
    total: float
    kept: float

    @property
    def variance_captured(self) -> float:
        return self.kept / self.total if self.total > 0 else float("nan")

    def rms_error_m(self, n_frames: int) -> float:
        """RMS corner position error of the approximation over the clip, m."""
        n = self.base.shape[0] * 4 * n_frames
        return float(np.sqrt(max(self.total - self.kept, 0.0) / n)) if n else float("nan")


def flutter_targets(model, leaves: NDArray[np.integer], angles: F64, k: int, chunk: int = 2048) -> FlutterTargets:
    """Rank-``k`` morph targets of the flutter of ``leaves`` given their angles
    (F, len(leaves), 3) (see the module docstring)."""
    leaves = np.asarray(leaves)
    nf = angles.shape[0]
    nl = leaves.size
    base = np.empty((nl, 4, 3))
    gram = np.zeros((nf, nf))
    for s in range(0, nl, chunk):
        sl = slice(s, s + chunk)
        p = geometry.leaf_positions(model, leaves[sl], angles[:, sl])  # (F, c, 4, 3)
        mean = p.mean(axis=0)
        base[sl] = mean
        x = (p - mean).reshape(nf, -1)
        gram += x @ x.T
    total = float(np.trace(gram))
    kk = min(k, nf)
    targets = np.zeros((k, nl, 4, 3))
    weights = np.zeros((nf, k))
    if kk == 0 or total <= 0.0:
        return FlutterTargets(base, targets, weights, total, 0.0)
    lam, vec = np.linalg.eigh(gram)
    top = np.argsort(lam)[::-1][:kk]
    top = top[lam[top] > 1e-12 * total]
    u = vec[:, top]  # (F, kk) orthonormal columns
    scale = np.abs(u).max(axis=0)
    weights[:, :top.size] = u / scale
    for s in range(0, nl, chunk):
        sl = slice(s, s + chunk)
        p = geometry.leaf_positions(model, leaves[sl], angles[:, sl])
        x = (p - base[sl]).reshape(nf, -1)
        proj = (u.T @ x) * scale[:, None]  # (kk, c*12)
        targets[:top.size, sl] = proj.reshape(top.size, -1, 4, 3)
    return FlutterTargets(base, targets, weights, total, float(lam[top].sum()))


def cluster_targets(model, leaves: NDArray[np.integer], angles: F64, k: int) -> FlutterTargets:
    """Like :func:`flutter_targets` for a small set of leaves (one cluster of
    the node-per-branch rig), by randomised subspace iteration."""
    leaves = np.asarray(leaves)
    nf = angles.shape[0]
    p = geometry.leaf_positions(model, leaves, angles)  # (F, c, 4, 3)
    base = p.mean(axis=0)
    x = (p - base).reshape(nf, -1)
    comp, total, kept = principal_components(x, k)
    kk = comp.shape[0]
    scores = x @ comp.T
    scale = np.abs(scores).max(axis=0) if kk else np.zeros(0)
    scale[scale < 1e-12] = 1.0
    targets = np.zeros((k, leaves.size, 4, 3))
    targets[:kk] = (comp * scale[:, None]).reshape(kk, leaves.size, 4, 3)
    weights = np.zeros((nf, k))
    weights[:, :kk] = scores / scale
    return FlutterTargets(base, targets, weights, total, kept)


def principal_components(x: F64, k: int, power_iterations: int = 3) -> tuple[F64, float, float]:
    """The first ``k`` principal directions (k', D), orthonormal rows, of the
    (already centred) rows of ``x`` (frames x coordinates), the total squared
    norm of ``x`` and the part of it the directions capture.

    Randomised subspace iteration (Halko et al. 2011) with a fixed seed, so a
    file is reproducible. The products and the orthonormalisation run in a
    small numba kernel: one multi-threaded BLAS call per tiny matrix made the
    export of a big tree spend most of its time in thread start-up, and
    LAPACK's divide-and-conquer SVD sometimes fails to converge on these."""
    nf, dim = x.shape
    total = float(np.sum(x * x))
    p = min(dim, nf, k + 8)
    if p == 0 or total == 0.0:
        return np.zeros((0, dim)), total, 0.0
    rng = np.random.default_rng(0x5EAF)
    b = _subspace(np.ascontiguousarray(x), rng.standard_normal((dim, p)), power_iterations)
    bbt = b @ b.T  # (p, p): tiny
    w, v = np.linalg.eigh(bbt)
    order = np.argsort(w)[::-1][:k]
    order = order[w[order] > 1e-24 * max(total, 1e-300)]
    comp = (v[:, order].T @ b) / np.sqrt(w[order])[:, None]
    kept = float(np.sum(w[order]))
    return comp, total, min(kept, total)


@njit(cache=True)
def _orthonormalise(a):
    """Modified Gram-Schmidt on the columns of ``a`` (in place)."""
    n, p = a.shape
    for j in range(p):
        for i in range(j):
            d = 0.0
            for r in range(n):
                d += a[r, i] * a[r, j]
            for r in range(n):
                a[r, j] -= d * a[r, i]
        nrm = 0.0
        for r in range(n):
            nrm += a[r, j] * a[r, j]
        nrm = math.sqrt(nrm)
        inv = 1.0 / nrm if nrm > 1e-300 else 0.0
        for r in range(n):
            a[r, j] *= inv


@njit(cache=True)
def _matmul(a, b):
    n, m = a.shape
    p = b.shape[1]
    out = np.zeros((n, p))
    for i in range(n):
        for k in range(m):
            aik = a[i, k]
            for j in range(p):
                out[i, j] += aik * b[k, j]
    return out


@njit(cache=True)
def _subspace(x, omega, iterations):
    """``Q.T @ x`` (p, D) for ``Q`` an orthonormal basis of the dominant
    p-dimensional column space of ``x``, by subspace iteration from ``omega``."""
    xt = np.ascontiguousarray(x.T)
    q = _matmul(x, omega)
    _orthonormalise(q)
    for _ in range(iterations):
        z = _matmul(xt, q)
        _orthonormalise(z)
        q = _matmul(x, z)
        _orthonormalise(q)
    return _matmul(np.ascontiguousarray(q.T), x)
