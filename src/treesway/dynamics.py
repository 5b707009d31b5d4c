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

Effective mass, damping and the sub-step (METHOD.md §3.2): a branch's tip
obeys ``m_eff a = f - k u - c v`` with ``m_eff`` the rotational inertia about
its base of all it carries over ``L^2``, ``c`` structural (``2 zeta sqrt(k
m)``) plus the aerodynamic damping that comes from evaluating the air velocity
relative to the branch's own tip. The sub-step is the largest that divides the
caller's ``dt`` into equal parts no longer than ``substep_omega_dt / omega_max``
(semi-implicit Euler is stable below 2 and keeps the frequency within 0.5 %
at the default 0.35), so 1/24 s and 1/240 s frames give the same motion.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from . import kernels, seeds, validate
from .aero import Coefficients, PlateCoefficients
from .contacts import ContactParams, Contacts
from .model import TreeModel
from .noise import NoiseBank
from .wind import WindField

F64 = NDArray[np.float64]
METHODS = ("aero", "spring")


@dataclass(frozen=True)
class DynamicsParams:
    """Parameters of the branch dynamics (SI units).

    Attributes:
        method: ``"aero"`` (the paper) or ``"spring"`` (the baseline). Default aero.
        air_density: rho, kg/m^3. Default 1.225 (ISA, 15 C).
        coefficients: C_L(alpha), C_D(alpha) of a leaf cluster. Default
            :class:`~treesway.aero.PlateCoefficients`.
        lift: apply lift (False is the C_L = 0 ablation). Default True.
        wood_drag_cd: drag coefficient of bare branches (cylinders across the
            flow). Default 1.1 (1.0-1.2 at Re 1e3-1e5).
        reconfig_speed: speed above which foliage streamlines, m/s. Default 5.
        vogel_exponent: drag grows as ``U^(2 + b)`` above ``reconfig_speed``.
            Default -0.7 (measured -0.5 to -1).
        fix_roots: hold the trunk (each root branch) still, as the paper does.
            Default True; False lets the trunk sway too.
        substep_omega_dt: largest ``omega_max * dt_sub``. Default 0.35.
        spring_noise: the baseline's noise load amplitude ``P_B`` (Eq. 2), as a
            fraction of the mean horizontal drag load that the branch carries
            in the directional wind ``W1`` alone, so that the noise grows with
            the wind and the foliage like the load it stands for. Default 0.3.
        spring_noise_beta: spectral exponent of the baseline's noise. Default 2.
        spring_noise_rate_hz: samples per second of the baseline's noise
            tables (sets its time scale). Default 8.
        collisions: branch-branch contact (:mod:`treesway.contacts`): after
            each frame step, branches that touch are pushed apart and stop
            approaching. Default True; False gives the motion without contact.
        contact: the contact's parameters (:class:`~treesway.contacts.ContactParams`).
    """

    method: str = "aero"
    air_density: float = 1.225
    coefficients: Coefficients = field(default_factory=PlateCoefficients)
    lift: bool = True
    wood_drag_cd: float = 1.1
    reconfig_speed: float = 5.0
    vogel_exponent: float = -0.7
    fix_roots: bool = True
    substep_omega_dt: float = 0.35
    spring_noise: float = 0.3
    spring_noise_beta: float = 2.0
    spring_noise_rate_hz: float = 8.0
    collisions: bool = True
    contact: ContactParams = field(default_factory=ContactParams)

    def validated(self) -> DynamicsParams:
        validate.choice("method", self.method, METHODS)
        validate.positive("air density", self.air_density, "kg/m^3")
        self.coefficients.validated()
        validate.non_negative("wood drag coefficient", self.wood_drag_cd)
        validate.positive("reconfiguration speed", self.reconfig_speed, "m/s")
        validate.number("Vogel exponent", self.vogel_exponent, min=-2.0, max=0.0)
        validate.number("substep omega*dt", self.substep_omega_dt, min=0.01, max=1.5)
        validate.number("spring noise", self.spring_noise, min=0.0, max=10.0)
        validate.number("spring noise beta", self.spring_noise_beta, min=0.0, max=6.0)
        validate.positive("spring noise rate", self.spring_noise_rate_hz, "Hz")
        if not isinstance(self.collisions, bool):
            raise validate.ParameterError(f"collisions: got {self.collisions!r}, expected true or false")
        if not isinstance(self.contact, ContactParams):
            raise validate.ParameterError(f"contact: got {self.contact!r}, expected a ContactParams")
        self.contact.validated()
        return self


