"""The atmospheric wind model: Mann box turbulence, coherence, no loop, the
height profile, travelling gusts, bad input, determinism."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from treesway.validate import ParameterError
from treesway.wind import (
    CANOPY_ATTENUATION,
    WindField,
    WindParams,
    named_wind,
    named_wind_intensity,
    sample_wind_reference,
)

H = 10.0  # canopy height of the tests, m


def _field(name: str = "moderate breeze", **kw) -> WindField:
    return WindField(replace(named_wind(name), canopy_height_m=H, **kw))


@pytest.fixture(scope="module")
def breeze() -> WindField:
    return _field("moderate breeze")


@pytest.fixture(scope="module")
def storm() -> WindField:
    return _field("storm")


def _series(field: WindField, pts, duration: float, dt: float) -> np.ndarray:
    return np.array([field.sample(pts, t) for t in np.arange(0.0, duration, dt)])


def _corr(a: np.ndarray, b: np.ndarray) -> float:
    a = a - a.mean()
    b = b - b.mean()
    return float((a * b).mean() / (a.std() * b.std()))


# ---- models and defaults ------------------------------------------------------


def test_the_library_default_stays_the_paper_and_named_winds_are_atmospheric():
    assert WindParams().model == "paper"
    assert WindField().model == 0
    assert named_wind("gentle breeze").model == "atmospheric"
    assert named_wind("gentle breeze", model="paper").model == "paper"


def test_the_paper_model_samples_as_before():
    f = WindField(WindParams(model="paper", gust=0.3, seed=2))
    pts = np.random.default_rng(0).uniform(-50, 50, (200, 3))
    for t in (0.0, 3.3, 77.0):
        assert np.allclose(f.sample(pts, t), sample_wind_reference(f, pts, t), atol=1e-9)


def test_a_scene_file_wind_is_atmospheric_unless_it_says(tmp_path):
    from treesway.scene.file import load_scene

    p = tmp_path / "s.toml"
    p.write_text('[wind]\nspeed = 5.0\n[[tree]]\npreset = "paper"\n')
    assert load_scene(p).wind_params().model == "atmospheric"
    p.write_text('[wind]\nspeed = 5.0\nmodel = "paper"\n[[tree]]\npreset = "paper"\n')
    assert load_scene(p).wind_params().model == "paper"


@pytest.mark.parametrize("wind, words", [
    ('name = "fresh breeze"\nbeta = 3.0', ("[wind] beta", "Mann", "paper")),
    ('name = "fresh breeze"\nturbulence = 2.0\nintensity = 0.1', ("[wind] turbulence and intensity", "one of")),
    ('speed = 5.0\nmodel = "paper"\ncanopy_height_m = 12', ("[wind] canopy_height_m", "no height profile")),
])
def test_a_scene_file_key_its_wind_model_has_not_is_refused_in_one_line(tmp_path, wind, words):
    """Keys the wind model would ignore (a beta in the atmospheric wind, a
    canopy height in the paper's) are refused, naming the file and the key."""
    from treesway.scene.file import load_scene

    p = tmp_path / "s.toml"
    p.write_text(f'[wind]\n{wind}\n[[tree]]\npreset = "paper"\n')
    with pytest.raises(ParameterError) as e:
        load_scene(p).wind_params()
    msg = str(e.value)
    assert "\n" not in msg and str(p) in msg and all(w in msg for w in words), msg


def test_the_command_line_turbulence_is_the_atmospheric_winds_intensity_and_the_paper_keys_are_refused(capsys):
    """--turbulence in the atmospheric wind sets its intensity (T / (3.7 U),
    the convention of WindParams.realistic): it changes the sway and the
    JSON says so; --beta there, and --canopy-height in the paper wind, are
    refused in one line, which they silently did nothing before."""
    import json

    from treesway.cli import main

    def run(*extra):
        rc = main(["simulate", "--preset", "small", "--seconds", "2", "--warmup", "0.5", "--json", *extra])
        out, err = capsys.readouterr()
        return rc, (json.loads(out) if rc == 0 else None), err

    rc, named, _ = run("--wind", "fresh-breeze")
    rc2, calmer, _ = run("--wind", "fresh-breeze", "--turbulence", "1.0")
    assert rc == rc2 == 0
    assert calmer["wind"]["intensity"] == pytest.approx(1.0 / (3.7 * 9.35))
    assert named["wind"]["intensity"] == pytest.approx(0.16 * (0.75 + 5.6 / 9.35))
    assert calmer["rms_total_m"] < 0.9 * named["rms_total_m"]
    for extra, words in ((("--wind", "fresh-breeze", "--beta", "3"), ("--beta", "Mann", "--wind-model paper")),
                         (("--canopy-height", "5"), ("--canopy-height", "no height profile")),
                         (("--wind", "calm", "--wind-speed", "0", "--turbulence", "1"), ("--turbulence", "0 m/s"))):
        rc, _, err = run(*extra)
        lines = [x for x in err.splitlines() if x.strip()]
        assert rc == 2 and len(lines) == 1 and all(w in lines[0] for w in words), err


# ---- bad input --------------------------------------------------------------------


@pytest.mark.parametrize("kw, words", [
    (dict(model="breezy"), ("model", "'breezy'", "paper, atmospheric")),
    (dict(canopy_height_m=0.1), ("canopy_height_m", "m", "0.5")),
    (dict(reference_height_m=-1.0), ("reference_height_m", "m")),
    (dict(intensity=3.0), ("intensity",)),
    (dict(length_scale_m=0.0), ("length_scale_m", "m")),
    (dict(shear_gamma=11.0), ("shear_gamma",)),
    (dict(box_cells=(1000, 64, 32)), ("box_cells", "1000", "power of two")),
    (dict(box_cells=(64, 64)), ("box_cells", "three")),
    (dict(box_resolved_hz=0.0), ("box_resolved_hz", "Hz")),
    (dict(box_cell_m=1000.0), ("box_cell_m", "m")),
    (dict(evolve_s=0.1), ("evolve_s", "s")),
])
def test_bad_input_is_one_line_naming_the_parameter(kw, words):
    with pytest.raises(ParameterError) as e:
        WindParams(**{"model": "atmospheric", **kw}).validated()
    msg = str(e.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)


def test_a_box_too_large_is_refused_before_any_work():
    import time

    t = time.perf_counter()
    with pytest.raises(ParameterError, match=r"box_cells: \(4096, 4096, 512\) would take about 320.0 GiB"):
        WindField(WindParams(model="atmospheric", box_cells=(4096, 4096, 512)))
    assert time.perf_counter() - t < 1.0


# ---- turbulence ---------------------------------------------------------------------


def test_the_intensity_is_the_named_winds(breeze):
    u = _series(breeze, np.array([[x, H, z] for x in (0.0, 300.0) for z in (0.0, 30.0, 60.0)]), 1800.0, 0.25)
    sigma = named_wind_intensity(6.7) * 6.7
    assert abs(u[:, :, 0].std() / sigma - 1.0) < 0.2
    assert abs(u[:, :, 2].std() / (0.8 * sigma) - 1.0) < 0.25
    assert abs(u[:, :, 1].std() / (0.5 * sigma) - 1.0) < 0.25


def test_every_component_depends_on_every_coordinate(breeze):
    p = np.array([[3.0, H, 4.0]])
    base = breeze.sample(p, 0.0)[0]
    for axis in range(3):
        q = p.copy()
        q[0, axis] += 4.0
        assert np.all(np.abs(breeze.sample(q, 0.0)[0] - base) > 1e-4), axis


def test_crosswind_coherence_decays_with_separation(breeze):
    z = np.array([0.0, 2.0, 40.0])
    u = _series(breeze, np.array([[0.0, H, zz] for zz in z]), 3600.0, 0.25)[:, :, 0]
    near, far = _corr(u[:, 0], u[:, 1]), _corr(u[:, 0], u[:, 2])
    assert near > 0.6
    assert abs(far) < 0.3


@pytest.mark.parametrize("which", ["breeze", "storm"])
def test_no_loop_within_ten_minutes(which, request):
    field = request.getfixturevalue(which)
    dt = 0.25
    u = _series(field, np.array([[0.0, H, 0.0], [0.0, H, 100.0]]), 3600.0, dt)
    for c in range(3):
        for k in range(2):
            a = u[:, k, c] - u[:, k, c].mean()
            for lag in (30, 32, 45, 60, 64, 90, 128, 192, 300, 450, 600):
                n = int(lag / dt)
                r = float((a[:-n] * a[n:]).mean() / a.var())
                assert abs(r) < 0.2, (which, c, k, lag, r)


def test_seeded_determinism():
    a = WindField(WindParams(model="atmospheric", canopy_height_m=H, box_cells=(256, 32, 16), seed=5))
    b = WindField(WindParams(model="atmospheric", canopy_height_m=H, box_cells=(256, 32, 16), seed=5))
    c = WindField(WindParams(model="atmospheric", canopy_height_m=H, box_cells=(256, 32, 16), seed=6))
    pts = np.random.default_rng(1).uniform(-100, 100, (50, 3))
    assert np.array_equal(a.box, b.box) and np.array_equal(a.sample(pts, 12.5), b.sample(pts, 12.5))
    assert not np.allclose(a.sample(pts, 12.5), c.sample(pts, 12.5))


def test_a_box_is_built_once_per_process(monkeypatch):
    import treesway.wind as tw

    monkeypatch.delenv(tw.BOX_CACHE_ENV, raising=False)
    tw.cached_mann_box.cache_clear()
    kw = dict(model="atmospheric", canopy_height_m=H, box_cells=(128, 16, 8), seed=3)
    a = WindField(WindParams(**kw))
    b = WindField(WindParams(**kw, intensity=0.1))
    assert tw.cached_mann_box.cache_info().hits == 1
    assert np.array_equal(a.offsets, b.offsets)
    assert np.allclose(b.box[0] * a.box[0].std(), a.box[0] * b.box[0].std(), atol=1e-5)


def test_the_disk_cache_writes_whole_files_and_reads_them_back(tmp_path, monkeypatch):
    import treesway.wind as tw

    monkeypatch.setenv(tw.BOX_CACHE_ENV, str(tmp_path))
    kw = dict(model="atmospheric", canopy_height_m=H, box_cells=(64, 16, 8), seed=4)
    tw.cached_mann_box.cache_clear()
    a = WindField(WindParams(**kw)).box.copy()
    files = sorted(p.name for p in tmp_path.iterdir())
    assert len(files) == 1 and files[0].startswith("mann-box-") and files[0].endswith(".npy")
    tw.cached_mann_box.cache_clear()
    assert np.array_equal(WindField(WindParams(**kw)).box, a)  # from the file
    (tmp_path / files[0]).write_bytes(b"not a box")  # a damaged file is built again
    tw.cached_mann_box.cache_clear()
    assert np.array_equal(WindField(WindParams(**kw)).box, a)
    assert sorted(p.name for p in tmp_path.iterdir()) == files  # no temporary file left
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.setenv(tw.BOX_CACHE_ENV, "1")
    assert tw.box_cache_dir() == tmp_path / "xdg" / "treesway"
    monkeypatch.setenv(tw.BOX_CACHE_ENV, "0")
    assert tw.box_cache_dir() is None
    tw.cached_mann_box.cache_clear()


# ---- profile and gusts ------------------------------------------------------------


def test_the_mean_profile_follows_the_formula():
    f = _field("fresh breeze", intensity=0.0)
    u = f.sample(np.array([[0.0, y, 0.0] for y in (0.5 * H, H, 2.0 * H)]), 1.0)[:, 0]
    uh = 9.35  # the named speed is the speed at the canopy top
    assert abs(u[0] / (uh * np.exp(CANOPY_ATTENUATION * (0.5 - 1.0))) - 1.0) < 0.1
    assert abs(u[1] / uh - 1.0) < 1e-9
    assert abs(u[2] / (uh * np.log((2 * H - 0.7 * H) / (0.1 * H)) / np.log(3.0)) - 1.0) < 1e-9
    # with the turbulence on, the time mean at h / 2 is the formula's within 10 %
    g = _field("fresh breeze")
    m = _series(g, np.array([[0.0, 0.5 * H, z] for z in (0.0, 50.0, 100.0)]), 1200.0, 0.5)[:, :, 0].mean()
    assert abs(m / (uh * np.exp(CANOPY_ATTENUATION * (0.5 - 1.0))) - 1.0) < 0.1


def test_a_reference_height_of_10_m_makes_the_speed_the_speed_at_10_m():
    f = WindField(WindParams(model="atmospheric", speed=8.0, canopy_height_m=4.0, reference_height_m=10.0,
                             intensity=0.0, box_cells=(64, 16, 16)))
    assert abs(f.sample(np.array([[0.0, 10.0, 0.0]]), 0.0)[0, 0] - 8.0) < 1e-9


def test_a_step_gust_arrives_downwind_at_the_convection_speed():
    t0 = 5.0
    f = _field("moderate breeze", intensity=0.0, step_gust_mps=3.0, step_gust_time_s=t0)
    ts = np.arange(0.0, 20.0, 0.01)
    u = _series(f, np.array([[0.0, H, 0.0], [40.0, H, 0.0]]), 20.0, 0.01)[:, :, 0]
    arrive = [ts[np.argmax(u[:, k] > u[0, k] + 1.5)] for k in range(2)]
    assert abs(arrive[0] - t0) < 0.02
    expect = 40.0 / f.convection_speed
    assert abs((arrive[1] - arrive[0]) / expect - 1.0) < 0.2


def test_the_gust_envelope_travels():
    f = _field("moderate breeze", intensity=0.0, gust=0.5)
    dt = 0.1
    u = _series(f, np.array([[0.0, H, 0.0], [40.0, H, 0.0], [0.0, H, 40.0]]), 600.0, dt)[:, :, 0]
    a, b = u[:, 0] - u[:, 0].mean(), u[:, 1] - u[:, 1].mean()
    lags = np.arange(0, 200)
    xc = [float((a[: len(a) - k] * b[k:]).mean()) for k in lags]
    lag = lags[int(np.argmax(xc))] * dt
    assert abs(lag / (40.0 / f.convection_speed) - 1.0) < 0.2
    assert np.allclose(u[:, 0], u[:, 2])  # across the wind the gust arrives at once


# ---- the dynamics ----------------------------------------------------------------


def test_a_tree_sways_in_the_atmospheric_wind():
    from treesway.scene import Scene

    wp = replace(named_wind("fresh breeze"), box_cells=(256, 32, 16))
    s = Scene.from_preset("paper", wind=wp)
    assert s.wind.model == 1 and s.wind.canopy_height > 1.0
    for _ in range(10):
        s.advance(1.0 / 30.0)
    st = s.sim.state
    assert np.isfinite(st.u).all() and np.abs(st.u).max() > 1e-4
    # the kernel's wind at the tips is the field's (within a frame's interpolation)
    w = s.wind.sample(st.tip, st.time)
    for c in range(3):
        assert np.corrcoef(st.wind_at[:, c], w[:, c])[0, 1] > 0.95, c
    assert abs(st.wind_at[:, 0].mean() / w[:, 0].mean() - 1.0) < 0.05
    # and it is not the paper's wind
    paper = Scene.from_preset("paper", wind=replace(wp, model="paper"))
    assert np.abs(paper.wind.sample(st.tip, st.time) - w).max() > 0.5


def test_the_lookup_reads_the_box_interleaved_and_box_is_a_view_of_it():
    """The kernels read ``box_lookup`` (n1, n2, n3, 3), a cell's components
    side by side (a third of the cache lines a lookup touched); ``box`` is
    the (3, n1, n2, n3) view of it, both read-only."""
    f = WindField(WindParams(model="atmospheric", canopy_height_m=8.0, box_cells=(64, 16, 8), seed=3))
    assert f.box_lookup.shape == (64, 16, 8, 3) and f.box_lookup.flags.c_contiguous
    assert f.box.shape == (3, 64, 16, 8) and np.shares_memory(f.box, f.box_lookup)
    np.testing.assert_array_equal(f.box[1, 5, 7, 2], f.box_lookup[5, 7, 2, 1])
    assert not f.box.flags.writeable and not f.box_lookup.flags.writeable
    assert f.box.std(axis=(1, 2, 3)).min() > 0  # a real box: the check can fail


@pytest.mark.parametrize("model", ["paper", "atmospheric"])
def test_a_pickled_or_copied_field_samples_the_same_bits_and_stays_frozen(model):
    import copy
    import pickle

    w = WindField(WindParams(model=model, canopy_height_m=H, box_cells=(256, 32, 16), gust=0.3, seed=3))
    pts = np.random.default_rng(2).uniform(-100, 100, (40, 3))
    for other in (pickle.loads(pickle.dumps(w)), copy.deepcopy(w)):
        assert np.array_equal(other.sample(pts, 7.25), w.sample(pts, 7.25))
        with pytest.raises(AttributeError, match="cannot be changed"):
            other.model = 0
        assert not other.textures.flags.writeable and not other.box_lookup.flags.writeable


def test_a_run_reports_the_turbulence_the_atmospheric_wind_blows_with(tmp_path, capsys):
    """The atmospheric wind reads its intensity, not the paper model's
    turbulence field: ``--json`` said 2.2 m/s (that field's default) for a
    run at intensity 0.35. It reports the turbulence that reads as the
    intensity used -- a run given that turbulence is the same run -- and no
    beta; an export's settings say the wind model, its gusts and contact."""
    import json

    from treesway.cli import main

    def run(*extra):
        assert main(["simulate", "--preset", "small", "--wind-model", "atmospheric", "--seconds", "2", "--warmup",
                     "0.5", "--json", *extra]) == 0
        return json.loads(capsys.readouterr().out)

    plain = run()
    w = plain["wind"]
    assert w["model"] == "atmospheric" and w["beta"] is None
    assert w["turbulence_m_s"] == pytest.approx(3.7 * w["intensity"] * w["speed_m_s"])
    given = run("--turbulence", repr(w["turbulence_m_s"]))
    assert given["wind"]["intensity"] == pytest.approx(w["intensity"])
    assert given["rms_total_m"] == pytest.approx(plain["rms_total_m"], rel=1e-9)
    paper = run("--wind-model", "paper", "--turbulence", "2.2")  # (the last --wind-model counts)
    assert (paper["wind"]["turbulence_m_s"], paper["wind"]["beta"], paper["wind"]["intensity"]) == (2.2, 3.0, None)
    out = tmp_path / "g.npz"
    assert main(["export", "--preset", "small", "--seconds", "0.5", "--fps", "10", "--wind", "gale", "--gust", "0.3",
                 "--collisions", "off", "--quiet", "-o", str(out)]) == 0
    s = json.loads(str(np.load(out)["settings_json"]))
    assert (s["wind_model"], s["gust"], s["collisions"], s["beta"]) == ("atmospheric", 0.3, False, None)
    assert s["turbulence_m_s"] == pytest.approx(3.7 * s["intensity"] * s["wind_speed_m_s"])


def test_a_scene_files_wind_keys_are_checked_against_the_wind_model_the_run_uses(tmp_path, capsys):
    """``--wind-model`` over a scene file's wind: the file's keys are checked
    against the model the run uses (a file's ``beta`` in its default
    atmospheric wind was refused even with the ``--wind-model paper`` the
    message recommends, and a paper file's ``beta`` under ``--wind-model
    atmospheric`` was dropped without a word)."""
    import json

    from treesway.cli import main

    atm = tmp_path / "atm.toml"
    atm.write_text('[[tree]]\npreset = "small"\n\n[wind]\nbeta = 2.0\n')
    paper = tmp_path / "paper.toml"
    paper.write_text('[[tree]]\npreset = "small"\n\n[wind]\nmodel = "paper"\nbeta = 2.0\n')

    def run(path, *extra):
        rc = main(["simulate", "--scene", str(path), "--seconds", "1", "--warmup", "0.25", "--json", *extra])
        cap = capsys.readouterr()
        return rc, cap.out, cap.err.strip()

    rc, _, err = run(atm)
    assert rc == 2 and "[wind] beta: the atmospheric wind has no spectral exponent" in err
    rc, out, _ = run(atm, "--wind-model", "paper")
    assert rc == 0 and (json.loads(out)["wind"]["model"], json.loads(out)["wind"]["beta"]) == ("paper", 2.0)
    rc, _, err = run(paper, "--wind-model", "atmospheric")
    assert rc == 2 and "[wind] beta: the atmospheric wind has no spectral exponent" in err and "\n" not in err
