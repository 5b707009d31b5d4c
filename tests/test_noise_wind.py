import numpy as np
import pytest

from treesway import ParameterError, WindField, WindParams
from treesway.noise import NoiseBank, fit_spectral_exponent, noise_1d, noise_2d
from treesway.wind import sample_wind_reference


@pytest.mark.parametrize("beta", [1.0, 5.0 / 3.0, 2.0, 3.0])
def test_noise_1d_exponent(beta):
    x = noise_1d(2**16, beta, np.random.default_rng(1))
    assert abs(np.max(np.abs(x)) - 1.0) < 1e-12
    assert fit_spectral_exponent(x) == pytest.approx(beta, abs=0.1)


@pytest.mark.parametrize("beta", [5.0 / 3.0, 2.0, 3.0])
def test_noise_2d_cuts_have_exponent_beta(beta):
    t = noise_2d(512, beta, np.random.default_rng(2))
    # rows and columns are 1D cuts; both see beta (isotropic spectrum |k|^-(beta+1))
    rows = fit_spectral_exponent(t, nperseg=512, band=(0.01, 0.15))
    cols = fit_spectral_exponent(t.T, nperseg=512, band=(0.01, 0.15))
    assert rows == pytest.approx(beta, abs=0.15)
    assert cols == pytest.approx(beta, abs=0.15)


def test_noise_is_periodic_and_seeded():
    a = noise_1d(1024, 2.0, np.random.default_rng(5))
    b = noise_1d(1024, 2.0, np.random.default_rng(5))
    np.testing.assert_array_equal(a, b)
    # periodic: the jump across the seam is like any other step
    steps = np.abs(np.diff(a))
    assert abs(a[0] - a[-1]) < 5 * steps.max()


def test_noise_bank_channels_differ():
    bank = NoiseBank(100, 3, 2.0, 10.0, np.random.default_rng(0))
    x = bank.sample(3.7)
    assert x.shape == (100, 3) and np.abs(x).max() <= 1.0
    assert np.std(x) > 0.05


def test_bad_beta():
    with pytest.raises(ParameterError, match="beta"):
        noise_1d(64, float("nan"), np.random.default_rng(0))
    with pytest.raises(ParameterError, match="beta"):
        WindParams(beta=-1).validated()


@pytest.mark.parametrize("size", [256, 24])  # the kernels wrap a power of two with a mask, others in floats
def test_wind_sampler_matches_reference(size):
    f = WindField(WindParams(direction_deg=30.0, seed=3, texture_size=size))
    pts = np.random.default_rng(0).uniform(-20, 20, size=(200, 3))
    for t in (0.0, 1.3, 47.0, 4.0e4):  # the last: textures shifted by thousands of texels
        np.testing.assert_allclose(f.sample(pts, t), sample_wind_reference(f, pts, t), atol=1e-9)


def test_wind_mean_and_amplitude():
    p = WindParams(speed=3.8, turbulence=2.2, direction_deg=90.0)
    f = WindField(p)
    np.testing.assert_allclose(f.mean, [0.0, 0.0, 3.8], atol=1e-12)
    assert np.abs(f.textures).max() == pytest.approx(2.2)
    # W = W1 + W2: the mean over a large sample is close to W1
    pts = np.random.default_rng(1).uniform(0, 128, size=(20000, 3))
    w = f.sample(pts, 0.0)
    np.testing.assert_allclose(w.mean(axis=0), f.mean, atol=0.25)


def test_turbulence_moves_with_the_wind():
    """C(z, x) is frozen turbulence: the pattern at x + U t at time t is the
    pattern at x at time 0."""
    f = WindField(WindParams(speed=4.0, direction_deg=0.0))
    pts = np.random.default_rng(2).uniform(0, 10, size=(50, 3))
    t = 2.5
    moved = pts + np.array([4.0 * t, 0, 0])
    np.testing.assert_allclose(f.sample(moved, t)[:, 2], f.sample(pts, 0.0)[:, 2], atol=1e-9)
    np.testing.assert_allclose(f.sample(moved, t)[:, 0], f.sample(pts, 0.0)[:, 0], atol=1e-9)


def test_every_component_varies_in_time():
    f = WindField(WindParams(direction_deg=0.0))
    series = np.array([f.sample(np.array([[1.0, 5.0, 2.0]]), t)[0] for t in np.arange(0, 20, 0.1)])
    assert (series.std(axis=0) > 0.05).all()  # vertical gusts too, wind along x


def test_calm_turbulence_still_evolves():
    f = WindField(WindParams(speed=0.0, turbulence=1.0))
    p = np.array([[1.0, 4.0, 2.0]])
    assert np.linalg.norm(f.sample(p, 0.0) - f.sample(p, 5.0)) > 1e-3


@pytest.mark.parametrize("direction", [0.0, 90.0])
def test_realistic_wind_component_ratios(direction):
    """IEC 61400-1 ratios (crosswind 0.8, vertical 0.5 of downwind) for a wind
    along an axis (oblique winds drift toward 1: see WindParams.realistic)."""
    p = WindParams.realistic(speed=8.0, direction_deg=direction, seed=1)
    f = WindField(p)
    pts = np.random.default_rng(0).uniform(0, 128, size=(40000, 3))
    w = f.sample(pts, 0.0) - f.mean
    a = np.radians(direction)
    down = np.array([np.cos(a), 0, np.sin(a)])
    cross = np.array([-np.sin(a), 0, np.cos(a)])
    su, sv, sw = (w @ down).std(), (w @ cross).std(), w[:, 1].std()
    # the three textures differ in their own peak-to-std ratio, so allow 25 %
    assert sv / su == pytest.approx(0.8, rel=0.25)
    assert sw / su == pytest.approx(0.5, rel=0.25)