@dataclass
class State:
    """Everything that changes while stepping (``n`` = model.n_branch).

    Attributes:
        time: simulated time, s.
        u: (n, 2) tip displacement in the pre-swing bending axes, m.
        v: (n, 2) its rate, m/s.
        rot: (n, 3, 3) world rotation of each branch (columns: local axes).
        pos: (n, 3) world position of each branch's base, m.
        tip: (n, 3) world position of each tip, m.
        ex, ez: (n, 3) the pre-swing bending axes in the world.
        wind_at: (n, 3) wind at each tip at the last sub-step, m/s.
        load: (n, 3) external load on each branch (wind + force_ext) at the
            end of the last step, N, for both methods;
            :meth:`Simulator.carried_load` adds the subtrees (Eq. 19).
        wood: (n, 3) bare-wood drag on each branch at the last sub-step, N.
        force_ext: (n, 3) extra world force at each tip, N (zero unless a
            caller sets it: a pluck test, an interaction).
        n_steps: dynamics steps taken (sub-steps counted).
    """

    time: float
    u: F64
    v: F64
    rot: F64
    pos: F64
    tip: F64
    ex: F64
    ez: F64
    wind_at: F64
    load: F64
    wood: F64
    force_ext: F64
    n_steps: int = 0

    def copy(self) -> State:
        return copy.deepcopy(self)

    def matrices(self) -> NDArray[np.float32]:
        """(n, 4, 4) float32 world-from-branch-local transforms (column vectors)."""
        n = self.rot.shape[0]
        m = np.zeros((n, 4, 4), np.float32)
        m[:, :3, :3] = self.rot
        m[:, :3, 3] = self.pos
        m[:, 3, 3] = 1.0
        return m


def rest_state(model: TreeModel) -> State:
    """The state at rest (no displacement), kinematics filled in."""
    n = model.n_branch
    z3 = lambda: np.zeros((n, 3))  # noqa: E731
    st = State(time=0.0, u=np.zeros((n, 2)), v=np.zeros((n, 2)), rot=np.zeros((n, 3, 3)), pos=z3(),
               tip=z3(), ex=z3(), ez=z3(), wind_at=z3(), load=z3(), wood=z3(), force_ext=z3())
    kernels.kinematics(model.branch_parent, model.branch_rel_rot, model.branch_attach,
                       model.branch_length, st.u, st.rot, st.pos, st.tip, st.ex, st.ez)
    return st


def max_substep(model: TreeModel, params: DynamicsParams) -> float:
    """Longest stable, accurate sub-step for this model, s."""
    omega = np.sqrt(model.branch_stiffness / model.branch_eff_mass)
    if params.fix_roots:
        omega = omega[model.branch_parent >= 0]
    if omega.size == 0:
        return math.inf
    return float(params.substep_omega_dt / omega.max())


