from pathlib import Path

import numpy as np
import pytest

from tests.conftest import one_branch
from treesway import DynamicsParams, ParameterError, Simulator, WindField, WindParams, forest, generate_tree
from treesway.dynamics import kernels, reference, rest_state
from treesway.dynamics.pack import pack_branches
from treesway.model import Materials
from treesway.trees.generate import TreeParams

CALM = WindParams(speed=0.0, turbulence=0.0)


def _paper(**kw) -> DynamicsParams:
    """The paper's model, which this file tests (tests/dynamics/test_full.py tests the full one, the default)."""
    return DynamicsParams(model="paper", **kw)


def test_static_deflection_is_f_over_k():
    m = one_branch(length=0.5, radius=0.005, damping_ratio=0.5)
    sim = Simulator(m, WindField(CALM), _paper(fix_roots=False, wood_drag_cd=0.0))
    F = 0.3
    sim.state.force_ext[0] = [F, 0.0, 0.0]
    for _ in range(400):
        sim.step(1 / 60)
    k = m.branch_stiffness[0]
    assert sim.state.u[0, 0] == pytest.approx(F / k, rel=1e-4)
    assert abs(sim.state.u[0, 1]) < 1e-12
    # Eq. 6: the swing angle is atan(D / L)
    axis = sim.state.rot[0][:, 1]
    assert np.arctan2(axis[0], axis[1]) == pytest.approx(np.arctan(F / k / 0.5), rel=1e-9)


def _ring(sim, dt, frames):
    """Pluck branch 0 by 1 cm and record its free vibration; returns
    (u_x per frame, frequency from the interpolated upward zero crossings)."""
    sim.state.u[0] = [0.01, 0.0]
    xs = []
    for _ in range(frames):
        sim.step(dt)
        xs.append(sim.state.u[0, 0])
    x = np.array(xs)
    t = np.arange(1, x.size + 1) * dt
    idx = np.flatnonzero((x[:-1] < 0) & (x[1:] >= 0))
    tc = t[idx] - x[idx] * dt / (x[idx + 1] - x[idx])
    return x, (len(tc) - 1) / (tc[-1] - tc[0])


def test_free_vibration_frequency():
    m = one_branch(length=0.6, radius=0.006, damping_ratio=0.0)
    sim = Simulator(m, WindField(CALM), _paper(fix_roots=False, wood_drag_cd=0.0))
    x, f_measured = _ring(sim, 1 / 240, 240 * 4)
    f_expected = np.sqrt(m.branch_stiffness[0] / m.branch_eff_mass[0]) / (2 * np.pi)
    assert f_measured == pytest.approx(f_expected, rel=0.02)
    # no damping: amplitude kept
    assert np.abs(x[-240:]).max() == pytest.approx(0.01, rel=0.02)


def test_tip_load_deflects_every_ancestor(small):
    sim = Simulator(small, WindField(CALM), _paper(wood_drag_cd=0.0))
    tip = int(small.terminal[0])
    sim.state.force_ext[tip] = [0.0, 0.0, 2.0]
    for _ in range(600):
        sim.step(1 / 30)
    anc = []
    i = tip
    while small.branch_parent[i] >= 0:
        anc.append(i)
        i = small.branch_parent[i]
    u = np.linalg.norm(sim.state.u, axis=1)
    assert all(u[a] > 1e-5 for a in anc), "every non-trunk ancestor bends"
    others = np.setdiff1d(np.arange(small.n_branch), anc)
    assert np.abs(u[others]).max() < 1e-9, "branches off the path carry no load"
    # each ancestor deflects by (carried load perpendicular to it) / k
    carried = sim.carried_load()
    for a in anc:
        f = carried[a]
        fp = np.array([f @ sim.state.ex[a], f @ sim.state.ez[a]])
        np.testing.assert_allclose(sim.state.u[a], fp / small.branch_stiffness[a], rtol=1e-3, atol=1e-9)
    # a thicker (stiffer) ancestor deflects less than the thin tip under the same load
    thick = max(anc, key=lambda a: small.branch_radius[a])
    assert small.branch_stiffness[thick] > small.branch_stiffness[tip]
    assert u[thick] < u[tip]


