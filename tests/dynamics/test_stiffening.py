"""The full model's large-deflection stiffening (issue 19): each joint's
restoring force ``k g(theta) u`` against the elastica of a tip-loaded
cantilever, its linear limit, its bound, its stability and the paper model
left as it was (docs/physics.md, "Large-deflection stiffening")."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from tests.conftest import one_branch
from treesway import DynamicsParams, ParameterError, Simulator, WindField, WindParams
from treesway.dynamics.params import BEND_STIFFENING_C
from treesway.trees import make_tree
from treesway.wind import named_wind

CALM = WindParams(speed=0.0, turbulence=0.0)
LENGTH = 0.5

ELASTICA_TOLERANCE_DEG = 0.6
"""The stated error of the law: the static bend under a tip load across the
branch against the elastica's chord angle, ``F L^2 / E I`` up to 10."""


def elastica_chord_deg(alpha: float) -> float:
    """The elastica of a cantilever under a tip force ``F`` of fixed direction,
    across its rest axis, ``alpha = F L^2 / E I``: the angle of its chord (base
    to tip) from the rest axis, degrees. ``E I theta'' = -F cos(theta)`` along
    the arc (theta the slope from the rest axis), ``theta(0) = 0``,
    ``theta'(L) = 0``, by shooting on ``theta'(0)``."""
    def end(k0):
        return solve_ivp(lambda s, y: [y[1], -alpha * np.cos(y[0]), np.sin(y[0]), np.cos(y[0])], [0.0, 1.0],
                         [0.0, k0, 0.0, 0.0], rtol=1e-11, atol=1e-12).y[:, -1]

    _, _, x, y = end(brentq(lambda k0: end(k0)[1], 1e-14, alpha))
    return float(np.degrees(np.arctan2(x, y)))


def _one(damping_ratio=0.5):
    return one_branch(length=LENGTH, radius=0.005, damping_ratio=damping_ratio)


def _params(**kw):
    # a free single branch: its root's ground rule widened out of the way (89 degrees)
    return DynamicsParams(**{**dict(model="full", fix_roots=False, collisions=False, wood_drag_cd=0.0,
                                    air_density=1e-9, trunk_swing_limit_deg=89.0, ground_margin=1.0), **kw})


def static_bend(load: float, dt: float = 1 / 30, seconds: float = 12.0, **kw) -> tuple[float, np.ndarray]:
    """The bend ``|u| / L`` (degrees) of a single branch under a tip force of
    ``load`` k L across its rest axis, after ``seconds``, and its rate."""
    m = _one()
    sim = Simulator(m, WindField(CALM), _params(**kw))
    sim.state.force_ext[0] = [load * float(m.branch_stiffness[0]) * LENGTH, 0.0, 0.0]
    for _ in range(int(round(seconds / dt))):
        sim.step(dt)
    return float(np.degrees(np.linalg.norm(sim.state.u[0]) / LENGTH)), sim.state.v[0].copy()


@pytest.mark.parametrize("alpha", [0.3, 1.5, 3.0, 6.0, 10.0])
def test_static_bend_follows_the_elastica(alpha):
    """Under a tip force across it, the branch's static bend is the elastica's
    chord angle within 0.6 degrees (measured: -0.47 to +0.37 degrees, for
    ``alpha = F L^2 / E I`` of 0.3-10; ``k = 3 E I / L^3``, so the load is
    ``alpha / 3`` k L). Without the stiffening the bend runs 12 degrees past
    it at ``alpha`` 10 and keeps growing."""
    bend, v = static_bend(alpha / 3.0)
    assert np.abs(v).max() < 1e-6  # settled
    assert bend == pytest.approx(elastica_chord_deg(alpha), abs=ELASTICA_TOLERANCE_DEG)
    if alpha == 10.0:
        linear, _ = static_bend(alpha / 3.0, stiffening=False)
        assert linear - elastica_chord_deg(alpha) > 10.0


