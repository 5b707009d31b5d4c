"""The full model: whole-tree dynamics against the modal reference, stability, damping, threads."""

import dataclasses

import numpy as np
import pytest

from treesway import DynamicsParams, ParameterError, Simulator, WindField, WindParams, forest
from treesway.dynamics import kernels
from treesway.trees.modes import _lowest, mass_matrix

CALM = WindParams(speed=0.0, turbulence=0.0)


def _full(**kw):
    return DynamicsParams(**{**dict(model="full", fix_roots=False, collisions=False), **kw})


def test_full_needs_the_aero_method():
    with pytest.raises(ParameterError, match="aero"):
        DynamicsParams(method="spring", model="full").validated()
    with pytest.raises(ParameterError, match="model"):
        DynamicsParams(model="whole").validated()


def test_defaults_full_with_the_trunk_swaying_and_the_paper_on_request(small):
    """issue 19: the aero method runs the full model by default and its trunk
    sways; the paper's model holds the trunk unless told; the spring baseline
    has only the paper's model (so method spring alone is not an error)."""
    def resolved(**kw):
        p = DynamicsParams(**kw).validated()
        assert isinstance(p.fix_roots, bool) and isinstance(p.model, str)
        return p.model, p.fix_roots

    assert resolved() == ("full", False)
    assert resolved(model="paper") == ("paper", True)
    assert resolved(method="spring") == ("paper", True)
    assert resolved(fix_roots=True) == ("full", True)
    assert resolved(model="paper", fix_roots=False) == ("paper", False)
    assert dataclasses.replace(DynamicsParams(), model="paper").validated().fix_roots is True  # None follows
    sim = Simulator(small, WindField(WindParams()), DynamicsParams(collisions=False))
    assert (sim.params.model, sim.params.fix_roots) == ("full", False)
    for _ in range(30):
        sim.step(1 / 30)
    assert np.linalg.norm(sim.state.u[0]) > 0  # the trunk sways
    held = Simulator(small, WindField(WindParams()), DynamicsParams(fix_roots=True, collisions=False))
    for _ in range(30):
        held.step(1 / 30)
    assert np.linalg.norm(held.state.u[0]) == 0


def test_variant_keeps_a_choice_and_follows_a_default():
    """What ``--compare`` and the viewer's method key switch to: a default
    follows the new method or model, a choice made on purpose is kept."""
    full = DynamicsParams().validated()
    assert (full.variant(model="paper").model, full.variant(model="paper").fix_roots) == ("paper", True)
    spring = full.variant(method="spring")
    assert (spring.method, spring.model, spring.fix_roots) == ("spring", "paper", True)
    assert spring.variant(method="aero").model == "full"
    freed = DynamicsParams(model="paper", fix_roots=False).validated()
    assert freed.variant(model="full").fix_roots is False
    assert freed.variant(method="spring").fix_roots is False
    held = DynamicsParams(fix_roots=True).validated()
    assert held.variant(model="paper").fix_roots is True
    assert DynamicsParams(model="paper").validated().variant(method="spring").variant(method="aero").model == "full"


def test_a_pluck_rings_at_the_whole_tree_modes(small):
    """No damping, calm air (no drag): started in a mode's shape, the tree
    rings at that mode's frequency (measured: within 0.1 %) and keeps its
    energy."""
    m = dataclasses.replace(small, branch_damping=np.zeros(small.n_branch))
    M, K, _ = mass_matrix(m)
    f, phi = _lowest(M, K, 3)
    dt = 1 / 60
    for j in range(3):
        sim = Simulator(m, WindField(CALM), _full(wood_drag_cd=0.0, air_density=1e-9))
        scale = 0.01 / np.abs(phi[:, j]).max()
        sim.state.u[:] = (scale * phi[:, j]).reshape(-1, 2)
        kernels.kinematics(sim.packed.branches, sim.state.arrays())
        c = []
        for _ in range(int(8 / f[0] / dt)):
            sim.step(dt)
            c.append(phi[:, j] @ M @ sim.state.u.reshape(-1))
        c = np.array(c)
        t = np.arange(1, c.size + 1) * dt
        idx = np.flatnonzero((c[:-1] < 0) & (c[1:] >= 0))
        tc = t[idx] - c[idx] * dt / (c[idx + 1] - c[idx])
        assert (len(tc) - 1) / (tc[-1] - tc[0]) == pytest.approx(f[j], rel=0.03)
        u, v = sim.state.u.reshape(-1), sim.state.v.reshape(-1)
        assert 0.5 * K @ (u * u) + 0.5 * v @ M @ v == pytest.approx(0.5 * scale**2, rel=1e-3)