def test_no_blow_up_in_a_storm(small):
    """10 minutes in a 30 m/s gusty wind: finite, bounded swings, no energy growth."""
    sim = Simulator(small, WindField(WindParams(speed=30.0, turbulence=12.0, beta=5 / 3)), _paper())
    angles = []
    for k in range(600 * 30):
        sim.step(1 / 30)
        if k % 30 == 0:
            angles.append(np.arctan(np.linalg.norm(sim.state.u, axis=1) / small.branch_length))
    a = np.array(angles)
    assert np.isfinite(sim.state.u).all() and np.isfinite(sim.state.rot).all()
    assert a.max() < np.radians(80)
    # bounded: the last minutes swing no more than the first ones (no growth)
    assert a[-120:].max() < 1.5 * a[10:130].max() + 1e-6


def test_same_seed_same_motion(small):
    def run(seed):
        sim = Simulator(small, WindField(WindParams(seed=seed)), _paper(), seed=seed)
        for _ in range(90):
            sim.step(1 / 30)
        return sim.state.tip.copy()

    np.testing.assert_array_equal(run(1), run(1))
    assert not np.allclose(run(1), run(2))


@pytest.mark.parametrize("method", ["aero", "spring"])
def test_frame_rate_independence(small, method):
    def rms(dt, seconds=60.0):
        sim = Simulator(small, WindField(WindParams()), _paper(method=method))
        tips = []
        for k in range(int(round(seconds / dt))):
            sim.step(dt)
            t = (k + 1) * dt
            if t >= 5.0 and abs(t * 24 - round(t * 24)) < 1e-6:  # sample both at 24 Hz
                tips.append(sim.state.tip[small.terminal].copy())
        x = np.array(tips)
        return (x - x.mean(0)).std(axis=0).mean(axis=0), x.mean(0)

    r24, m24 = rms(1 / 24)
    r240, m240 = rms(1 / 240)
    np.testing.assert_allclose(r24, r240, rtol=0.1)
    np.testing.assert_allclose(m24, m240, atol=0.05 * np.abs(m24 - small.branch_tip[small.terminal]).max() + 1e-4)


def test_substeps_divide_the_frame(small):
    sim = Simulator(small, WindField(WindParams()), _paper())
    for dt in (1 / 24, 1 / 240, 0.1):
        n, h = sim.substeps(dt)
        assert n * h == pytest.approx(dt) and h <= sim.dt_max + 1e-15


def _random_trees():
    for seed in range(4):
        rng = np.random.default_rng(seed)
        nt = int(rng.integers(3, 40))
        yield generate_tree(TreeParams(n_terminal=nt, n_branch=2 * nt - 1 + int(rng.integers(0, 10)),
                                       leaves_per_terminal=3), seed=seed)


def test_kernels_match_branch_by_branch_reference():
    for m in _random_trees():
        rng = np.random.default_rng(m.n_branch)
        st = rest_state(m)
        st.u[:] = rng.normal(0, 0.05, size=st.u.shape)
        kernels.kinematics(pack_branches(m), st.arrays())
        rot, pos, tip = reference.accumulate(m, st.u)
        np.testing.assert_allclose(st.rot, rot, atol=1e-12)
        np.testing.assert_allclose(st.pos, pos, atol=1e-12)
        np.testing.assert_allclose(st.tip, tip, atol=1e-12)
        ext = rng.standard_normal((m.n_branch, 3))
        load = ext.copy()
        kernels.propagate(m.branch_parent, load)
        np.testing.assert_allclose(load, reference.propagate(m, ext), atol=1e-12)


