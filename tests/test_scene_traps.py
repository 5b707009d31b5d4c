"""Python traps of the Scene: assigning its wind works, bake and show advance
the scene they are given (and say so), the notebook's export line counts
what the default rig holds."""

import json
from pathlib import Path

import numpy as np
import pytest

import treesway
from treesway.scene import Scene
from treesway.wind import WindParams

NOTEBOOK = Path(__file__).resolve().parent.parent / "examples" / "notebook.ipynb"


@pytest.mark.parametrize("method", ["aero", "spring"])
def test_assigning_the_wind_changes_what_the_simulator_steps_in(method):
    scene = Scene.from_preset("small", method=method, wind=WindParams(speed=3.0), seed=2)
    for _ in range(15):
        scene.advance(1 / 30)
    kept = scene.copy()  # stays in the old wind
    ref = scene.copy(wind=WindParams(speed=12.0))  # the same state in the new wind, built anew
    t, tips = scene.time, scene.state.tip.copy()
    scene.wind = WindParams(12)
    assert scene.wind.params.speed == 12.0 and scene.sim.wind is scene.wind
    assert scene.time == t and np.array_equal(scene.state.tip, tips)  # the state is kept
    for _ in range(30):
        for s in (scene, kept, ref):
            s.advance(1 / 30)
    assert np.array_equal(scene.state.tip, ref.state.tip)  # the very motion of a scene built in that wind
    assert not np.allclose(scene.state.tip, kept.state.tip, atol=1e-4)  # and not the old wind's


def test_the_wind_takes_a_name_or_another_scenes_field_and_refuses_anything_else():
    scene = Scene.from_preset("small")
    scene.wind = "storm"
    assert scene.wind.params.speed > 20 and scene.sim.wind is scene.wind
    other = Scene.from_preset("small", wind=WindParams(speed=7.0), seed=5)
    scene.wind = other.wind
    assert scene.wind is other.wind and scene.sim.wind is other.wind
    for bad, frag in ((12, "got 12 (int)"), (None, "got None"), ("no such wind", "no such wind")):
        with pytest.raises((TypeError, treesway.ParameterError)) as e:
            scene.wind = bad
        assert str(e.value).startswith("wind: ") and frag in str(e.value) and "\n" not in str(e.value)
    assert scene.wind is other.wind  # a refused value changes nothing



@pytest.mark.parametrize("seed", [0, 3])
def test_a_scenes_wind_params_given_back_are_the_same_wind(seed):
    """``scene.wind.params`` hold the seed given, the scene's kept apart
    (``seed_offset``): given back, the wind is the same (it was the seed
    offset twice, 0.19 m of tip apart within a second), and ``replace`` of
    its speed keeps the turbulence."""
    from dataclasses import replace

    from treesway.wind import WindField

    a, b = (Scene.from_preset("small", wind="fresh-breeze", seed=seed) for _ in range(2))
    for _ in range(30):
        a.advance(1 / 30)
        b.advance(1 / 30)
    c = a.copy(wind=a.wind.params)  # a simulator built anew in the same wind (as the assignment builds one)
    d = a.copy()  # a plain copy takes over the wind held at the tips: it steps as the scene itself
    b.wind = b.wind.params
    assert b.wind.params == a.wind.params and b.wind.texture_seed == a.wind.texture_seed == a.wind.params.seed + seed
    assert np.array_equal(b.wind.textures, a.wind.textures)
    for _ in range(30):
        for s in (a, b, c, d):
            s.advance(1 / 30)
    assert np.array_equal(b.state.tip, c.state.tip)
    assert np.array_equal(d.state.tip, a.state.tip)
    # (a new simulator samples the wind at the frame's start again instead of taking the last frame's end sample)
    np.testing.assert_allclose(b.state.tip, a.state.tip, atol=1e-3)
    assert a.copy().wind.texture_seed == a.copy(wind=a.wind.params).wind.texture_seed == a.wind.texture_seed
    other = Scene.from_preset("small", wind="fresh-breeze", seed=seed + 4)
    b.wind = other.wind  # another scene's field, as it blows there: a copy keeps it
    assert b.copy().wind.texture_seed == other.wind.texture_seed != a.wind.texture_seed
    faster = replace(a.wind.params, speed=2 * a.wind.params.speed)
    a.wind = faster
    same = WindField(replace(faster, seed=faster.seed + seed))  # the textures of the seed, offset once
    assert np.array_equal(a.wind.textures / faster.turbulence, same.textures / faster.turbulence)

def test_bake_advances_the_scene_and_a_second_bake_continues():
    scene = Scene.from_preset("small")
    first = scene.bake(seconds=0.5, fps=20, warmup_s=0.25)
    assert scene.time == pytest.approx(0.75)
    second = scene.bake(seconds=0.5, fps=20)
    assert scene.time == pytest.approx(1.25)
    assert np.array_equal(second.tips[0], first.tips[-1])  # it starts where the first ended
    untouched = scene.copy()
    untouched.bake(seconds=0.5, fps=20)
    assert scene.time == pytest.approx(1.25)  # a copy's bake leaves the scene as it is
    assert "advanced" in Scene.bake.__doc__ and "scene.copy().bake" in Scene.bake.__doc__


