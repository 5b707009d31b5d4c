"""Species presets: each generates a valid tree of its kind whose natural
frequencies fall in the bands of treesway.trees.species (the numbers docs/species.md
shows); tree seeds, overrides and scale."""

import re
from pathlib import Path

import numpy as np
import pytest

from treesway import PRESETS, ParameterError
from treesway.cli import main
from treesway.model import stem_links
from treesway.trees import info, species
from treesway.trees.info import frequencies, in_band
from treesway.trees.presets import PRESET_PARAMS, make_tree
from treesway.trees.species import SPECIES

NAMES = list(SPECIES)
DOCS = Path(__file__).resolve().parents[2] / "docs" / "species.md"


@pytest.fixture(scope="module")
def trees():
    return {name: make_tree(name) for name in NAMES}


def test_the_species_are_presets():
    assert {"conifer", "broadleaf", "birch", "sapling"} <= set(NAMES) and len(NAMES) >= 5
    for name in NAMES:
        assert name in PRESETS and f"{name}-leafless" in PRESETS
        assert PRESET_PARAMS[name].architecture in ("decurrent", "excurrent")
        sp = SPECIES[name]
        keys = set(sp.params) | set(sp.params.get("materials", {}))
        assert set(sp.sources) <= keys, set(sp.sources) - keys  # no source for a value it does not set
        # the values the issue asks sources for, wherever the species sets them
        for key in ("elastic_modulus_pa", "wood_density_kg_m3", "leaf_length_m", "whorl_spacing_m",
                    "branches_per_whorl", "whorl_angle_base_deg", "diameter_exponent", "height_m"):
            assert key not in keys or key in sp.sources, (name, key)


@pytest.mark.parametrize("name", NAMES)
def test_species_tree_is_valid(trees, name):
    """Topology (parents first, breadth-first), Eq. 1 with the species' own
    exponent at every branch with children, counts, height, leaves on
    terminal branches only."""
    m = trees[name]
    p = PRESET_PARAMS[name]
    par = m.branch_parent
    assert par[0] == -1 and (par[1:] < np.arange(1, m.n_branch)).all() and (par[1:] >= 0).all()
    assert (np.diff(m.branch_depth) >= 0).all()
    d = 2 * m.branch_radius
    a = p.diameter_exponent
    sums = np.zeros(m.n_branch)
    np.add.at(sums, par[1:], d[1:] ** a)
    has = m.branch_n_children > 0
    np.testing.assert_allclose(d[has] ** a, sums[has], rtol=1e-10)
    c = np.flatnonzero(par >= 0)
    np.testing.assert_allclose(m.branch_base[c], m.branch_tip[par[c]], atol=1e-9)
    assert m.terminal.size == p.n_terminal
    extra = p.trunk_segments - 1  # the split trunk's links above the first
    assert m.n_branch - extra == max(p.n_branch, m.n_branch - extra)
    assert p.architecture == "excurrent" or m.n_branch - extra == p.n_branch
    assert m.n_leaf == p.n_terminal * p.leaves_per_terminal
    assert set(np.unique(m.leaf_branch)) == set(m.terminal.tolist())
    assert m.branch_tip[:, 1].max() == pytest.approx(p.height_m, rel=1e-9)
    assert np.isfinite(m.branch_eff_mass).all() and (m.branch_stiffness > 0).all()
    assert m.tree_name == (name,)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_frequencies_fall_in_the_published_bands(name, seed):
    """The whole tree's first mode (trunk free, ``info``'s ``modes``) and the
    main limbs' (the first mode with the trunk held) ring inside the
    species' bands, for several individuals; the tree is the size the band
    is stated for."""
    sp = SPECIES[name]
    f = frequencies(make_tree(name, seed=seed))
    assert in_band(f["sway_hz"], sp.sway_band_hz), (name, seed, f["sway_hz"], sp.sway_band_hz)
    assert in_band(f["limb_hz"], sp.limb_band_hz), (name, seed, f["limb_hz"], sp.limb_band_hz)
    assert f["height_m"] == pytest.approx(sp.size[0], rel=0.02)
    assert f["dbh_m"] == pytest.approx(sp.size[1], rel=0.05)