def test_trunk_feels_the_leaves(small):
    """The load of the leaf clusters reaches the trunk (the trap in docs/physics.md §3, Propagation)."""
    sim = Simulator(small, WindField(WindParams(turbulence=0.0)), _paper())
    for _ in range(60):
        sim.step(1 / 30)
    # the trunk carries at least the downwind load of all the terminal branches
    carried = sim.carried_load()
    assert carried[0, 0] >= carried[small.terminal, 0].sum() > 0


def test_forest_steps_like_separate_trees(small):
    wind = WindParams(turbulence=0.0)
    single = Simulator(small, WindField(wind), _paper())
    both = Simulator(forest([small, small], np.array([[0, 0, 0], [30.0, 0, 0]])), WindField(wind), _paper())
    for _ in range(60):
        single.step(1 / 30)
        both.step(1 / 30)
    n = small.n_branch
    u = np.sort(np.linalg.norm(single.state.u, axis=1))
    u2 = np.sort(np.linalg.norm(both.state.u, axis=1))
    np.testing.assert_allclose(np.sort(np.concatenate([u, u])), u2, rtol=1e-9, atol=1e-15)
    assert both.model.roots.size == 2 and both.model.n_branch == 2 * n


def test_sway_trunk_option(small):
    sim = Simulator(small, WindField(WindParams()), _paper(fix_roots=False))
    for _ in range(60):
        sim.step(1 / 30)
    assert np.linalg.norm(sim.state.u[0]) > 0
    fixed = Simulator(small, WindField(WindParams()), _paper())
    for _ in range(60):
        fixed.step(1 / 30)
    assert np.linalg.norm(fixed.state.u[0]) == 0


def test_bad_dynamics_input(small):
    sim = Simulator(small, WindField(WindParams()), _paper())
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ParameterError, match="dt"):
            sim.step(bad)
    with pytest.raises(ParameterError, match="method"):
        Simulator(small, WindField(WindParams()), DynamicsParams(method="euler"))
    with pytest.raises(ParameterError, match="speed"):
        WindField(WindParams(speed=-3))
    with pytest.raises(ParameterError, match="speed"):
        WindField(WindParams(speed=1e6))
    with pytest.raises(ParameterError, match="elastic_modulus_pa"):
        Materials(elastic_modulus_pa=-1.0).validated()
    with pytest.raises(ParameterError, match="damping_ratio"):
        Materials(damping_ratio=float("nan")).validated()


def test_spring_pose_equals_kinematics(small):
    """The spring method's pose is D = P / k with the kinematics pass: with the
    load that gives a chosen u it must pose the tree exactly like kinematics does."""
    rng = np.random.default_rng(3)
    u = rng.normal(0, 0.03, size=(small.n_branch, 2))
    u[small.branch_parent < 0] = 0.0
    ref = rest_state(small)
    ref.u[:] = u
    br = pack_branches(small)
    kernels.kinematics(br, ref.arrays())
    # the carried load along the reference's pre-swing axes is k u; the tips'
    # own loads are what is left after the children's
    carried = (ref.ex * u[:, :1] + ref.ez * u[:, 1:]) * small.branch_stiffness[:, None]
    own = carried.copy()
    child = small.branch_parent >= 0
    np.add.at(own, small.branch_parent[child], -carried[child])
    sim = Simulator(small, WindField(CALM), _paper(method="spring", spring_noise=0.0, wood_drag_cd=0.0))
    sim.state.force_ext[:] = own
    sim.step(1 / 30)
    np.testing.assert_allclose(sim.state.u, u, atol=1e-12)
    np.testing.assert_allclose(sim.state.rot, ref.rot, atol=1e-12)
    np.testing.assert_allclose(sim.state.tip, ref.tip, atol=1e-12)