@pytest.mark.parametrize("wind", [WindParams(), WindParams(speed=20.0, turbulence=8.0)])
def test_stable_at_a_film_frame_over_a_minute(paper, wind):
    """1/24 s frames (two sub-steps), 60 s, the paper's wind and a storm: no
    non-finite state, no branch folded over (measured: largest swing 1.8 and
    22.3 degrees, the trunk's, at its stop in the storm; 4.0 and 31.4 before
    the crowns reconfigured)."""
    sim = Simulator(paper, WindField(wind), _full())
    swing = 0.0
    for _ in range(24 * 60):
        sim.step(1 / 24)
        swing = max(swing, float(np.degrees(np.arctan(np.linalg.norm(sim.state.u, axis=1)
                                                      / paper.branch_length)).max()))
    assert np.isfinite(sim.state.u).all() and np.isfinite(sim.state.v).all()
    assert swing < 60.0


def _decay(model, speed, dt=1 / 30):
    M, K, _ = mass_matrix(model)
    f, phi = _lowest(M, K, 1)
    sim = Simulator(model, WindField(WindParams(speed=speed, turbulence=0.0)), _full())
    for _ in range(int(20 / dt)):
        sim.step(dt)
    sim.state.u[:] += (0.02 / np.abs(phi[:, 0]).max() * phi[:, 0]).reshape(-1, 2)
    kernels.kinematics(sim.packed.branches, sim.state.arrays())
    c = []
    for _ in range(int(6 / f[0] / dt)):
        sim.step(dt)
        c.append(phi[:, 0] @ M @ sim.state.u.reshape(-1))
    c = np.array(c)
    c -= c[-int(1 / f[0] / dt):].mean()
    a = np.abs(c)
    peaks = a[1:-1][(a[1:-1] >= a[:-2]) & (a[1:-1] >= a[2:])][:6]
    return float(np.log(peaks[:-1] / peaks[1:]).mean() / np.pi)


def test_the_wind_damps_the_first_mode(small):
    """Free decay of the first mode: structural damping alone in still air
    (measured zeta 0.031 for the 0.04 of each branch), more in a wind that
    the tree moves against (0.094 at 3.8 m/s, 0.143 at 8 m/s; 0.105 and
    0.179 before the crowns reconfigured)."""
    still, breeze = _decay(small, 0.0), _decay(small, 3.8)
    assert 0.01 < still < 0.05
    assert breeze > 2 * still


def test_thread_count_does_not_change_a_bit(small):
    from treesway.dynamics import get_threads, max_threads, set_threads

    if max_threads() < 2:
        pytest.skip("one core: nothing to compare")
    trees = forest([small, small, small], np.array([[12.0 * i, 0, 0] for i in range(3)]),
                   yaw=np.array([0.0, 0.5, 1.0]))
    before = get_threads()
    try:
        runs = []
        for n in (1, 2):
            set_threads(n)
            sim = Simulator(trees, WindField(WindParams(speed=6.0)), _full(collisions=True))
            for _ in range(20):
                sim.step(1 / 24)
            runs.append(sim.state)
        for name in ("u", "v", "rot", "pos", "tip", "load", "wind_at"):
            np.testing.assert_array_equal(getattr(runs[1], name), getattr(runs[0], name), err_msg=name)
    finally:
        set_threads(before)


