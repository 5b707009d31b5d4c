"""Parameters of the branch dynamics."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

from treesway import validate
from treesway.contacts import ContactParams
from treesway.dynamics.coefficients import Coefficients, PlateCoefficients

METHODS = ("aero", "spring")
MODELS = ("paper", "full")


def params_for(name: str) -> str:
    """The DynamicsParams a model's or a method's name stands for, as a hint
    where the name was given in place of the params: ``"paper"`` ->
    ``DynamicsParams(model='paper')``, ``"spring"`` -> ``DynamicsParams(method='spring')``."""
    return f"DynamicsParams({'model' if name in MODELS else 'method'}={name!r})"


BEND_STIFFENING_C = 0.1386
"""``c`` of the ``full`` model's joint stiffening ``g(theta) = 1 + c theta^6 /
(1 - (theta / theta_b)^2)`` (``theta = |u| / L`` in radians, so rad^-6): the
least-squares fit of a tip-loaded cantilever's static bend to the elastica's
chord angle for ``F L^2 / E I`` up to 10 at the default bend limit of 80
degrees (docs/physics.md, "Large-deflection stiffening")."""

BEND_CLAMP = 0.999
"""A joint that a sub-step takes past this fraction of its bend limit stops
there (its outward rate removed): the pole itself is never reached."""


def default_model(method: str) -> str:
    """The model a method takes when none is given: ``full`` for the aero
    method, ``paper`` for the spring baseline (which has no other)."""
    return "full" if method == "aero" else "paper"


def default_fix_roots(model: str) -> bool:
    """Whether a model holds the trunk when not told: the paper's model holds
    it (as the paper does); the full model lets it sway."""
    return model == "paper"


@dataclass(frozen=True)
class DynamicsParams:
    """Parameters of the branch dynamics (SI units).

    Attributes:
        method: ``"aero"`` (the paper) or ``"spring"`` (the baseline). Default aero.
        model: the aero method's mechanics: ``"paper"`` (each branch on its
            own spring, under the load its subtree carries, forces from the air
            velocity relative to its own motion: the paper's model, what
            ``treesway analyze`` measures) or ``"full"`` (whole-tree dynamics:
            each branch feels its base's acceleration and passes its subtree's
            inertial reaction down, forces from the air velocity relative to
            the branch's world velocity; docs/physics.md §3). Default None: the
            method's own, ``full`` for aero and ``paper`` for spring (the
            baseline has no other); :meth:`validated` fills it in.
        air_density: rho, kg/m^3. Default 1.225 (ISA, 15 C).
        coefficients: C_L(alpha), C_D(alpha) of a leaf cluster. Default
            :class:`~treesway.dynamics.coefficients.PlateCoefficients`.
        lift: apply lift (False is the C_L = 0 ablation). Default True.
        wood_drag_cd: drag coefficient of bare branches (cylinders across the
            flow). Default 1.1 (1.0-1.2 at Re 1e3-1e5).
        reconfig_speed: speed above which foliage streamlines, m/s. Default 5.
        vogel_exponent: drag grows as ``U^(2 + b)`` above ``reconfig_speed``.
            Default -0.7 (measured -0.5 to -1). The ``full`` model takes both
            only for trees of no species (a species brings its own,
            ``Species.reconfiguration``), in its smooth law
            ``R = (1 + (V / V_r)^2)^(b / 2)`` (docs/physics.md, section 3).
        fix_roots: hold the trunk (each root branch and the straight links
            of a trunk split above it, :func:`treesway.model.stem_links`)
            still (True), as the paper does, or let it sway (False). Default None: the model's own,
            held in ``paper``, swaying in ``full``; :meth:`validated` fills it in.
        substep_omega_dt: largest ``omega_max * dt_sub`` of a tree's sub-step,
            ``omega_max`` its fastest branch's ``sqrt(k / m)``. The integrator is
            exact for each branch's oscillator, so this bounds accuracy only
            (how often the load a twig passes on is sampled), not stability.
            Default 2.5 (docs/physics.md: the accuracy-vs-cost curve).
        trunk_swing_limit_deg: with ``fix_roots=False``, the largest swing of
            a root (the trunk), degrees; at the limit it stops (no bounce).
            Default 25.
        ground_margin: a root's swing is also held below this fraction of the
            tilt at which its rest tree, tilted rigidly about the root's base,
            would touch the ground (the horizontal plane through that base), so
            that a swaying crown stays above the ground. Default 0.6.
        spring_noise: the baseline's noise load amplitude ``P_B`` (Eq. 2), as a
            fraction of the mean horizontal drag load that the branch carries
            in the directional wind ``W1`` alone, so that the noise grows with
            the wind and the foliage like the load it stands for. Default 0.3.
        spring_noise_beta: spectral exponent of the baseline's noise. Default 2.
        spring_noise_rate_hz: samples per second of the baseline's noise
            tables (sets its time scale). Default 8.
        stiffening: the ``full`` model's large-deflection stiffening of each
            joint (docs/physics.md, "Large-deflection stiffening"): the
            restoring force ``k u`` becomes ``k g(theta) u``, ``theta = |u| / L``
            the joint's bend (radians), ``g = 1 + c theta^6 / (1 - (theta /
            theta_b)^2)``: 1 for small bends (under 0.3 % to 30 degrees), the
            elastica's tip-loaded cantilever within 0.6 degrees for ``F L^2 / E I``
            up to 10, and no joint past ``theta_b``. Default True; False: the
            linear spring. The ``paper`` model has only the linear spring.
        bend_limit_deg: ``theta_b``, the bend (``|u| / L``) no joint of the
            ``full`` model reaches, degrees, 30-90. Default 80 (the elastica's
            chord angle tends to 90 degrees under a tip load across the branch).
        collisions: branch-branch contact (:mod:`treesway.contacts`): after
            each frame step, branches that touch are pushed apart and stop
            approaching. Default True; False gives the motion without contact.
        contact: the contact's parameters (:class:`~treesway.contacts.ContactParams`).
    """

    method: str = "aero"
    model: str | None = None
    air_density: float = 1.225
    coefficients: Coefficients = field(default_factory=PlateCoefficients)
    lift: bool = True
    wood_drag_cd: float = 1.1
    reconfig_speed: float = 5.0
    vogel_exponent: float = -0.7
    fix_roots: bool | None = None
    substep_omega_dt: float = 2.5
    trunk_swing_limit_deg: float = 25.0
    ground_margin: float = 0.6
    spring_noise: float = 0.3
    spring_noise_beta: float = 2.0
    spring_noise_rate_hz: float = 8.0
    stiffening: bool = True
    bend_limit_deg: float = 80.0
    collisions: bool = True
    contact: ContactParams = field(default_factory=ContactParams)

    def validated(self) -> DynamicsParams:
        """These parameters checked, with ``model`` and ``fix_roots`` left
        None filled in (a copy then): what a :class:`Simulator` runs."""
        validate.choice("method", self.method, METHODS)
        if self.model is not None:
            validate.choice("model", self.model, MODELS)
        if self.model == "full" and self.method != "aero":
            raise validate.ParameterError(f"model: got 'full' with method {self.method!r}; the full model "
                                          "is a model of the aero method (method aero; the spring method "
                                          "takes model 'paper' or None)")
        validate.positive("air_density", self.air_density, "kg/m^3")
        if not isinstance(self.coefficients, Coefficients):
            got = "None" if self.coefficients is None else type(self.coefficients).__name__
            raise validate.ParameterError(f"coefficients: got {got}, expected Coefficients (such as "
                                          "PlateCoefficients())")
        self.coefficients.validated()
        validate.non_negative("wood_drag_cd", self.wood_drag_cd)
        validate.positive("reconfig_speed", self.reconfig_speed, "m/s")
        validate.number("vogel_exponent", self.vogel_exponent, min=-2.0, max=0.0)
        validate.number("substep_omega_dt", self.substep_omega_dt, min=0.01, max=10.0)
        validate.number("trunk_swing_limit_deg", self.trunk_swing_limit_deg, min=0.0, max=89.0, unit="degrees")
        validate.number("ground_margin", self.ground_margin, min=0.0, max=1.0)
        validate.number("bend_limit_deg", self.bend_limit_deg, min=30.0, max=90.0, unit="degrees")
        validate.number("spring_noise", self.spring_noise, min=0.0, max=10.0)
        validate.number("spring_noise_beta", self.spring_noise_beta, min=0.0, max=6.0)
        validate.positive("spring_noise_rate_hz", self.spring_noise_rate_hz, "Hz")
        switches: dict[str, Any] = {}
        for switch in ("lift", "fix_roots", "stiffening", "collisions"):
            if switch == "fix_roots" and self.fix_roots is None:
                continue
            value = getattr(self, switch)
            if validate.boolean(switch, value) is not value:  # a numpy bool: kept as Python's
                switches[switch] = bool(value)
        if switches:
            return replace(self, **switches).validated()
        if not isinstance(self.contact, ContactParams):
            raise validate.ParameterError(f"contact: got {self.contact!r}, expected a ContactParams")
        self.contact.validated()
        if self.model is None or self.fix_roots is None:
            model = default_model(self.method) if self.model is None else self.model
            fix = default_fix_roots(model) if self.fix_roots is None else self.fix_roots
            return replace(self, model=model, fix_roots=fix)
        return self

    def variant(self, method: str | None = None, model: str | None = None) -> DynamicsParams:
        """These parameters with another ``method`` or ``model`` (checked and
        filled in), as that choice would run on its own: a model or trunk
        hold that was its method's or model's default becomes the new one's
        (aero's ``full`` swaying beside spring's ``paper`` held); one chosen
        otherwise is kept (the trunk freed in ``paper`` stays free in
        ``full``). ``--compare`` and the viewer's method key use it."""
        old = self.validated()
        method = old.method if method is None else method
        if model is None:
            kept = old.model if old.model != default_model(old.method) else None
            model = kept if method == "aero" else None
        assert old.fix_roots is not None and old.model is not None
        fix = old.fix_roots if old.fix_roots != default_fix_roots(old.model) else None
        return replace(old, method=method, model=model, fix_roots=fix).validated()