def test_spring_method_pushes_only_horizontally(small):
    sim = Simulator(small, WindField(WindParams(turbulence=3.0)), _paper(method="spring"))
    for _ in range(30):
        sim.step(1 / 30)
    assert np.abs(sim.state.load[:, 1]).max() == 0.0 and np.abs(sim.state.load[:, 0]).max() > 0
    np.testing.assert_allclose(sim.carried_load()[0], sim.state.load.sum(axis=0), rtol=1e-12)


def test_fused_frame_equals_branch_by_branch_reference(small):
    """kernels.aero_frame fuses forces, propagation, integration and
    kinematics per tree; it must agree with the plain reference frame
    (matrix-exponential propagator, central-difference damping Jacobian,
    recursion over children) on a moving tree."""
    wind = WindField(WindParams(speed=8.0, turbulence=3.0))
    for method_dt in (1 / 30, 1 / 24, 0.1):
        sim = Simulator(small, wind, _paper())
        for _ in range(20):
            sim.step(1 / 30)
        fresh = Simulator(small, wind, _paper(), state=sim.state.copy())
        ref = reference.aero_frame(fresh, method_dt)
        fresh.step(method_dt)
        st = fresh.state
        assert np.abs(st.u).max() > 1e-3
        np.testing.assert_allclose(st.u, ref.u, rtol=1e-6, atol=1e-10)
        np.testing.assert_allclose(st.v, ref.v, rtol=1e-5, atol=1e-8)
        np.testing.assert_allclose(st.tip, ref.tip, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(st.load, ref.load, rtol=1e-9, atol=1e-12)


# ---------------------------------------------------------------------------
# the exact integrator, threads, blow-ups, the ground
# ---------------------------------------------------------------------------


def test_propagator_is_the_exact_oscillator_step():
    """The closed-form propagator equals the matrix exponential of
    m u'' + c u' + k u = f (f held), under-, critically and over-damped."""
    from treesway.dynamics.integrator import propagator

    rng = np.random.default_rng(7)
    for zeta in (0.0, 0.04, 0.7, 1.0, 1.0 + 1e-9, 3.0, 40.0):
        k, m = rng.uniform(1, 500), rng.uniform(0.01, 2.0)
        c = 2 * zeta * np.sqrt(k * m)
        for h in (1e-5, 1e-3, 0.05, 0.7):
            a1, b, cc, d, bu, bv = propagator(np.array([k]), np.array([m]), np.array([c]), h)[0]
            e = reference.propagator_expm(k, m, c, h)
            np.testing.assert_allclose([a1 + 1, b, bu, cc, d, bv], [*e[0], *e[1]], rtol=1e-6, atol=1e-12)


def test_pluck_frequency_and_amplitude_at_a_long_sub_step():
    """One sub-step per 1/24 s frame (omega dt = 3.1, past semi-implicit
    Euler's limit of 2): the free vibration keeps sqrt(k/m)/2pi within 2 % and
    its amplitude (no damping: exact)."""
    m = one_branch(length=0.4, radius=0.006, damping_ratio=0.0)
    omega = np.sqrt(m.branch_stiffness[0] / m.branch_eff_mass[0])
    dt = 1 / 24
    sim = Simulator(m, WindField(CALM), _paper(fix_roots=False, wood_drag_cd=0.0,
                                                      substep_omega_dt=omega * dt * 1.01))
    assert sim.substeps(dt)[0] == 1 and omega * dt > 2
    _, f_measured = _ring(sim, dt, 24 * 8)
    assert f_measured == pytest.approx(omega / (2 * np.pi), rel=0.02)
    energy = 0.5 * m.branch_stiffness[0] * sim.state.u[0] ** 2 + 0.5 * m.branch_eff_mass[0] * sim.state.v[0] ** 2
    assert energy.sum() == pytest.approx(0.5 * m.branch_stiffness[0] * 0.01**2, rel=1e-9)


def test_aerodynamic_damping_never_adds_energy_at_any_step():
    """A light twig with a large plane in still air is damped by its own
    motion through the air; with the damping implicit, its energy falls every
    frame even when the frame is far longer than the air's damping time."""
    m = one_branch(length=0.6, radius=0.006, with_plane=True, normal=(0.0, 0.0, 1.0), area=1.0)
    k, mass = m.branch_stiffness[0], m.branch_eff_mass[0]
    for dt in (1 / 240, 1 / 24, 0.5):
        sim = Simulator(m, WindField(CALM), _paper(fix_roots=False, substep_omega_dt=10.0))
        sim.state.u[0] = [0.05, 0.02]
        sim.state.v[0] = [3.0, -1.0]
        energy = []
        for _ in range(40):
            sim.step(dt)
            energy.append(0.5 * k * (sim.state.u[0] ** 2).sum() + 0.5 * mass * (sim.state.v[0] ** 2).sum())
        e = np.array(energy)
        assert np.isfinite(e).all() and (np.diff(e) <= 1e-12 * e[0]).all(), dt
        assert e[-1] < 0.5 * e[0]


def _y_tree_with_big_plane(tmp_path):
    import json

    from treesway.trees.treefile import load_tree

    d = json.loads((Path(__file__).resolve().parents[2] / "examples" / "y-tree.json").read_text())
    del d["foliage"]
    d["planes"] = {"branch": [3, 4, 5, 6], "area": [1.0] * 4, "normal": [[0.0, 0.0, 1.0]] * 4}
    path = tmp_path / "y-big-plane.json"
    path.write_text(json.dumps(d))
    return load_tree(path)


def test_light_branch_with_a_big_plane_in_a_storm_stays_finite(tmp_path):
    """issue 11: examples/y-tree.json without foliage, a 1 m^2 plane per
    terminal, 20 m/s: the aerodynamic damping of a light branch is stiff (it
    blew up to 1e45 m, then a ZeroDivisionError). Now it stays finite and
    bounded at every frame step."""
    model = _y_tree_with_big_plane(tmp_path)
    for dt in (1 / 24, 1 / 60):
        sim = Simulator(model, WindField(WindParams(speed=20.0)), _paper())
        swing = 0.0
        for _ in range(int(10 / dt)):
            sim.step(dt)
            swing = max(swing, float(np.degrees(np.arctan(np.linalg.norm(sim.state.u, axis=1)
                                                          / model.branch_length)).max()))
        assert np.isfinite(sim.state.u).all() and np.isfinite(sim.state.tip).all()
        assert swing < 89.0


@pytest.mark.parametrize("method", ["aero", "spring"])
def test_non_finite_state_stops_with_the_tree_and_the_time(small, method):
    """A state that goes non-finite anyway (here a NaN pushed on a twig of the
    second tree) stops the run with one line naming that tree and the time."""
    from treesway import SimulationError

    two = forest([small, small], np.array([[0, 0, 0], [30.0, 0, 0]]))
    sim = Simulator(two, WindField(WindParams()), _paper(method=method))
    for _ in range(3):
        sim.step(1 / 30)
    sim.state.force_ext[two.tree_branch_start[1] + 5] = [np.nan, 0.0, 0.0]
    with pytest.raises(SimulationError) as err:
        sim.step(1 / 30)
    msg = str(err.value)
    assert "\n" not in msg and "(tree 1 of 2)" in msg and two.tree_name[1] in msg
    assert "t = 0.1" in msg  # the failing frame ends at 0.1333 s, started at 0.1 s


def test_thread_count_does_not_change_a_bit(small):
    """Trees step in parallel, one tree per thread at a time: any thread count
    gives bit-identical results (both methods, the aero method in both
    models, several trees of different stiffness, so that they also have
    different sub-steps)."""
    from treesway.dynamics import get_threads, max_threads, set_threads

    if max_threads() < 2:
        pytest.skip("one core: nothing to compare")
    stiff = generate_tree(TreeParams(n_terminal=9, n_branch=20, leaves_per_terminal=2), seed=4)
    trees = forest([small, stiff, small, stiff, stiff], np.array([[12.0 * i, 0, 0] for i in range(5)]),
                   yaw=np.array([0.0, 0.5, 1.0, 1.5, 2.0]))
    before = get_threads()
    try:
        for method, model in (("aero", "paper"), ("aero", "full"), ("spring", "paper")):
            runs = []
            for n in (1, 2, max_threads()):
                set_threads(n)
                sim = Simulator(trees, WindField(WindParams(speed=6.0)), DynamicsParams(method=method, model=model))
                for _ in range(20):
                    sim.step(1 / 24)
                runs.append(sim.state)
            for other in runs[1:]:
                for name in ("u", "v", "rot", "pos", "tip", "load", "wind_at"):
                    np.testing.assert_array_equal(getattr(other, name), getattr(runs[0], name), err_msg=name)
    finally:
        set_threads(before)
    n_sub = Simulator(trees, WindField(WindParams()), _paper())._method.plan(1 / 24).n_sub
    assert len(set(n_sub.tolist())) > 1, "the trees should have different sub-steps"


def _tip_series(model, dt, seconds, warmup, keep=None, **dyn):
    sim = Simulator(model, WindField(WindParams()), _paper(**dyn))
    keep = keep or dt
    every = int(round(keep / dt))
    out = []
    for k in range(int(round(seconds / dt))):
        sim.step(dt)
        if k >= int(round(warmup / dt)) and (k + 1) % every == 0:
            out.append(sim.state.tip[model.terminal].copy())
    return np.array(out)


def _acceleration_peak(x, dt, segment=4.0):
    """Frequency at which the acceleration spectrum f^4 S(f) of rows of ``x``
    peaks over 0.2 Hz .. 0.4 / dt (parabolic interpolation of the log)."""
    from treesway.noise import welch_spectrum

    f, p = welch_spectrum(x.T, fs=1 / dt, nperseg=int(round(segment / dt)))
    a = f**4 * p
    sel = np.flatnonzero((f >= 0.2) & (f <= 0.4 / dt))
    j = sel[np.argmax(a[sel])]
    y0, y1, y2 = np.log(a[j - 1:j + 2])
    return f[j] + 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2) * (f[1] - f[0])