def test_a_small_bend_is_the_linear_spring():
    """Small loads: the tip moves F / k (within the load's projection on the
    turned branch, 1e-4 at 0.6 degrees), bit for bit as the linear spring."""
    m = _one()
    k = float(m.branch_stiffness[0])
    runs = []
    for stiff in (True, False):
        sim = Simulator(m, WindField(CALM), _params(stiffening=stiff))
        sim.state.force_ext[0] = [0.01 * k * LENGTH, 0.0, 0.0]
        for _ in range(300):
            sim.step(1 / 30)
        runs.append(sim.state.u[0].copy())
    assert runs[0][0] == pytest.approx(0.01 * LENGTH, rel=2e-4)
    np.testing.assert_array_equal(runs[0], runs[1])


@pytest.mark.parametrize("load", [10.0, 1e2, 1e4, 1e7])
def test_no_load_bends_a_joint_past_its_limit(load):
    """Whatever the load, the bend stays under ``bend_limit_deg`` (80 by
    default; the force grows without bound toward it)."""
    bend, _ = static_bend(load)
    assert bend < 80.0
    bend, _ = static_bend(load, bend_limit_deg=60.0)
    assert bend < 60.0


@pytest.mark.parametrize("load", [0.5, 2.0])
def test_static_bend_does_not_depend_on_the_frame_step(load):
    bends = [static_bend(load, dt)[0] for dt in (1 / 24, 1 / 30, 1 / 60)]
    assert max(bends) - min(bends) < 0.01


@pytest.mark.parametrize("dt", [1 / 24, 1 / 60])
def test_a_large_pluck_never_gains_energy(dt):
    """Undamped, in still air, a twig let go at 75 degrees: the energy of its
    stiffened spring and motion never rises (the joint's step takes its force
    at the sub-step's end, ``k g(s1) u_mid``, so the spring's work is at least
    the rise of its energy), and the bend never passes where it started."""
    m = _one(damping_ratio=0.0)
    k, me = float(m.branch_stiffness[0]), float(m.branch_eff_mass[0])
    sb = np.radians(80.0) ** 2

    def energy(u, v):
        s = float(u @ u) / LENGTH ** 2
        b = 1.0 / sb  # k L^2 / 2 times the integral of g from 0 to s
        phi = s - BEND_STIFFENING_C / b ** 4 * ((b * s) ** 3 / 3 + (b * s) ** 2 / 2 + b * s + np.log1p(-b * s))
        return 0.5 * k * LENGTH ** 2 * phi + 0.5 * me * float(v @ v)

    sim = Simulator(m, WindField(CALM), _params())
    sim.state.u[0] = [np.radians(75.0) * LENGTH, 0.0]
    e = [energy(sim.state.u[0], sim.state.v[0])]
    bend = 0.0
    for _ in range(int(3 / dt)):
        sim.step(dt)
        e.append(energy(sim.state.u[0], sim.state.v[0]))
        bend = max(bend, float(np.linalg.norm(sim.state.u[0])) / LENGTH)
    assert np.all(np.diff(e) <= 1e-9 * e[0])
    assert np.degrees(bend) <= 75.0 + 1e-9


def _max_bend(model, wind, seconds, dt=1 / 30, **kw):
    """Largest own-joint bend |u| / L of a non-root branch (degrees), the
    largest turn of a branch's axis from the rest direction it has on its
    parent (degrees: ``atan(|u| / L)``), and whether it stayed finite."""
    sim = Simulator(model, WindField(wind), DynamicsParams(**kw))
    st = sim.state
    child = model.branch_parent >= 0
    bend = turn = 0.0
    for _ in range(int(round(seconds / dt))):
        sim.step(dt)
        bend = max(bend, float(np.max(np.linalg.norm(st.u[child], axis=1) / model.branch_length[child])))
        rest_dir = np.cross(st.ez[child], st.ex[child])  # the pre-swing frame's y: the rest direction
        cos = np.sum(st.rot[child][:, :, 1] * rest_dir, axis=1)
        turn = max(turn, float(np.degrees(np.arccos(np.clip(cos.min(), -1.0, 1.0)))))
    return np.degrees(bend), turn, bool(np.isfinite(st.u).all())