def test_conifer_band_is_the_milne_line():
    sp = SPECIES["conifer"]
    h, dbh = sp.size
    f = species.MILNE_SLOPE * dbh / h**2
    assert sp.sway_band_hz[0] < f < sp.sway_band_hz[1]
    assert species.MILNE_SLOPE * 0.145 / 14.2**2 == pytest.approx(0.35)


def test_conifer_is_excurrent_with_regular_whorls(trees):
    """One stem to the top (each segment's thickest child continues it,
    pointing up); whorls of several branches at nearly regular spacing; the
    crown narrows to the top; its leaves are needle shoots."""
    m = trees["conifer"]
    p = PRESET_PARAMS["conifer"]
    stem = [int(np.flatnonzero(stem_links(m))[-1])]  # from the top link of the bole (split into links)
    while m.branch_n_children[stem[-1]]:
        kids = np.flatnonzero(m.branch_parent == stem[-1])
        stem.append(int(kids[np.argmax(m.branch_frame[kids, 1, 1])]))
    assert m.branch_tip[stem[-1], 1] == pytest.approx(p.height_m, rel=0.01)
    assert (m.branch_frame[stem, 1, 1] > 0.99).all()
    whorl_sizes = [int(m.branch_n_children[s]) - 1 for s in stem[:-1]]
    assert min(whorl_sizes) >= p.branches_per_whorl - 1 and np.mean(whorl_sizes) >= 4
    gaps = m.branch_length[stem[1:-1]]
    assert np.median(gaps) == pytest.approx(p.whorl_spacing_m, rel=0.15) and gaps.max() < 1.3 * p.whorl_spacing_m
    # reach of the primaries shrinks toward the top (a cone)
    low = np.flatnonzero(m.branch_parent == stem[0])
    high = np.flatnonzero(m.branch_parent == stem[-3])
    reach = lambda b: np.hypot(*(m.branch_tip[b][:, [0, 2]] - m.branch_base[b][:, [0, 2]]).T).mean()  # noqa: E731
    assert m.branch_length[low].sum() > 2 * m.branch_length[high].sum() or reach(low) > reach(high)
    assert species.species_look("conifer").leaf_shape == "needle"


def test_birch_twigs_hang(trees):
    """Pendulous: most of the birch's terminal twigs point down; the
    broadleaf's do not."""
    down = {n: float((trees[n].branch_frame[trees[n].terminal, 1, 1] < 0).mean()) for n in ("birch", "broadleaf")}
    assert down["birch"] > 0.8 and down["broadleaf"] < 0.5


def test_broadleaf_trunk_is_as_thick_as_a_real_tree(trees):
    """17 m with a 41 cm trunk (Wytham sycamores and ash of 16-25 m: DBH 20-37 cm; open-grown trees
    thicker), its crown 20-30 DBH across (Hemery, Savill & Pryor 2005)."""
    from treesway.analysis.field import crown_spread

    m = trees["broadleaf"]
    d = 2 * m.branch_radius[0]
    assert 0.2 <= d <= 0.45 and 12 <= m.branch_tip[:, 1].max() <= 20
    assert 20 <= crown_spread(m) / d <= 30


@pytest.mark.parametrize("name", ["broadleaf", "birch", "beech", "conifer"])
def test_living_wood_stiffness_and_crown_spread(name):
    """Every grown species' wood is living wood's (trunks 2.4-7.5 GPa, branches
    0.7-4.6 GPa: Cannell & Morgan 1987) and its crown 20-30 DBH across."""
    from treesway.analysis.field import crown_spread
    from treesway.model import TRUNK_DIAMETER_M, TWIG_DIAMETER_M

    mat = PRESET_PARAMS[name].materials
    assert 2.4e9 <= mat.elastic_modulus_pa <= 7.5e9
    assert 0.7e9 <= mat.twig_elastic_modulus_pa <= 4.6e9
    e = mat.modulus(np.array([0.5 * TWIG_DIAMETER_M, TWIG_DIAMETER_M, 0.05, TRUNK_DIAMETER_M, 1.0]))
    assert e[0] == e[1] == mat.twig_elastic_modulus_pa and e[3] == e[4] == mat.elastic_modulus_pa
    assert e[1] <= e[2] <= e[3]
    m = make_tree(name)
    assert 20 <= crown_spread(m) / (2 * m.branch_radius[0]) <= 30