def test_frame_steps_match_a_fine_reference(small):
    """At frame steps of 1/24, 1/30 and 1/60 s with the default sub-step rule,
    terminal-tip RMS per wind axis is within 5 % and the spectral peak (of the
    tip acceleration spectrum, where the tree's resonances show through the
    red wind) within 2 % of a run at 1/2400 s frames (0.42 ms steps), compared
    at the same frame times. (The paper tree and a second species:
    benchmarks/accuracy.py, docs/physics.md.)"""
    from treesway.measure import wind_axes

    axes = wind_axes(WindParams().direction)
    ref = _tip_series(small, 1 / 2400, 12.0, 2.0, keep=1 / 240)
    for dt in (1 / 24, 1 / 30, 1 / 60):
        every = int(round(dt * 240))
        r = ref[every - 1::every]
        x = _tip_series(small, dt, 12.0, 2.0)
        assert x.shape == r.shape
        assert Simulator(small, WindField(WindParams()), _paper()).substeps(dt)[1] > 8 * (1 / 2400)
        for a in axes:
            xr = (r - r.mean(0)) @ a
            xx = (x - x.mean(0)) @ a
            assert np.sqrt((xx**2).mean()) == pytest.approx(np.sqrt((xr**2).mean()), rel=0.05)
            assert _acceleration_peak(xx, dt) == pytest.approx(_acceleration_peak(xr, dt), rel=0.02)