def test_show_advances_the_scene_and_compare_does_not(ctx):
    pytest.importorskip("av")
    scene = Scene.from_preset("small")
    video = treesway.show(scene, seconds=0.5, fps=10, size=(32, 32), warmup_s=0.2)
    assert video.n_frames == 5 and scene.time == pytest.approx(0.2 + 4 / 10)
    treesway.compare(scene, "aero,spring", seconds=0.5, fps=10, size=(64, 32))
    assert scene.time == pytest.approx(0.6)
    assert "scene.copy()" in treesway.show.__doc__


def test_docs_say_bake_and_show_advance_the_scene_and_how_to_set_the_wind():
    text = (Path(__file__).resolve().parent.parent / "docs" / "python.md").read_text()
    assert "`bake` **advances the scene**" in text and "scene.copy().bake(...)" in text
    assert "scene.wind = treesway.WindParams(speed=12)" in text


def test_the_notebooks_export_line_counts_joints_not_branch_nodes(tmp_path, monkeypatch, capsys):
    pytest.importorskip("pygltflib")
    from treesway.export import save

    cells = [c for c in json.loads(NOTEBOOK.read_text())["cells"]
             if c["cell_type"] == "code" and "export" in c["metadata"].get("tags", [])]
    assert len(cells) == 1
    source = "".join(cells[0]["source"]).replace("seconds=2, fps=12", "seconds=0.5, fps=12")
    monkeypatch.chdir(tmp_path)
    exec(compile(source, "notebook export cell", "exec"), {"save": save, "scene": Scene.from_preset("small")})
    line = capsys.readouterr().out.strip()
    assert "branch nodes" not in line, line
    joints = int(line.split(" joints for ")[0].rsplit(" ", 1)[1])
    assert 0 < joints <= 31 and "31 branches" in line, line
    assert (tmp_path / "paper.glb").read_bytes()[:4] == b"glTF"


@pytest.mark.parametrize("name, key", [("paper", "model"), ("full", "model"), ("aero", "method"),
                                       ("spring", "method")])
def test_a_dynamics_name_in_place_of_the_params_says_which_parameter_takes_it(name, key):
    from treesway import DynamicsParams

    with pytest.raises(TypeError) as e:
        Scene("small", dynamics=name)
    hint = f"DynamicsParams({key}={name!r})"
    assert hint in str(e.value) and "\n" not in str(e.value)
    DynamicsParams(**{key: name}).validated()  # and the hint is itself valid


def test_a_simulator_of_wrong_inputs_says_which_in_one_line():
    from treesway import DynamicsParams, Simulator, WindField, preset

    tree = preset("small")
    for args, frag in (((tree, None), "wind: expected a WindField, got None"),
                       ((tree, WindParams()), "got WindParams (WindField(params) builds"),
                       (("small", WindField()), "model: expected a TreeModel, got str (a preset's name"),
                       ((tree, WindField(), "paper"), "DynamicsParams(model='paper')"),
                       ((tree, WindField(), DynamicsParams), "params: expected a DynamicsParams or None")):
        with pytest.raises(TypeError) as e:
            Simulator(*args)
        assert str(e.value).startswith("Simulator: ") and frag in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(TypeError) as e:
        WindField("storm")
    assert "named_wind" in str(e.value)
    Simulator(tree, WindField(), DynamicsParams(model="paper")).step(1 / 30)  # and the right ones run


def test_wind_and_dynamics_arguments_of_the_wrong_shape_are_one_line():
    """A (2, 2) array of points (a reshape error), NaN points or a time of
    '1' (NaN or a number out of a string), a component scale of one number
    (``len()`` of a float) and coefficients None (an attribute error)."""
    from treesway import DynamicsParams, ParameterError
    from treesway.wind import WindField

    w = WindField()
    for call, frag in ((lambda: w.sample([[0.0, 2.0], [1.0, 1.0]], 1.0), "points: got shape (2, 2)"),
                       (lambda: w.sample([[np.nan, 0.0, 0.0]], 1.0), "points: got a value that is not finite"),
                       (lambda: w.sample([0.0, 1.0, 2.0], "1"), "t: got '1'"),
                       (lambda: w.sample([0.0, 1.0, 2.0], float("inf")), "t: got inf"),
                       (lambda: WindParams(component_scale=1.0).validated(), "component_scale: got 1.0"),
                       (lambda: DynamicsParams(coefficients=None).validated(), "coefficients: got None")):
        with pytest.raises(ParameterError) as e:
            call()
        assert frag in str(e.value) and "\n" not in str(e.value)
    assert w.sample([0.0, 1.0, 2.0], 1.0).shape == (1, 3) and w.sample(np.zeros((4, 3)), 0.5).shape == (4, 3)