def test_diameter_exponent_and_tip_diameter_set_the_trunk():
    """Eq. 1: a smaller exponent (toward Leonardo's 2) or thicker twigs give a thicker trunk."""
    d = {a: 2 * make_tree("sapling", overrides={"diameter_exponent": a}).branch_radius[0] for a in (2.0, 2.5, 3.0)}
    assert d[2.0] > d[2.5] > d[3.0]
    thick = make_tree("sapling", overrides={"tip_diameter_m": 2 * PRESET_PARAMS["sapling"].tip_diameter_m})
    assert 2 * thick.branch_radius[0] == pytest.approx(2 * d[2.5], rel=1e-9)  # Eq. 1 is homogeneous


def test_tree_seeds_give_other_individuals_deterministically():
    a, b, c = make_tree("conifer", seed=4), make_tree("conifer", seed=4), make_tree("conifer", seed=5)
    np.testing.assert_array_equal(a.branch_base, b.branch_base)
    np.testing.assert_array_equal(a.leaf_offset, b.leaf_offset)
    assert a.tree_key == b.tree_key != c.tree_key
    assert a.n_branch != c.n_branch or not np.allclose(a.branch_base, c.branch_base)


def test_leafless_variant_is_the_same_skeleton(trees):
    bare = make_tree("birch-leafless")
    assert bare.n_leaf == 0 and bare.n_plane == 0 and bare.tree_name == ("birch-leafless",)
    np.testing.assert_allclose(bare.branch_base, trees["birch"].branch_base)


def test_scale_grows_the_tree_through_the_generator():
    """scale s: s times as tall, DBH s^1.5 times (elastic similarity), and
    the physics follows: the whole tree sways slower."""
    one, big = make_tree("sapling"), make_tree("sapling", scale=1.5)
    f1, f2 = frequencies(one), frequencies(big)
    assert f2["height_m"] == pytest.approx(1.5 * f1["height_m"], rel=1e-9)
    assert f2["dbh_m"] == pytest.approx(1.5**1.5 * f1["dbh_m"], rel=0.02)
    assert f2["sway_hz"] < f1["sway_hz"]
    with pytest.raises(ParameterError, match="scale"):
        make_tree("sapling", scale=0)


def test_a_scaled_trees_twigs_carry_leaves_in_proportion_to_their_cross_section():
    """The pipe model: the leaves of a tree at scale s are s^1.5 times as long
    and wide (its twigs s^1.5 times as thick), its leaf area s^3 times, the
    same count. They kept their size before: a conifer at scale 0.1 carried
    its full-size crown's 416 m2 of needles on a 0.7 cm stem and folded to
    the ground."""
    from treesway.trees.info import tree_info

    def leaf_area(m):
        return float(np.sum(m.leaf_length * m.leaf_width))

    one = make_tree("broadleaf")
    for s in (0.1, 0.5, 2.0):
        m = make_tree("broadleaf", scale=s)
        assert m.n_leaf == one.n_leaf
        assert leaf_area(m) == pytest.approx(s**3 * leaf_area(one), rel=1e-9)
    small = make_tree("conifer", scale=0.1)
    assert float(small.branch_mass.sum() + small.branch_leaf_mass.sum()) < 1.0  # kg: a 1.5 m seedling
    from treesway.trees.presets import tree_params

    assert tree_params("broadleaf", scale=0.1).petiole_m == pytest.approx(0.1**1.5 * tree_params("broadleaf").petiole_m)
    with pytest.raises(ParameterError, match=r"^scale: got 15: the leaves would be 15.1 m long .* expected at most"):
        make_tree("conifer", scale=15)  # a 225 m conifer: its leaves past the largest leaf
    f = [tree_info(make_tree("sapling", scale=s), fix_roots=False)["modes"][0]["frequency_hz"] for s in (0.5, 1, 2)]
    assert f[0] > f[1] > f[2]