def test_free_trunk_keeps_the_crown_above_the_ground(paper):
    """issue 11: with the trunk free in a storm the crown went 1.4-2.7 m below
    the ground (the plane through the root's base). The root's swing stops at
    its limit (the ground rule), so every branch stays above the ground.
    The ground rule is the kernels' (the contact pass never turns a branch
    by more than a tenth of its length a round and is tested on its own in
    test_contacts.py), so this runs without it: at 100 m/s with the trunk
    free the median tip moves 0.4-0.6 m a frame (the fastest 2 m),
    the candidate list is rebuilt every frame and the contact pass takes
    50-170 ms a frame, over a minute for these 12 s."""
    from treesway.dynamics.pack import ground_swing_limit

    p = _paper(fix_roots=False, collisions=False)
    sim = Simulator(paper, WindField(WindParams(speed=100.0, turbulence=40.0)), p)
    root = int(paper.roots[0])
    limit = float(ground_swing_limit(paper, p.trunk_swing_limit_deg, p.ground_margin)[0])
    lowest, swing = np.inf, 0.0
    for _ in range(12 * 30):
        sim.step(1 / 30)
        lowest = min(lowest, float(sim.state.tip[:, 1].min()), float(np.delete(sim.state.pos[:, 1], root).min()))
        swing = max(swing, float(np.arctan(np.linalg.norm(sim.state.u[root]) / paper.branch_length[root])))
    assert lowest > 0.0
    assert swing == pytest.approx(limit, rel=1e-9), "the storm drives the trunk to its stop"
    assert np.degrees(limit) <= p.trunk_swing_limit_deg


