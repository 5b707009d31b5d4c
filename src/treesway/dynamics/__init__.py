"""Branch dynamics: one interface, two methods.

- ``method="aero"`` (the paper, §3): lift and drag on each leaf-cluster plane,
  loads passed tips -> trunk, Newton + Euler per branch, swing angles
  accumulated trunk -> tips. Leafless trees have no planes: bare-wood drag
  only, no lift.
- ``method="spring"`` (the earlier method, §2.1, the baseline): quasi-static
  Hooke springs, ``D = P / k``, under a *horizontal* drag load plus a 1/f^beta
  noise load per branch.

Usage::

    sim = Simulator(model, WindField(WindParams()), DynamicsParams(method="aero"))
    for frame in range(240):
        sim.step(1 / 24)                  # any frame step; sub-steps inside
        R, p = sim.state.rot, sim.state.pos   # per-branch world transforms

The model never changes; :class:`State` holds everything that does.

After each frame step, branch-branch contact (:mod:`treesway.contacts`,
``DynamicsParams.collisions``, on by default) pushes apart branches that
touch and stops their approach: a separate pass over the state the kernels
leave, so either method gets it.

The package, one module a concern: ``params`` (:class:`DynamicsParams`),
``state`` (:class:`State`), ``pack`` (the kernels' packed inputs),
``integrator`` (the exact oscillator step and the sub-step rule), ``aero`` and
``spring`` (the two methods), ``simulator`` (:class:`Simulator`, the thin
front), ``threads`` (how many threads the kernels use) and ``reference``
(plain versions for tests). The compiled code is in
:mod:`treesway.dynamics.kernels`.

Effective mass, damping and the sub-step (docs/physics.md §3): a branch's tip
obeys ``m_eff a = f - k u - c v`` with ``m_eff`` the rotational inertia about
its base of all it carries over ``L^2``, ``c`` structural (``2 zeta sqrt(k
m)``) plus the aerodynamic damping that comes from evaluating the air velocity
relative to the branch's own tip. Each branch's oscillator is advanced exactly
over a sub-step and the aerodynamic damping implicitly
(:mod:`~treesway.dynamics.integrator`), so the sub-step is bounded by
accuracy only: each tree divides the caller's ``dt`` into equal parts no
longer than ``substep_omega_dt / omega_max`` of that tree, and 1/24 s and
1/240 s frames give the same motion. Trees step in parallel
(:func:`set_threads`); a state that goes non-finite raises
:class:`~treesway.validate.SimulationError`.
"""

from treesway.threads import get_threads, max_threads, set_threads

from .integrator import max_substep
from .params import METHODS, MODELS, DynamicsParams
from .simulator import Simulator
from .state import State, rest_state

__all__ = ["METHODS", "MODELS", "DynamicsParams", "Simulator", "State", "get_threads", "max_substep", "max_threads",
           "rest_state", "set_threads"]