def test_overrides_are_checked_by_key():
    assert make_tree("sapling", overrides={"height_m": 6.0}).branch_tip[:, 1].max() == pytest.approx(6.0)
    m = make_tree("sapling", overrides={"materials": {"elastic_modulus_pa": 4e9}})
    assert m.materials.elastic_modulus_pa == 4e9 and m.materials.wood_density_kg_m3 == 900.0
    for bad, msg in (({"heigth_m": 3}, "heigth_m: unknown key"), ({"height_m": "tall"}, "height_m: got 'tall'"),
                     ({"flat_sprays": 1}, "flat_sprays: got 1"), ({"diameter_exponent": 1.4}, "diameter_exponent"),
                     ({"materials": {"density": 1}}, "materials.density: unknown key"),
                     ({"materials": 3}, "materials: got 3"), ({"architecture": "palm"}, "architecture"),
                     ({"materials": {"elastic_modulus_pa": -1}}, "elastic_modulus_pa")):
        with pytest.raises(ParameterError, match=re.escape(msg)):
            make_tree("sapling", overrides=bad, where="f.toml: ")
    with pytest.raises(ParameterError, match="preset"):
        make_tree("palm")


def test_fewer_tips_alone_keep_the_presets_share_of_continuation_segments():
    """Overriding ``n_terminal`` alone takes the preset's continuation
    segments in proportion (the broadleaf has none: 100 tips make 199
    branches and the trunk's links); it used to keep the preset's count of
    branches, and 100 tips of the broadleaf grew 1,800 segments in chains
    (depth 136)."""
    from treesway.trees.presets import tree_params

    for name in ("broadleaf", "paper", "conifer"):
        p0, p = tree_params(name), tree_params(name, {"n_terminal": 100})
        extra0 = p0.n_branch - (2 * p0.n_terminal - 1)
        assert p.n_branch - (2 * p.n_terminal - 1) == max(0, round(extra0 * 100 / p0.n_terminal))
    assert tree_params("broadleaf", {"n_terminal": 100}).n_branch == 199
    m = make_tree("broadleaf", overrides={"n_terminal": 100})
    assert int(m.branch_depth.max()) < 20
    assert tree_params("broadleaf", {"n_terminal": 100, "n_branch": 400}).n_branch == 400  # both given: as given


def test_more_tips_alone_keep_the_presets_share_of_continuation_segments_too():
    """More tips than the preset's branches allow (``2 n_terminal - 1 >
    n_branch``) overridden alone were refused for an ``n_branch`` the user
    never set (the preset's, checked before it was scaled); they scale as
    fewer tips do, and a bad count is refused for itself."""
    from treesway.trees.presets import tree_params
    from treesway.validate import ParameterError

    for name, tips in (("paper", 600), ("small", 20), ("conifer", 2000)):
        p0 = tree_params(name)
        assert 2 * tips - 1 > p0.n_branch
        p = tree_params(name, {"n_terminal": tips})
        extra0 = p0.n_branch - (2 * p0.n_terminal - 1)
        assert p.n_terminal == tips
        assert p.n_branch - (2 * tips - 1) == max(0, round(extra0 * tips / p0.n_terminal))
    with pytest.raises(ParameterError, match="n_terminal: got 0"):
        tree_params("paper", {"n_terminal": 0})
    assert tree_params("paper", {"n_terminal": 100.0}).n_branch == tree_params("paper", {"n_terminal": 100}).n_branch
    with pytest.raises(ParameterError, match="n_terminal: got 1000000: the tree would have 2126373 branches"):
        tree_params("paper", {"n_terminal": 10**6})
    with pytest.raises(ParameterError, match="n_terminal: got 'x', expected a number"):
        tree_params("paper", {"n_terminal": "x"})


# ---- command line ---------------------------------------------------------------


def _info(capsys, *argv):
    rc = main(["info", "--json", *argv])
    out, err = capsys.readouterr()
    return rc, out, err


def test_tree_seed_and_tree_params_on_the_command_line(capsys, tmp_path):
    import json

    rc, a, _ = _info(capsys, "--preset", "conifer", "--tree-seed", "2")
    assert rc == 0
    rc, b, _ = _info(capsys, "--preset", "conifer", "--tree-seed", "2")
    rc, c, _ = _info(capsys, "--preset", "conifer")
    assert a == b and json.loads(a)["mass_kg"] != json.loads(c)["mass_kg"]
    assert json.loads(c)["n_terminal"] == PRESET_PARAMS["conifer"].n_terminal
    f = tmp_path / "p.toml"
    f.write_text("height_m = 10.0\nleaves_per_terminal = 4\n[materials]\nwood_density_kg_m3 = 600.0\n")
    rc, out, _ = _info(capsys, "--preset", "birch", "--tree-params", str(f))
    info = json.loads(out)
    assert rc == 0 and info["height_m"] == pytest.approx(10.0) and info["n_leaves"] == 4 * info["n_terminal"]