def test_full_sways_in_the_atmospheric_wind(small):
    """The full kernel samples the atmospheric field too: the tree moves, stays
    finite, and its motion differs from the same run in the paper's field."""
    from treesway.wind import named_wind

    tips = {}
    for model in ("atmospheric", "paper"):
        sim = Simulator(small, WindField(named_wind("fresh-breeze", model=model)), _full())
        rest = sim.state.tip.copy()
        for _ in range(60):
            sim.step(1 / 30)
        assert np.isfinite(sim.state.tip).all()
        tips[model] = sim.state.tip.copy()
        assert np.abs(tips[model] - rest).max() > 1e-3
    assert not np.allclose(tips["atmospheric"], tips["paper"])


def test_planes_weathervane_and_reconfigure():
    """full: a plane keeps its rest orientation to the flow as its branch
    bends (the paper's turns with the branch: edge-on at rest, bent 22 degrees,
    its drag grows by 70 %), and its drag is ``q S R C_D`` with
    ``R = (1 + V^2 / V_r^2)^(v / 2)``."""
    from tests.conftest import one_branch
    from treesway.dynamics.coefficients import PlateCoefficients

    m = one_branch(with_plane=True, area=0.1)
    speed = 8.0
    drag = {}
    for model in ("paper", "full"):
        for bent in (0.0, 0.2):
            sim = Simulator(m, WindField(WindParams(speed=speed, turbulence=0.0)),
                            _full(model=model, wood_drag_cd=0.0, lift=False))
            sim.state.u[0] = (bent, 0.0)  # bent downwind: in paper the plane turns toward the flow
            kernels.kinematics(sim.packed.branches, sim.state.arrays())
            sim.step(1e-4)
            drag[model, bent] = float(np.linalg.norm(sim.state.load[0]))
    assert drag["paper", 0.2] > 1.5 * drag["paper", 0.0]
    assert drag["full", 0.2] == pytest.approx(drag["full", 0.0], rel=1e-3)
    p = DynamicsParams()
    r = (1 + (speed / p.reconfig_speed) ** 2) ** (p.vogel_exponent / 2)  # a tree of no species: the params'
    cd0 = PlateCoefficients().cd_min
    assert drag["full", 0.0] == pytest.approx(0.5 * p.air_density * speed**2 * 0.1 * r * cd0, rel=1e-3)


def test_base_moment_grows_as_in_the_field():
    """The trunk-base moment in a steady wind, ``M ~ U^n`` over 3-10 m/s: the
    leafy broadleaf in full inside the field's 1.5-1.8 (measured 1.78; paper
    2.19: its planes turn face-on as the branches bend), the leafless one
    steeper (measured 2.01; field 1.85-2.05)."""
    from treesway.analysis.reconfiguration import moment_exponent
    from treesway.trees import make_tree

    p = DynamicsParams(model="full", fix_roots=True, collisions=False)  # the trunk held, as measured
    leafy, _ = moment_exponent(make_tree("broadleaf"), p)
    leafless, _ = moment_exponent(make_tree("broadleaf-leafless"), p)
    assert 1.5 <= leafy <= 1.8
    assert leafless > leafy + 0.1
    assert 1.85 <= leafless <= 2.05


@pytest.mark.parametrize("fix_roots", [True, False])
def test_light_branch_with_a_big_plane_in_a_storm_stays_finite(tmp_path, fix_roots):
    """The case that failed in full: examples/y-tree.json with a 1 m^2 plane
    per terminal (33 g branches), 20 m/s, went non-finite within a second at
    1/24 and 1/30 s frames. With the crowns' reconfiguration and weathervaning
    it stays finite at 1/24 and 1/60 s, and at 40 m/s with turbulence 8 m/s
    (measured largest swing 50-57 degrees at 20 m/s, 71 at 40 with the linear
    spring; 46-48 and 54 with the stiffening)."""
    from tests.dynamics.test_dynamics import _y_tree_with_big_plane

    model = _y_tree_with_big_plane(tmp_path)
    for dt, wind in ((1 / 24, WindParams(speed=20.0)), (1 / 60, WindParams(speed=20.0)),
                     (1 / 24, WindParams(speed=40.0, turbulence=8.0))):
        sim = Simulator(model, WindField(wind), _full(fix_roots=fix_roots))
        swing = 0.0
        for _ in range(int(10 / dt)):
            sim.step(dt)
            swing = max(swing, float(np.degrees(np.arctan(np.linalg.norm(sim.state.u, axis=1)
                                                          / model.branch_length)).max()))
        assert np.isfinite(sim.state.u).all() and np.isfinite(sim.state.tip).all()
        assert swing < 80.0, (dt, wind.speed, swing)


