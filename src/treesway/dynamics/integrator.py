"""The integrator of the aero method: each branch's damped oscillator advanced
exactly over a sub-step, and how a frame is divided into sub-steps.

A branch's tip obeys ``m u'' + c u' + k u = f`` in each bending direction
(``m`` the effective mass, ``c`` the structural damping, ``k`` the stiffness).
With ``f`` held over a sub-step ``h`` the solution is exact::

    u1 = a u0 + b v0 + B_u f,    v1 = c' u0 + d v0 + B_v f

(:func:`propagator`), so the oscillator is stable and keeps its frequency for
any ``h``: the step is bounded by accuracy only (how fast the load changes),
not by the stiffest twig. The load's dependence on the branch's own velocity
(the aerodynamic damping of its planes and wood) is linearised and taken
implicitly (``kernels._advance``), so a light branch with a large plane does
not bound the step either.

The sub-step rule: a frame ``dt`` is divided, tree by tree, into the fewest
equal sub-steps no longer than ``substep_omega_dt / omega_max`` of that tree
(``omega_max`` its fastest branch, ``sqrt(k / m)``; the held trunk left out):
the load a twig passes to its parent is sampled that often.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from treesway.dynamics import kernels
from treesway.model import TreeModel, stem_links

from .params import DynamicsParams

F64 = NDArray[np.float64]
I32 = NDArray[np.int32]


def propagator(k: F64, m: F64, c: F64, h: F64 | float) -> F64:
    """(n, 6) exact propagator of ``m u'' + c u' + k u = f`` over ``h`` s with
    ``f`` held: columns ``a - 1, b, c, d, B_u, B_v`` of
    ``u1 = a u0 + b v0 + B_u f``, ``v1 = c u0 + d v0 + B_v f``: with
    ``omega0^2 = k / m``, ``g = c / 2m``, ``wd = sqrt(|omega0^2 - g^2|)``,
    ``E = exp(-g h)``, ``C = cos(wd h)``, ``S = sin(wd h) / wd`` (cosh and
    sinh / wd over-damped, ``S = h`` critically): ``a = E (C + g S)``,
    ``b = E S``, ``c = -omega0^2 E S``, ``d = E (C - g S)``, ``B_u = (1 - a) / k``,
    ``B_v = E S / m`` (``kernels.propagator``)."""
    k, m, c = (np.ascontiguousarray(x, np.float64).reshape(-1) for x in (k, m, c))
    hh = np.ascontiguousarray(np.broadcast_to(np.asarray(h, np.float64), k.shape))
    out = np.empty(k.shape + (6,))
    kernels.propagator(k, m, c, hh, out)
    return out


def tree_omega_max(model: TreeModel, fix_roots: bool) -> F64:
    """(n_tree,) fastest ``sqrt(k / m)`` of each tree, rad/s (its held trunk,
    the root and its split links, left out; 0 for a tree with nothing that
    moves)."""
    omega = np.sqrt(model.branch_stiffness / model.branch_eff_mass)
    if fix_roots:
        omega = np.where(stem_links(model), 0.0, omega)
    out = np.zeros(model.n_tree)
    np.maximum.at(out, model.branch_tree, omega)
    return out


def tree_max_substep(model: TreeModel, params: DynamicsParams) -> F64:
    """(n_tree,) longest sub-step of each tree by the sub-step rule, s (inf
    for a tree with nothing that moves)."""
    params = params.validated()  # fix_roots filled in: a bool
    w = tree_omega_max(model, bool(params.fix_roots))
    with np.errstate(divide="ignore"):
        return np.where(w > 0, params.substep_omega_dt / np.where(w > 0, w, 1.0), np.inf)


def max_substep(model: TreeModel, params: DynamicsParams) -> float:
    """Longest sub-step of the model's stiffest tree, s (the sub-step rule)."""
    h = tree_max_substep(model, params)
    return float(h.min()) if h.size else math.inf


MAX_SUBSTEPS = 1000
"""Most sub-steps of a tree per frame: the integrator is stable for any step,
so an absurdly stiff branch (a 1 nm twig, E = 1e300 Pa) costs accuracy in its
own motion, never a run that crawls."""


def tree_substeps(h_max: F64, dt: float) -> tuple[I32, F64]:
    """Each tree's sub-step count and length for a frame ``dt``: the fewest
    equal parts no longer than ``h_max`` (at most :data:`MAX_SUBSTEPS`)."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        n = np.ceil(dt / np.asarray(h_max, np.float64) - 1e-9)  # a tree that cannot move: h_max inf, 1 step
    n = np.clip(np.nan_to_num(n, nan=float(MAX_SUBSTEPS), posinf=float(MAX_SUBSTEPS)), 1.0,
                float(MAX_SUBSTEPS)).astype(np.int32)
    return n, dt / n