@pytest.mark.parametrize("text,msg", [
    ("heigth_m = 3\n", "heigth_m: unknown key"),
    ("height_m = 'tall'\n", "height_m: got 'tall', expected a number"),
    ("[materials]\ndensity = 2\n", "materials.density: unknown key"),
    ("height_m = = 3\n", "is not valid TOML"),
    ("n_terminal = 2.5\n", "n_terminal"),
])
def test_bad_tree_params_are_one_line_errors(capsys, tmp_path, text, msg):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    rc, out, err = _info(capsys, "--preset", "birch", "--tree-params", str(f))
    assert rc == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert err.startswith("treesway info: error: --tree-params") and msg in err


def test_bad_tree_seed_and_misplaced_flags(capsys, tmp_path):
    for argv, msg in ((["--tree-seed", "-1"], "--tree-seed: got -1"), (["--tree-seed", "x"], "--tree-seed: got 'x'"),
                      (["--tree-params", str(tmp_path / "none.toml")], "cannot read")):
        rc, _, err = _info(capsys, "--preset", "sapling", *argv)
        assert rc == 2 and msg in err and len(err.strip().splitlines()) == 1


def test_info_conifer_json(capsys):
    import json

    rc, out, _ = _info(capsys, "--preset", "conifer")
    info = json.loads(out)
    assert rc == 0 and info["name"] == "conifer" and info["n_terminal"] == 1400
    assert 14.5 < info["height_m"] < 15.5 and 0.15 < info["trunk_diameter_m"] < 0.35
    assert 100 < info["mass_kg"] < 2000 and 0.1 < info["limb_frequency_hz"] < 3 and info["twig_frequency_hz"] > 1


# ---- docs -----------------------------------------------------------------------


def _block(text, marker):
    start, end = f"<!-- {marker}:start -->\n", f"<!-- {marker}:end -->"
    assert start in text and end in text, marker
    return text.split(start, 1)[1].split(end, 1)[0]


def test_docs_tables_are_the_ones_species_py_writes():
    """docs/species.md shows the bands, measured frequencies and parameter
    sets that treesway.species holds (regenerate with scripts/species_table.py)."""
    text = DOCS.read_text()
    assert _block(text, "frequency-table") == info.frequency_table(seeds=(0, 1, 2))
    assert _block(text, "parameter-tables") == info.parameter_tables()
    for name in NAMES:
        png = DOCS.parent / "species" / f"{name}.png"
        assert png.is_file() and png.stat().st_size < 300_000, png


def test_the_first_tree_grown_says_the_generator_compiles_when_its_cache_is_cold(monkeypatch, capsys):
    """A notebook's first preset waited 12 s for numba without a word; when
    the on-disk cache lacks the generator's kernels a line says so, once,
    and nothing is said when they are cached or already compiled."""
    import types

    from treesway.contacts import capsules
    from treesway.trees import generate

    def dispatcher(indexed: bool):
        cache_file = types.SimpleNamespace(_load_index=lambda: {"sig": 1} if indexed else {})
        return types.SimpleNamespace(signatures=[], _cache=types.SimpleNamespace(_cache_file=cache_file))

    make_tree("small")  # the kernels compiled in this process (a cold cache says so here, then not again)
    # every kernel the line checks is one a plain tree runs (one that only some crowns call was never in the
    # cache of a user who grew none of them: the line came on every run)
    assert all(d.signatures for d in generate._announced_kernels())
    capsys.readouterr()
    monkeypatch.setattr(generate, "_SAID_COMPILING", [False])
    generate._say_compiling()  # compiled in this process: nothing to say
    assert capsys.readouterr().err == ""
    monkeypatch.setattr(generate, "_SAID_COMPILING", [False])
    monkeypatch.setattr(capsules, "_grid_pairs", dispatcher(False))
    generate._say_compiling()
    generate._say_compiling()
    err = capsys.readouterr().err
    assert err.count("compiling the generator's kernels, once") == 1
    monkeypatch.setattr(generate, "_SAID_COMPILING", [False])
    monkeypatch.setattr(capsules, "_grid_pairs", dispatcher(True))
    generate._say_compiling()
    assert capsys.readouterr().err == ""