def test_a_storm_bends_no_joint_past_its_limit():
    """The conifer (the species whose twigs bend most) in a storm, 8 s:
    measured, its largest own-joint bend |u| / L falls from 77 to 62 degrees
    with the stiffening (a 20 s storm). "A twig never folds past its parent"
    is about that bend, from the twig's rest direction on its parent: the
    angle between a twig and its parent's axis says nothing here (at rest
    the conifer has 25 branches, the birch 219, past 90 degrees from their
    parents': drooping whorls and pendulous twigs). The axis turns by
    ``atan(|u| / L)``, at most 54.4 degrees at the 80-degree limit."""
    model = make_tree("conifer")
    bend, turn, finite = _max_bend(model, named_wind("storm"), 8.0)
    assert finite
    assert bend < 75.0
    assert turn == pytest.approx(np.degrees(np.arctan(np.radians(bend))), abs=1e-6)
    assert turn < 54.4


def test_a_hurricane_cannot_fold_a_twig_and_stays_finite(small):
    """Far beyond the field's winds (60 m/s, turbulence 15 m/s, the paper's
    field; the crown's reconfiguration off, so the loads grow as V^2): every
    joint stays under its bend limit, at 1/24 and 1/60 s, and the motion's
    energy does not grow."""
    wind = WindParams(speed=60.0, turbulence=15.0)
    for dt in (1 / 24, 1 / 60):
        sim = Simulator(small, WindField(wind), DynamicsParams(collisions=False, reconfig_speed=1e3,
                                                               vogel_exponent=0.0))
        st = sim.state
        child = small.branch_parent >= 0
        me = small.branch_eff_mass
        bend, ke = 0.0, []
        for _ in range(int(round(6.0 / dt))):
            sim.step(dt)
            bend = max(bend, float(np.max(np.linalg.norm(st.u[child], axis=1) / small.branch_length[child])))
            ke.append(0.5 * float(np.sum(me * np.sum(st.v ** 2, axis=1))))
        assert np.isfinite(st.u).all()
        assert np.degrees(bend) < 80.0
        half = len(ke) // 2
        assert max(ke[half:]) < 2.0 * max(ke[:half])


def test_the_paper_model_has_only_the_linear_spring(small):
    """``stiffening`` changes nothing in the paper's model (the motion
    tests/test_motion_recorded.py pins)."""
    runs = []
    for stiff in (True, False):
        sim = Simulator(small, WindField(named_wind("storm", model="paper")),
                        DynamicsParams(model="paper", stiffening=stiff))
        for _ in range(30):
            sim.step(1 / 30)
        runs.append(sim.state.u.copy())
    np.testing.assert_array_equal(runs[0], runs[1])


def test_bend_parameters_are_checked():
    with pytest.raises(ParameterError, match="bend_limit_deg"):
        DynamicsParams(bend_limit_deg=95.0).validated()
    with pytest.raises(ParameterError, match="bend_limit_deg"):
        DynamicsParams(bend_limit_deg=float("nan")).validated()
    with pytest.raises(ParameterError, match="stiffening"):
        DynamicsParams(stiffening=1).validated()  # type: ignore[arg-type]


def test_the_runaway_twig_without_reconfiguration_is_held(tmp_path):
    """examples/y-tree.json with a 1 m^2 plane per 33 g terminal and the
    crown's reconfiguration off ran away at every frame step (non-finite
    within 10 s at 20 m/s, its branches swinging past 90 degrees): stiffened,
    its twigs stop at their bound and it stays finite."""
    from tests.dynamics.test_dynamics import _y_tree_with_big_plane

    model = _y_tree_with_big_plane(tmp_path)
    for dt in (1 / 24, 1 / 60):
        sim = Simulator(model, WindField(WindParams(speed=20.0)),
                        DynamicsParams(fix_roots=False, collisions=False, vogel_exponent=0.0))
        bend = 0.0
        for _ in range(int(10 / dt)):
            sim.step(dt)
            bend = max(bend, float(np.max(np.linalg.norm(sim.state.u, axis=1) / model.branch_length)))
        assert np.isfinite(sim.state.u).all() and np.isfinite(sim.state.tip).all()
        assert np.degrees(bend) < 80.0