def test_contacts_work_with_full(small):
    """Branch-branch contact is a pass after the frame, over any model's
    state: two small trees 0.6 m apart with interleaved crowns, 20 s of a
    storm in full. Without contact their branches pass through each other
    (measured: 79 overlapping pairs over the frames); with it the run stays
    finite, no branch folds over (largest swing 25 degrees), contacts are
    found between the trees (655) and no pair between them is left
    overlapping after a frame."""
    from treesway.contacts import capsule_pairs
    from treesway.wind import named_wind

    f = forest([small, small], np.array([[0.0, 0, 0], [0.6, 0, 0]]), yaw=np.array([0.0, 2.0]))
    overlaps = {}
    for on in (False, True):
        sim = Simulator(f, WindField(named_wind("storm", model="paper")), _full(fix_roots=True, collisions=on))
        between = overlaps[on] = 0
        worst = 0.0
        for _ in range(24 * 20):
            sim.step(1 / 24)
            st = sim.state
            if on:
                pairs = sim.contacts.pairs
                between += int(np.sum(f.branch_tree[pairs[:, 0]] != f.branch_tree[pairs[:, 1]]))
            over = capsule_pairs(st.pos, st.tip, f.branch_radius, f.branch_parent)
            overlaps[on] += int(np.sum(f.branch_tree[over[:, 0]] != f.branch_tree[over[:, 1]]))
            worst = max(worst, float((np.linalg.norm(st.u, axis=1) / f.branch_length).max()))
        assert np.isfinite(sim.state.u).all() and np.isfinite(sim.state.v).all()
        assert worst < 1.0  # swings below 45 degrees
    assert overlaps[False] > 5
    assert sim.contacts.total_contacts > 100 and between > 5
    assert overlaps[True] == 0


def test_a_pickled_simulator_goes_on_as_the_original(small):
    """A simulator sent to another process (pickled mid-run: its wind, state
    and contact lists with it) steps on to the same bits as the one it was
    copied from (two trees with touching crowns, contact on, a storm)."""
    import pickle

    f = forest([small, small], np.array([[0.0, 0, 0], [0.6, 0, 0]]), yaw=np.array([0.0, 2.0]))
    from treesway.wind import named_wind

    sim = Simulator(f, WindField(named_wind("storm", model="paper")), _full(collisions=True))
    for _ in range(60):
        sim.step(1 / 30)
    other = pickle.loads(pickle.dumps(sim))
    assert sim.contacts.total_contacts > 0
    for _ in range(30):
        sim.step(1 / 30)
        other.step(1 / 30)
    assert np.array_equal(other.state.u, sim.state.u) and np.array_equal(other.state.tip, sim.state.tip)
    assert other.contacts.total_contacts == sim.contacts.total_contacts


def test_the_full_models_crown_stays_above_the_ground_in_a_hurricane_and_more(paper):
    """The ground rule stops the root's swing; in ``full`` the trunk's links
    above it bend too (docs/physics.md, the ground rule): at 50 m/s with 20
    m/s of turbulence, 1.5 times a hurricane, every tip stays above the
    ground (0.81 m the lowest, measured; at 100 m/s the trunk folds, 2.3 m
    below, documented)."""
    sim = Simulator(paper, WindField(WindParams(speed=50.0, turbulence=20.0)),
                    DynamicsParams(model="full", collisions=False))
    lowest = np.inf
    for _ in range(8 * 30):
        sim.step(1 / 30)
        lowest = min(lowest, float(sim.state.tip[:, 1].min()))
    assert lowest > 0.0
    assert lowest < float(paper.branch_tip[:, 1].min()) - 0.5  # and the wind did press the crown down