def test_gusts_change_w1_within_bounds():
    steady = WindField(WindParams(speed=5.0))
    np.testing.assert_array_equal(steady.mean_at(3.0), steady.mean)
    f = WindField(WindParams(speed=5.0, gust=0.4, gust_direction_deg=20.0, seed=2))
    m = np.array([f.mean_at(t) for t in np.arange(0.0, 600.0, 0.25)])
    speed = np.linalg.norm(m, axis=1)
    ang = np.degrees(np.arctan2(m[:, 2], m[:, 0]))
    assert speed.min() >= 5.0 * 0.6 - 1e-9 and speed.max() <= 5.0 * 1.4 + 1e-9
    assert speed.std() > 0.2 and np.abs(ang).max() <= 20.0 + 1e-9 and ang.std() > 2.0
    assert np.abs(m[:, 1]).max() == 0.0  # W1 stays horizontal
    # slow: gusts change over seconds, not frames
    assert np.abs(np.diff(speed)).max() < 0.2 * speed.std() * 4


def test_gusts_move_the_tree_more(small):
    from treesway import DynamicsParams, Simulator

    def rms(gust):
        sim = Simulator(small, WindField(WindParams(turbulence=0.0, gust=gust)), DynamicsParams())
        tips = []
        for k in range(30 * 40):
            sim.step(1 / 30)
            if k > 150:
                tips.append(sim.state.tip[small.terminal, 0].copy())
        return np.array(tips).std(axis=0).mean()

    assert rms(0.5) > 3 * rms(0.0)


def test_wind_field_cannot_be_changed_after_it_is_built():
    """A wind is an input: reassigning W1 or writing into the textures fails
    loudly instead of being silently ignored by some readers."""
    w = WindField(WindParams(gust=0.3))
    with pytest.raises(AttributeError, match="cannot be changed"):
        w.mean = w.mean + 1.0
    with pytest.raises(ValueError):
        w.textures[0, 0, 0] = 1.0
    with pytest.raises(ValueError):
        w.mean[0] = 1.0


@pytest.mark.parametrize("gust", [0.0, 0.3])
def test_step_gust_is_a_wind_parameter(gust):
    """The step gust raises W1 downwind from its start time on, with or without
    fluctuating gusts (a gusty wind used to ignore it)."""
    base = WindField(WindParams(gust=gust, direction_deg=90.0))
    step = WindField(WindParams(gust=gust, direction_deg=90.0, step_gust_mps=2.0, step_gust_time_s=5.0))
    np.testing.assert_allclose(step.mean_at(4.9), base.mean_at(4.9))
    np.testing.assert_allclose(step.mean_at(5.0) - base.mean_at(5.0), [0.0, 0.0, 2.0], atol=1e-12)


@pytest.mark.parametrize("gust", [0.0, 0.3])
def test_analysis_gust_test_sees_the_gust(small, gust):
    """With --gust 0.3 the propagation test used to run both twins in the same
    wind and judge claim 3 on a zero response."""
    from treesway.analysis.common import AnalysisParams
    from treesway.analysis.probes import gust_test

    params = AnalysisParams(seconds=1.0, warmup=1.0, seeds=1, gust_seconds=1.0).validated()
    out, strip = gust_test(small, WindParams(gust=gust), 0, params)
    assert out["final_downwind_tips_m"] > 1e-5 and np.abs(strip).max() > 1e-5


def test_one_function_derives_every_seed():
    from treesway import seeds
    from treesway.leaves import LeafMotion
    from treesway.model import build_model

    a = seeds.rng(3, "leaves").random(4)
    np.testing.assert_array_equal(a, seeds.rng(3, "leaves").random(4))
    assert not np.allclose(a, seeds.rng(3, "wind").random(4))
    assert not np.allclose(a, seeds.rng(4, "leaves").random(4))
    # the consumers use it: a WindField's textures are its "wind" stream's draws
    from treesway.noise import noise_2d

    np.testing.assert_allclose(WindField(WindParams(seed=5, texture_size=16)).textures[0],
                               2.2 * noise_2d(16, 3.0, seeds.rng(5, "wind")))
    with pytest.raises(ParameterError, match="random stream"):
        seeds.rng(0, "nope")
    assert seeds.wind_seed(2, 3) == 5
    m = build_model(np.array([-1]), np.zeros((1, 3)), np.array([[0.0, 1, 0]]), np.ones(1), np.full(1, 0.05),
                    leaf_branch=np.zeros(1, int), leaf_offset=np.zeros((1, 3)), leaf_rot=np.eye(3)[None],
                    leaf_length=np.full(1, 0.1), leaf_width=np.full(1, 0.05))
    assert LeafMotion(m, seed=1).noise.offset[0, 0] == LeafMotion(m, seed=1).noise.offset[0, 0]


@pytest.mark.parametrize("same, other", [(0.0, 360.0), (0.0, -1e-9), (90.0, -270.0), (180.0, -180.0),
                                         (270.0, -90.0), (45.0, 405.0)])
def test_a_direction_a_turn_apart_is_the_same_wind(same, other):
    """360 degrees is 0: a component of the direction within rounding of 0
    (sin(2 pi) = -2.4e-16) does not turn a texture's scroll around (it did:
    at 360 degrees the crosswind differed by 0.6 m/s from the wind at 0)."""
    pts = np.array([[0.0, 2.0, 0.0], [3.0, 5.0, -4.0], [-7.0, 1.0, 2.0]])
    for t in (0.0, 1.0, 7.3):
        a = WindField(WindParams(direction_deg=same)).sample(pts, t)
        b = WindField(WindParams(direction_deg=other)).sample(pts, t)
        np.testing.assert_allclose(b, a, atol=1e-9)
