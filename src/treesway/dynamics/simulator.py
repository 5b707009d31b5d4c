"""The Simulator: a model, a wind field and dynamics parameters, advanced by frames."""

from __future__ import annotations

import math
import time

import numpy as np
from numpy.typing import NDArray

from treesway import validate
from treesway.contacts import make_contacts
from treesway.dynamics import kernels
from treesway.model import TreeModel
from treesway.wind import WindField

from .aero import AeroMethod
from .integrator import max_substep
from .pack import Packed, bend_params, pack
from .params import DynamicsParams, params_for
from .spring import SpringMethod
from .state import State, check_state, rest_state

F64 = NDArray[np.float64]


class Simulator:
    """A model, a wind field and dynamics parameters, advanced by :meth:`step`.

    Attributes:
        model: the static :class:`TreeModel`.
        wind: the :class:`WindField`.
        params: the validated :class:`DynamicsParams`.
        state: the mutable :class:`State`.
        packed: the kernels' static inputs (:class:`~treesway.dynamics.pack.Packed`),
            built once; read-only, for tests and tools that call single kernels.
        dt_max: the longest sub-step of the model's stiffest tree (the aero
            method's sub-step rule), s.
        contacts: the branch-branch contact pass
            (:class:`~treesway.contacts.Contacts`), run after every frame
            step; None when ``params.collisions`` is off.
    """

    def __init__(self, model: TreeModel, wind: WindField, params: DynamicsParams | None = None,
                 seed: int = 0, state: State | None = None):
        _check_inputs(model, wind, params)
        self.model = model
        self.wind = wind
        self.params = (params or DynamicsParams()).validated()
        seed = validate.integer("seed", seed, min=0, max=validate.MAX_SEED)
        self.state = check_state(state, model) if state is not None else rest_state(model)
        self.packed: Packed = pack(model, self.params)
        self._method: AeroMethod | SpringMethod
        if self.params.method == "aero":
            self._method = AeroMethod(model, wind, self.params, self.packed)
        else:
            self._method = SpringMethod(model, wind, self.params, self.packed, seed)
        self.dt_max = max_substep(model, self.params)
        self.last_substep_dt = 0.0
        self.contact_s = 0.0  # wall time spent in the contact pass so far, s (simulate's frame split)
        # the full model's contacts move whole chains, to the fork (docs/physics.md, section 6)
        # and no contact pushes a joint past the bend limit the kernels keep (the stiffening's clamp)
        self.contacts = make_contacts(model, self.params.contact, fix_roots=bool(self.params.fix_roots),
                                      whole_chains=self.params.model == "full",
                                      bend_limit=math.sqrt(bend_params(self.params)["bend_s_max"]),
                                      ) if self.params.collisions else None

    @property
    def method(self) -> str:
        return self.params.method

    def carried_load(self) -> F64:
        """(n, 3) load each branch carries at its tip now (its own external
        load plus its whole subtree's, Eq. 19), N."""
        load = self.state.load.copy()
        kernels.propagate(self.model.branch_parent, load)
        return load

    def substeps(self, dt: float) -> tuple[int, float]:
        """How a frame step ``dt`` is divided for the tree with the most
        sub-steps: (count, sub-step length). Each tree of a forest has its own."""
        return self._method.substeps(dt)

    def branch_substeps(self, dt: float) -> int:
        """Branch sub-steps of one frame step ``dt``: each tree's sub-steps
        times its branches, summed over the trees."""
        return self._method.branch_substeps(dt)

    def step(self, dt: float) -> State:
        """Advance the state by ``dt`` s (any positive frame step).

        Raises :class:`~treesway.validate.SimulationError` (one line naming
        the tree and the time) if a tree's state goes non-finite."""
        dt = validate.positive("dt", dt, "s")
        st = self.state
        n_sub, h, branch_steps = self._method.step(st, dt)
        if self.contacts is not None:
            # the contact pass: a separate layer over the state the kernels left
            t0 = time.perf_counter()
            self.contacts.resolve(st, velocities=self.params.method == "aero")
            self.contact_s += time.perf_counter() - t0
        st.time += dt
        st.n_steps += n_sub
        st.branch_steps += branch_steps
        self.last_substep_dt = h
        return st


def _check_inputs(model, wind, params) -> None:
    """A Simulator's inputs of the wrong type: one line that names the
    argument (else an attribute error from deep in the packing, or at the
    first step)."""
    def kind(x) -> str:
        return "None" if x is None else type(x).__name__

    if not isinstance(model, TreeModel):
        hint = " (a preset's name: treesway.preset(name))" if isinstance(model, str) else ""
        raise TypeError(f"Simulator: model: expected a TreeModel, got {kind(model)}{hint}")
    if not isinstance(wind, WindField):
        from treesway.wind import WindParams

        hint = " (WindField(params) builds the field from them)" if isinstance(wind, WindParams) else ""
        raise TypeError(f"Simulator: wind: expected a WindField, got {kind(wind)}{hint}")
    if params is not None and not isinstance(params, DynamicsParams):
        hint = f" ({params_for(params)})" if isinstance(params, str) else ""
        raise TypeError(f"Simulator: params: expected a DynamicsParams or None, got {kind(params)}{hint}")
