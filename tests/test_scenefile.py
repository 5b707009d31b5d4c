"""Scene files, --forest, --scene and named winds."""

import json
import textwrap
from pathlib import Path

import numpy as np
import pytest

from treesway import ParameterError
from treesway.cli import main
from treesway.scene.file import MAX_TREES, all_trees, build_forest, load_scene, parse_scene, poisson_disc, scatter
from treesway.wind import NAMED_WINDS, named_wind


def write(tmp_path, text, name="scene.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


MIXED = """
    seed = 2
    [wind]
    speed = 6.0
    direction_deg = 30
    turbulence = 2.0
    beta = 1.667
    model = "paper"
    [dynamics]
    method = "spring"
    [[tree]]
    preset = "sapling"
    tree_seed = 3
    position = [1.0, 0.0, 2.0]
    yaw_deg = 30
    scale = 1.2
    [forest]
    count = 12
    species = { small = 0.75, sapling = 0.25 }
    area = [40.0, 40.0]
    min_spacing = 5.0
    seed = 1
    [camera]
    preset = "overview"
"""


def test_scene_file_builds_every_tree(tmp_path):
    spec = load_scene(write(tmp_path, MIXED))
    assert spec.n_trees == 13 and spec.camera == "overview" and spec.seed == 2
    w = spec.wind_params()
    assert (w.speed, w.direction_deg, w.turbulence, w.beta) == (6.0, 30.0, 2.0, 1.667)
    m = build_forest(spec)
    assert m.n_tree == 13
    assert m.tree_name.count("small") == 9 and m.tree_name.count("sapling") == 4  # weights, exactly
    np.testing.assert_allclose(m.tree_position[0], [1.0, 0.0, 2.0])
    np.testing.assert_allclose(m.tree_yaw[0], np.radians(30))
    # the scaled single tree is grown 1.2x as tall as the plain preset
    from treesway import preset

    plain = preset("sapling", seed=3)
    t0 = m.tree_branches(0)
    h = m.branch_tip[t0, 1].max() - m.branch_base[t0, 1].min()
    assert h == pytest.approx(1.2 * plain.branch_tip[:, 1].max(), rel=1e-6)


def test_forest_scatter_is_deterministic_and_spaced():
    spec = parse_scene({"forest": {"count": 40, "species": {"small": 1.0, "sapling": 1.0}, "area": [60.0, 50.0],
                                   "min_spacing": 5.0, "seed": 7}})
    a, b = scatter(spec.forest), scatter(spec.forest)
    assert a == b
    other = scatter(parse_scene({"forest": {"count": 40, "species": {"small": 1.0}, "area": [60.0, 50.0],
                                            "min_spacing": 5.0, "seed": 8}}).forest)
    assert [t.position for t in other] != [t.position for t in a]
    xz = np.array([[t.position[0], t.position[2]] for t in a])
    d = np.linalg.norm(xz[:, None] - xz[None], axis=2) + np.eye(len(xz)) * 1e9
    assert d.min() >= 5.0
    assert (np.abs(xz[:, 0]) <= 30).all() and (np.abs(xz[:, 1]) <= 25).all()
    assert len({t.tree_seed for t in a}) == 40  # each its own individual


def test_tree_seed_gives_another_individual_deterministically(tmp_path):
    def tree(seed):
        return build_forest(parse_scene({"tree": [{"preset": "small", "tree_seed": seed}]}))

    a, b, c = tree(4), tree(4), tree(5)
    np.testing.assert_array_equal(a.branch_base, b.branch_base)
    assert not np.allclose(a.branch_base, c.branch_base)


def test_poisson_disc_says_when_trees_do_not_fit():
    with pytest.raises(ParameterError, match="only .* of 100 trees fit"):
        poisson_disc(100, (10.0, 10.0), 3.0, np.random.default_rng(0))


EXAMPLE_TREE = (Path(__file__).resolve().parents[1] / "examples" / "y-tree.json").as_posix()


def test_the_forest_keeps_its_spacing_from_the_trees_placed_by_hand(tmp_path):
    p = write(tmp_path, "[[tree]]\npreset = 'small'\n[[tree]]\npreset = 'small'\nposition = [2.5, 0, 1]\n"
                        "[forest]\ncount = 3\nspecies = { small = 1.0 }\nmin_spacing = 4.0\narea = [9.0, 9.0]\n")
    trees = all_trees(load_scene(p))
    xz = np.array([(t.position[0], t.position[2]) for t in trees])
    d = np.sqrt(((xz[:, None] - xz[None]) ** 2).sum(-1))
    np.fill_diagonal(d, np.inf)
    assert d[2:].min() >= 4.0  # the scattered trees from each other and from both trees placed by hand
    assert d[:2, :2].min() < 4.0  # (the hand-placed ones may stand closer: they are where they were put)


def test_a_trees_params_take_a_materials_table_as_tree_params_does(tmp_path):
    """A ``[tree.params.materials]`` table (refused as an unknown key before)
    grows the tree that a ``--tree-params`` file's ``[materials]`` grows."""
    from treesway.trees.presets import make_tree

    p = write(tmp_path, "[[tree]]\npreset = 'small'\n[tree.params]\nheight_m = 4.0\n"
                        "[tree.params.materials]\nelastic_modulus_pa = 3.0e9\n")
    m = build_forest(load_scene(p), progress=False)
    ref = make_tree("small", overrides={"height_m": 4.0, "materials": {"elastic_modulus_pa": 3.0e9}})
    plain = make_tree("small", overrides={"height_m": 4.0})
    np.testing.assert_array_equal(m.branch_stiffness, ref.branch_stiffness)
    assert not np.array_equal(m.branch_stiffness, plain.branch_stiffness)
    with pytest.raises(ParameterError, match=r"tree\[0\]\.params\.materials\.elastic_modulus: unknown key"):
        load_scene(write(tmp_path, "[[tree]]\npreset = 'small'\n[tree.params.materials]\nelastic_modulus = 1.0\n"))
    with pytest.raises(ParameterError, match=r"tree\[0\]\.params: .*elastic_modulus_pa"):
        load_scene(write(tmp_path, "[[tree]]\npreset = 'small'\n[tree.params.materials]\nelastic_modulus_pa = -1\n"))


@pytest.mark.parametrize("text, match", [
    ("[wind]\nspeeed = 3\n[[tree]]\npreset = 'small'\n",
     r"wind\.speeed: unknown key \(did you mean 'speed'\?\), expected one of name, speed"),
    ("[wind]\nspeed = 'fast'\n[[tree]]\npreset = 'small'\n", r"wind\.speed: expected a number, got 'fast'"),
    ("[wind]\nspeed = 300.0\n[[tree]]\npreset = 'small'\n", r"wind\.speed: got 300.0, expected a number <= 100"),
    ("[wind]\nname = 'hurricane'\n[[tree]]\npreset = 'small'\n", r"wind\.name: got 'hurricane', expected one of calm"),
    ("[[tree]]\npreset = 'oak-tree'\n", r"tree\[0\]\.preset: got 'oak-tree', expected one of paper"),
    ("[[tree]]\npreset = 'small'\nfile = 'x.json'\n", r"tree\[0\]: expected exactly one of preset"),
    ("[[tree]]\nfile = 'missing.json'\n", r"tree\[0\]\.file: tree file .*missing\.json.* does not exist"),
    ("[[tree]]\nfile = '.'\n", r"tree\[0\]\.file: '.*' is a folder, expected a tree file"),
    (f"[[tree]]\nfile = '{EXAMPLE_TREE[:-len('y-tree.json')]}forest.toml'\n",
     r"tree\[0\]\.file: got '.*forest\.toml', expected a tree file ending in \.json or \.npz"),
    (f"[[tree]]\nfile = '{EXAMPLE_TREE}'\ntree_seed = 3\n",
     r"tree\[0\]\.tree_seed: picks an individual of a preset; a tree file is one tree"),
    ("[[tree]]\npreset = 'small'\nposition = [0, 0]\n", r"tree\[0\]\.position: expected a list of 3 numbers"),
    ("[[tree]]\npreset = 'small'\nscale = 0\n", r"tree\[0\]\.scale: got 0, expected a number >= 0.1"),
    ("[[tree]]\npreset = 'small'\ntree_seed = 1.5\n", r"tree\[0\]\.tree_seed: expected an integer, got 1.5"),
    ("[[tree]]\npreset = 'small'\nparams = { height = 3 }\n", r"tree\[0\]\.params\.height: unknown key"),
    ("[[tree]]\npreset = 'small'\nparams = { height_m = -3.0 }\n", r"tree\[0\]\.params: height_m"),
    ("[[tree]]\npreset = 'small'\n[[tree]]\npreset = 'sapling'\n",
     r"tree\[1\]\.position: stands on the same spot as tree\[0\]"),
    ("[forest]\ncount = 5\nspecies = { small = -1.0, sapling = 2.0 }\n", r"forest\.species\.small: got -1"),
    ("[forest]\ncount = 5\nspecies = { small = 0.0 }\n", r"forest\.species: all weights are 0"),
    (f"[forest]\ncount = {MAX_TREES + 1}\nspecies = {{ small = 1.0 }}\n", rf"forest\.count: got {MAX_TREES + 1}"),
    ("[forest]\nspecies = { small = 1.0 }\n", r"forest\.count: missing"),
    ("[dynamics]\nmethod = 'verlet'\n[[tree]]\npreset = 'small'\n", r"dynamics\.method: got 'verlet'"),
    ("[dynamics]\nsway_trunk = 1\n[[tree]]\npreset = 'small'\n", r"dynamics\.sway_trunk: expected true or false"),
    ("seed = 0\n", r"tree: the scene has no trees"),
    ("[[tree]]\npreset = 'small'\n[lights]\nsun = 1\n", r"lights: unknown key, expected one of seed"),
    ("[[tree\npreset = 'small'\n", r"not valid TOML"),
    ("[forest]\ncount = 3\nspecies = 'conifr'\n", r"forest\.species: got 'conifr', expected a species \(one of"),
])
def test_bad_scene_files_get_one_line(tmp_path, capsys, text, match):
    p = write(tmp_path, text)
    with pytest.raises(ParameterError, match=match):
        load_scene(p)
    assert main(["info", "--scene", str(p)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("treesway info: error: scene file") and err.count("\n") == 1, err


def test_a_broken_tree_file_names_the_scene_file_and_its_tree(tmp_path, capsys):
    bad = json.loads(Path(EXAMPLE_TREE).read_text())
    bad["branches"]["parent"] = [-1, 2, 1, 1, 1, 2, 2]  # a cycle
    (tmp_path / "trees").mkdir()
    (tmp_path / "trees" / "cycle.json").write_text(json.dumps(bad))
    p = write(tmp_path, "[[tree]]\npreset = 'small'\n[[tree]]\nfile = 'trees/cycle.json'\nposition = [9, 0, 0]\n")
    assert main(["info", "--scene", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"treesway info: error: scene file {p}: tree[1].file: tree file ") and "cycle" in err, err
    assert "\n" not in err


def test_a_byte_order_mark_is_read_past(tmp_path):
    """Windows Notepad saves UTF-8 with a byte-order mark: it was 'not valid
    TOML' at line 1, column 1."""
    p = tmp_path / "bom.toml"
    p.write_bytes("\ufeff[[tree]]\npreset = 'small'\n".encode())
    assert load_scene(p).trees[0].preset == "small"


def test_missing_scene_file(tmp_path, capsys):
    assert main(["info", "--scene", str(tmp_path / "nope.toml")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_info_json_on_a_scene_counts_trees_and_species(tmp_path, capsys):
    p = write(tmp_path, MIXED)
    assert main(["info", "--scene", str(p), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["n_trees"] == 13 and info["species"] == {"sapling": 4, "small": 9}
    # the whole-tree modes are one tree's: the output says whose (they read as the stand's before)
    assert info["modes_tree"]["index"] == 0 and info["modes_tree"]["of"] == 13 and info["modes_tree"]["name"]
    assert main(["info", "--scene", str(p)]) == 0
    text = capsys.readouterr().out
    assert "whole-tree modes of the full model of tree 0 (" in text and "the first of the 13" in text
    assert "(the lowest over the trees)" in text and "(the tallest tree; the thickest trunk)" in text


def test_simulate_forest_json(capsys):
    assert main(["simulate", "--forest", "3", "--preset", "small", "--seconds", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["n_trees"] == 3 and out["finite"]


def test_flags_override_the_scene_file(tmp_path, capsys):
    """--wind-speed beats the file's [wind] speed; --method beats [dynamics]."""
    from argparse import Namespace

    from treesway.cli import options

    p = write(tmp_path, MIXED)
    args = Namespace(scene=p, forest=None, preset=None, tree=None, wind=None, wind_speed=9.0, wind_dir=None,
                     turbulence=None, beta=None, gust=None, gust_dir=None, method="aero", sway_trunk=False,
                     seed=None)
    w = options.wind_from_args(args)
    assert (w.speed, w.direction_deg, w.turbulence) == (9.0, 30.0, 2.0)
    assert options.dynamics_from_args(args).method == "aero"
    assert options.seed_from_args(args) == 2
    args.wind = "gale"  # a named wind replaces the file's wind; explicit flags still win
    w = options.wind_from_args(args)
    assert w.speed == 9.0 and w.turbulence == pytest.approx(named_wind("gale").turbulence)


def test_scene_and_preset_conflict(tmp_path, capsys):
    p = write(tmp_path, MIXED)
    assert main(["info", "--scene", str(p), "--preset", "small"]) == 2
    assert "cannot be combined" in capsys.readouterr().err


def test_named_winds_follow_beaufort():
    """Mean speeds inside each Beaufort band, calm to gale, rising; Kolmogorov's
    5/3; turbulence intensity from the IEC normal turbulence model."""
    bands = {"calm": (0, 0.5), "light breeze": (1.6, 3.3), "gentle breeze": (3.4, 5.4),
             "fresh breeze": (8.0, 10.7), "strong breeze": (10.8, 13.8), "gale": (17.2, 20.7)}
    speeds = []
    for name, (lo, hi) in bands.items():
        w = named_wind(name)
        assert lo <= w.speed <= hi and w.beta == pytest.approx(5 / 3)
        speeds.append(w.speed)
    assert speeds == sorted(speeds)
    fresh = named_wind("fresh-breeze")
    sigma_u = fresh.turbulence / 3.7
    assert sigma_u / fresh.speed == pytest.approx(0.16 * (0.75 + 5.6 / fresh.speed))
    assert set(bands) <= set(NAMED_WINDS)
    with pytest.raises(ParameterError, match="expected one of calm"):
        named_wind("breezy")


def test_wind_flag_on_simulate(capsys):
    assert main(["simulate", "--preset", "small", "--seconds", "1", "--wind", "fresh breeze"]) == 0
    assert "fresh breeze: 9.35 m/s" in capsys.readouterr().out


@pytest.mark.parametrize("name", ["conifer.toml", "forest.toml"])
def test_example_scenes_parse(name):
    from pathlib import Path

    spec = load_scene(Path(__file__).parent.parent / "examples" / name)
    assert spec.n_trees == (50 if name == "forest.toml" else 1)
    if name == "forest.toml":
        kinds = [t.preset for t in scatter(spec.forest)]
        assert kinds.count("conifer") == 29 and kinds.count("broadleaf") == 19


def test_a_tree_file_given_as_a_scene_points_to_tree(capsys):
    """``--scene examples/y-tree.json`` said only that it is not valid TOML."""
    from pathlib import Path

    y = Path(__file__).resolve().parent.parent / "examples" / "y-tree.json"
    assert main(["info", "--scene", str(y)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--tree" in err and "tree file" in err, err


def test_a_scene_files_dynamics_error_names_the_files_keys_not_flags(tmp_path, capsys):
    """``[dynamics] method = "spring"`` with ``model = "full"`` named
    ``--model`` and ``--method``, flags never given; each value is named
    where it came from (the file's key, or the flag)."""
    from treesway.cli import main

    f = tmp_path / "s.toml"
    f.write_text('[[tree]]\npreset = "small"\n\n[dynamics]\nmethod = "spring"\nmodel = "full"\n')
    key = f"scene file {f}: [dynamics] model: full"
    for extra, start, got in (([], key, "got [dynamics] method = 'spring'"),
                              (["--model", "full"], "--model: full", "got [dynamics] method = 'spring'"),
                              (["--method", "spring"], key, "got --method spring")):
        assert main(["simulate", "--scene", str(f), "--seconds", "1", *extra]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith(f"treesway simulate: error: {start} is a model of the aero method, {got} "), err
        assert "\n" not in err


def test_info_refuses_a_scene_files_wind_and_dynamics_as_simulate_does(tmp_path, capsys):
    """``info --scene`` exited 0 on wind and dynamics settings that every
    other command refuses (scene-format.md: every command exits 2); it says
    so before growing a tree."""
    from treesway.cli import main

    for body, frag in (('[wind]\nbeta = 2.0\n', "[wind] beta: the atmospheric wind has no spectral exponent"),
                       ('[dynamics]\nmethod = "spring"\nmodel = "full"\n', "[dynamics] model: full is a model")):
        f = tmp_path / "s.toml"
        f.write_text('[[tree]]\npreset = "small"\n\n' + body)
        for command in (["info"], ["simulate", "--seconds", "1"]):
            assert main([*command, "--scene", str(f)]) == 2
            err = capsys.readouterr().err.strip()
            assert err.startswith(f"treesway {command[0]}: error: scene file {f}: ") and frag in err, err
            assert "\n" not in err


def test_a_one_tree_scene_keeps_the_files_name(tmp_path):
    """A scene file of one tree at the origin is that tree's model as grown;
    its ``name`` was dropped (info, a render's summary and an export's
    scene.json said the preset's); without a name the tree keeps its own."""
    from treesway.scene.file import build_forest, load_scene

    named = tmp_path / "a.toml"
    named.write_text('name = "one birch"\n[[tree]]\npreset = "birch"\n')
    plain = tmp_path / "b.toml"
    plain.write_text('[[tree]]\npreset = "birch"\n')
    m = build_forest(load_scene(named))
    assert m.name == "one birch" and m.tree_name == ("birch",)
    assert build_forest(load_scene(plain)).name == "birch"
    # the export of a folder sums the scene up tree by tree, never building it: the same name
    from treesway.cli import main

    small = tmp_path / "c.toml"
    small.write_text('name = "one sapling"\n[[tree]]\npreset = "small"\n')
    assert main(["export", "--scene", str(small), "--seconds", "0.2", "-o", str(tmp_path / "out") + "/"]) == 0
    assert json.loads((tmp_path / "out" / "scene.json").read_text())["name"] == "one sapling"


def test_info_says_how_to_part_overlapping_trees_in_the_scenes_own_terms(tmp_path, capsys):
    """Two hand-placed trees 0.8 m apart overlap at rest; info pointed to a
    forest.min_spacing the scene does not have. It says what the scene can
    change: its trees' places, or its [forest]'s spacing."""
    from treesway.cli import main

    hand = tmp_path / "two.toml"
    hand.write_text('[[tree]]\npreset = "sapling"\n[[tree]]\npreset = "sapling"\nposition = [0.3, 0.0, 0.0]\n'
                    'tree_seed = 3\n')
    assert main(["info", "--scene", str(hand)]) == 0
    out = capsys.readouterr().out
    assert "between neighbouring trees whose crowns interlock (trees placed farther apart keep them apart)" in out
    assert "min_spacing" not in out


def test_a_tree_off_the_ground_gets_a_note_and_is_kept(tmp_path, capsys):
    """position is [x, y, z] with Y up, where [forest] centre is (x, z): a
    tree at [5, 10, 0] (meant as x, z) stood 10 m up in the air without a
    word. A note says so (render and view draw the ground at y = 0); the
    tree is kept there (an engine's terrain is its own)."""
    from treesway.cli import main

    fly = tmp_path / "fly.toml"
    fly.write_text('[[tree]]\npreset = "small"\nposition = [5.0, 10.0, 0.0]\n'
                   '[[tree]]\npreset = "small"\nposition = [0.0, 0.2, 4.0]\n')
    assert main(["info", "--scene", str(fly), "--json"]) == 0
    cap = capsys.readouterr()
    assert cap.err.count("note:") == 1
    assert "tree[0] stands 10 m above the ground (position y = 10: position is [x, y, z], Y up" in cap.err
    assert json.loads(cap.out)["n_trees"] == 2


def test_a_tree_far_from_the_stand_gets_a_note(tmp_path, capsys):
    """A tree at [400, 0, 1600] (meant as 16 m?) beside a forest of 20 x 20 m
    shrank the overview to a dot without a word; trees within the stand say
    nothing."""
    from treesway.cli import main

    stray = tmp_path / "stray.toml"
    stray.write_text('[[tree]]\npreset = "small"\nposition = [400.0, 0.0, 1600.0]\n\n'
                     '[forest]\ncount = 3\nspecies = "small"\narea = [20.0, 20.0]\n')
    assert main(["info", "--scene", str(stray)]) == 0
    err = capsys.readouterr().err
    assert "note: scene file" in err and "tree[0] stands 1637 m from the nearest other tree" in err, err
    near = tmp_path / "near.toml"
    near.write_text('[[tree]]\npreset = "small"\nposition = [14.0, 0.0, 0.0]\n\n'
                    '[forest]\ncount = 3\nspecies = "small"\narea = [20.0, 20.0]\n')
    assert main(["info", "--scene", str(near)]) == 0
    assert "note" not in capsys.readouterr().err