def test_a_gusty_wind_runs_the_kernels_compiled_for_a_steady_one():
    """Without gusts the mean wind is a read-only array, with them a new
    one: both must reach the kernels as the same type, or the first gusty
    frame compiles them again (inside a timed simulate run)."""
    from treesway.dynamics import kernels
    from treesway.scene import Scene
    from treesway.trees.presets import make_tree as preset

    for model, kernel in (("paper", kernels.aero_tree), ("full", kernels.full_tree)):
        dyn = DynamicsParams(model=model)
        Scene(preset("small"), dynamics=dyn).advance(1 / 30)
        n = len(kernel.signatures)
        Scene(preset("small"), WindParams(gust=0.4, gust_direction_deg=15.0), dyn).advance(1 / 30)
        Scene(preset("small"), WindParams(step_gust_mps=2.0, step_gust_time_s=0.0), dyn).advance(1 / 30)
        assert len(kernel.signatures) == n, model


def test_a_state_of_another_tree_is_refused_when_the_simulator_is_made(small):
    """A simulator given a state of another tree failed at its first step
    with numpy's broadcast error; it is refused where it is given, naming
    the array and the branch counts, as a state of the wrong dtype or a
    thing that is not a state are."""
    from treesway import preset, rest_state

    wind = WindField(WindParams())
    with pytest.raises(ParameterError, match=r"state: u has shape \(1160, 2\), expected \(31, 2\) for the 31 "
                                             r"branches of 'small' \(a state of a tree of 1160 branches\?\)"):
        Simulator(small, wind, state=rest_state(preset("paper")))
    st = rest_state(small)
    st.u.flags.writeable = False
    with pytest.raises(ParameterError, match="state: u is read-only; the simulator steps the state in place"):
        Simulator(small, wind, state=st)
    # another dtype or layout (np.load's float32, a Fortran-order copy) is taken as its float64 copy, as before
    st = rest_state(small)
    st.tip, st.rot = st.tip.astype(np.float32), np.asfortranarray(st.rot)
    sim = Simulator(small, wind, state=st)
    assert sim.state.tip.dtype == np.float64 and sim.state.rot.flags.c_contiguous
    sim.step(0.01)
    with pytest.raises(ParameterError, match="state: expected a State"):
        Simulator(small, wind, state={"u": 0})
    own = rest_state(small)
    Simulator(small, wind, state=own).step(0.01)  # its own state: taken, and stepped in place
    assert np.abs(own.u).max() > 0