class Simulator:
    """A model, a wind field and dynamics parameters, advanced by :meth:`step`.

    Attributes:
        model: the static :class:`TreeModel`.
        wind: the :class:`WindField`.
        params: the validated :class:`DynamicsParams`.
        state: the mutable :class:`State`.
        dt_max: the longest sub-step, s.
        contacts: the branch-branch contact pass
            (:class:`~treesway.contacts.Contacts`), run after every frame
            step; None when ``params.collisions`` is off.
    """

    def __init__(self, model: TreeModel, wind: WindField, params: DynamicsParams | None = None,
                 seed: int = 0, state: State | None = None):
        self.model = model
        self.wind = wind
        self.params = (params or DynamicsParams()).validated()
        seed = validate.integer("seed", seed, min=0)
        p = self.params
        self.state = state if state is not None else rest_state(model)
        self.dt_max = max_substep(model, p)
        cl, cd = p.coefficients.tables()
        self._cl = np.ascontiguousarray(cl)
        self._cd = np.ascontiguousarray(cd)
        kp = np.zeros(kernels.N_PARAMS)
        kp[kernels.P_RHO] = p.air_density
        kp[kernels.P_LIFT] = 1.0 if p.lift else 0.0
        kp[kernels.P_RECONF_V] = p.reconfig_speed
        kp[kernels.P_VOGEL] = p.vogel_exponent
        kp[kernels.P_FIXED_ROOTS] = 1.0 if p.fix_roots else 0.0
        self._kparams = kp
        # bare-wood drag: 1/2 rho C_D (2 r) L, a cylinder across the flow
        self._wood_coef = 0.5 * p.air_density * p.wood_drag_cd * 2.0 * model.branch_radius * model.branch_length
        rng = seeds.rng(seed, "spring-noise")
        self._noise = NoiseBank(model.n_branch, 2, p.spring_noise_beta, p.spring_noise_rate_hz, rng)
        self._noise_amp = p.spring_noise * self._mean_drag_load()
        self._noise_load = np.zeros((model.n_branch, 3))
        self._noise_buf = np.zeros((model.n_branch, 2))
        self._carried = np.zeros((model.n_branch, 3))
        self.last_substep_dt = 0.0
        self.contacts = Contacts(model, p.contact, fix_roots=p.fix_roots) if p.collisions else None

    def _mean_drag_load(self) -> F64:
        """(n,) magnitude of the horizontal drag load each branch carries in
        the directional wind alone, at rest, N (the scale of Eq. 2's noise)."""
        m, w = self.model, self.wind
        st = rest_state(m)
        calm = np.zeros_like(w.textures)
        kernels.spring_forces(
            m.branch_parent, m.branch_length, st.rot, st.tip, m.plane_branch, m.plane_area,
            m.plane_normal, self._cd, self._wood_coef, calm, w.mean, w.shift, w.texel,
            0.0, self._kparams, st.force_ext, st.wind_at, st.wood, st.load)
        kernels.propagate(m.branch_parent, st.load)
        return np.linalg.norm(st.load, axis=1)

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
        """How a frame step ``dt`` is divided: (count, sub-step length)."""
        if self.params.method == "spring":
            return 1, dt
        n = max(1, math.ceil(dt / self.dt_max - 1e-9))
        return n, dt / n

    def step(self, dt: float) -> State:
        """Advance the state by ``dt`` s (any positive frame step)."""
        dt = validate.positive("dt", dt, "s")
        m, st, w = self.model, self.state, self.wind
        if self.params.method == "aero":
            n_sub, h = self.substeps(dt)
            kernels.aero_substeps(
                m.branch_parent, m.branch_rel_rot, m.branch_attach, m.branch_length, m.branch_stiffness,
                m.branch_eff_mass, m.branch_damping, self._wood_coef, m.plane_branch, m.plane_area,
                m.plane_normal, self._cl, self._cd, w.textures, w.mean_at(st.time), w.mean_at(st.time + dt),
                w.shift, w.texel, self._kparams, st.force_ext, st.time, h, n_sub,
                st.u, st.v, st.rot, st.pos, st.tip, st.ex, st.ez, st.wind_at, st.wood, st.load)
        else:
            n_sub, h = 1, dt
            t = st.time + dt
            u_old = st.u.copy()
            kernels.spring_forces(
                m.branch_parent, m.branch_length, st.rot, st.tip, m.plane_branch, m.plane_area,
                m.plane_normal, self._cd, self._wood_coef, w.textures, w.mean_at(t), w.shift, w.texel,
                t, self._kparams, st.force_ext, st.wind_at, st.wood, st.load)
            carried = self._carried
            carried[:] = st.load
            kernels.propagate(m.branch_parent, carried)  # state.load stays the external load
            nz = self._noise.sample(t, out=self._noise_buf)
            self._noise_load[:, 0] = self._noise_amp * nz[:, 0]  # P_B N_x(t), horizontal
            self._noise_load[:, 2] = self._noise_amp * nz[:, 1]  # P_B N_z(t), horizontal
            kernels.spring_pose(
                m.branch_parent, m.branch_rel_rot, m.branch_attach, m.branch_length, m.branch_stiffness,
                carried, st.wood, self._noise_load, self.params.fix_roots,
                st.u, st.rot, st.pos, st.tip, st.ex, st.ez)
            st.v[:] = (st.u - u_old) / dt
        if self.contacts is not None:
            # the contact pass: a separate layer over the state the kernels left
            self.contacts.resolve(st, velocities=self.params.method == "aero")
        st.time += dt
        st.n_steps += n_sub
        self.last_substep_dt = h
        return st
