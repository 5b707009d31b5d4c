"""Edge inputs that printed nonsense, were silently ignored or warned:
each now gives a right figure or one line naming what is wrong."""

from __future__ import annotations

import pytest

from tests.conftest import one_branch
from treesway.cli import main


def _err_line(capsys, argv, needle, rc=2):
    got = main(argv)
    err = capsys.readouterr().err.strip()
    assert got == rc, err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"treesway {argv[0]}: error: "), err
    assert needle in lines[0], lines[0]
    return lines[0]


def test_info_of_a_one_branch_tree_prints_no_nan(tmp_path, capsys):
    from treesway.trees.treefile import save_tree

    p = save_tree(one_branch(), tmp_path / "stick.json")
    assert main(["info", "--tree", str(p)]) == 0
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if ln.startswith("first frequency"))
    assert "nan" not in line.lower() and "none" in line, line
    assert main(["info", "--tree", str(p), "--sway-trunk"]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("first frequency"))
    assert "nan" not in line.lower() and "Hz trunk's root link on its own spring" in line, line


def test_a_leafless_tree_saved_as_json_loads_again(tmp_path):
    """JSON writes an empty (0, 3) array as []; the reader took it for a
    wrong shape, so save_tree wrote a file load_tree refused."""
    from treesway.trees.treefile import load_tree, save_tree

    m = load_tree(save_tree(one_branch(), tmp_path / "stick.json"))
    assert (m.n_branch, m.n_plane, m.n_leaf) == (1, 0, 0)


def test_a_scene_file_camera_preset_is_checked_when_read(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text("[[tree]]\npreset = 'small'\n[camera]\npreset = 'nonsense'\n")
    line = _err_line(capsys, ["info", "--scene", str(p)], "camera.preset: got 'nonsense', expected one of front")
    assert str(p) in line
    p.write_text("[[tree]]\npreset = 'small'\n[camera]\npreset = '30,10,18'\n")
    assert main(["info", "--scene", str(p)]) == 0


def test_a_tree_file_version_must_be_the_number(tmp_path, capsys):
    import json

    from treesway.trees.treefile import save_tree

    p = save_tree(one_branch(), tmp_path / "t.json")
    for bad, shown in ((True, "true"), ("1", "'1'")):
        d = json.loads(p.read_text())
        d["version"] = bad
        p.write_text(json.dumps(d))
        _err_line(capsys, ["info", "--tree", str(p)], f"version: got {shown}, expected 1")


@pytest.mark.parametrize("where", [["--tree", "{tree}"], ["--forest", "3"], ["--scene", "{scene}"]])
def test_planes_per_cluster_is_refused_where_it_cannot_apply(tmp_path, capsys, where):
    from treesway.trees.treefile import save_tree

    tree = save_tree(one_branch(), tmp_path / "t.json")
    scene = tmp_path / "s.toml"
    scene.write_text("[[tree]]\npreset = 'small'\n")
    where = [w.replace("{tree}", str(tree)).replace("{scene}", str(scene)) for w in where]
    _err_line(capsys, ["info", *where, "--planes-per-cluster", "4"], "--planes-per-cluster: applies to ")
    assert main(["info", "--preset", "small", "--planes-per-cluster", "4"]) == 0


def test_analyze_in_still_air_makes_its_plots_without_a_warning(tmp_path):
    """No wind, no turbulence: every spectrum is zero. The plots say so
    instead of asking matplotlib to log-scale zeros (a UserWarning on stderr)."""
    import warnings

    from treesway import WindParams, preset
    from treesway.analysis.common import AnalysisParams
    from treesway.analysis.report import write_outputs
    from treesway.analysis.run import run_analysis

    res = run_analysis(preset("small"), WindParams(speed=0.0, turbulence=0.0),
                       AnalysisParams(seconds=1.0, warmup=0.0, seeds=1, calm=True, gust_seconds=0.5))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        paths = write_outputs(res, tmp_path)
    assert (tmp_path / "spectra.png").exists() and paths


@pytest.mark.parametrize("params, needle", [
    ("n_terminal = 1", "n_terminal: got 1, expected at least 2"),
    ("n_terminal = 1, n_branch = 1", "n_terminal: got 1, expected at least 2"),
    ("height_m = 1e308", "height_m: got 1e+308"),
    ("height_m = 1e6", "height_m: got 1000000.0"),
    ("tip_diameter_m = 1e308", "tip_diameter_m: got 1e+308"),
    ("leaf_length_m = 1e308", "leaf_length_m: got 1e+308"),
    ("leaf_width_m = 1e200", "leaf_width_m: got 1e+200"),
    ("petiole_m = 1e308", "petiole_m: got 1e+308"),
])
def test_generator_params_in_a_scene_file_are_one_line_naming_file_and_key(tmp_path, capsys, params, needle):
    import warnings

    p = tmp_path / "s.toml"
    p.write_text(f"[[tree]]\npreset = 'small'\nparams = {{ {params} }}\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no numpy RuntimeWarning on the way
        line = _err_line(capsys, ["info", "--scene", str(p)], needle)
    assert f"scene file {p}: tree[0].params" in line, line


@pytest.mark.parametrize("params", ["height_m = 1000.0", "tip_diameter_m = 1.0", "leaf_length_m = 5.0, "
                                    "leaf_width_m = 5.0", "petiole_m = 5.0", "n_terminal = 2, n_branch = 3",
                                    "n_terminal = 1, architecture = 'excurrent'"])
def test_generator_params_at_their_bounds_grow_a_tree_quietly(tmp_path, capsys, params):
    import warnings

    p = tmp_path / "s.toml"
    p.write_text(f"[[tree]]\npreset = 'small'\nparams = {{ {params} }}\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert main(["info", "--scene", str(p)]) == 0, capsys.readouterr().err
