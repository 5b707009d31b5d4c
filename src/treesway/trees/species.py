"""Tree species: documented parameter sets for the generator, and their
published sway frequencies.

Each :class:`Species` is a set of :class:`treesway.trees.generate.TreeParams`
values (``params``; wood and leaf properties under ``materials``) with the
source of each value (``sources``), and the band its natural frequencies must
fall in (``sway_band_hz`` for the whole tree's first mode, ``treesway info``'s
``modes``; ``limb_band_hz`` for the main limbs, the first mode with the
trunk held), from the field
relation named in ``relation``. The bands live here only: the tests check the
generated trees against them and ``docs/species.md`` shows the table that
:func:`treesway.trees.info.frequency_table` writes (a test checks the two agree).

Make a tree with :func:`treesway.trees.presets.make_tree`::

    from treesway.trees import make_tree
    tree = make_tree("conifer", seed=3, scale=1.2, overrides={"whorl_spacing_m": 0.4})

This module holds data only: the algorithm is :mod:`treesway.trees.generate`,
the one registry of named trees :mod:`treesway.trees.presets`, the tables and
frequencies of ``treesway info`` and ``docs/species.md``
:mod:`treesway.trees.info`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from treesway.model import Materials

# ---- published relations the bands come from ---------------------------------

MILNE_SLOPE = 0.35 / (0.145 / 14.2**2)
"""Slope of the conifer relation f = s DBH / H^2 (m/s): the line through the
origin (the cantilever law, which conifers follow: Moore & Maguire 2004,
Jackson et al. 2019) and Milne's (1991) Sitka spruce, 14.2 m tall, DBH
14.5 cm, 0.35 Hz: about 487 m/s."""

CONIFER_SPREAD = 0.30
"""Allowance around the conifer line for the scatter of single trees (ours:
species, crown size and stand; Moore & Maguire 2004 found pines lower than
spruce and Douglas-fir at the same DBH/H^2)."""

BROADLEAF_SWAY_HZ = (0.15, 0.60)
"""Band of a broadleaf's first whole-tree mode. Temperate broadleaves 12-25 m
tall (Wytham Woods, UK: ash, sycamore, birch, oak; DBH 13-66 cm) sway at
0.17-0.26 Hz whatever their size (17 trees in the field data set of Jackson
et al. 2019); the band is widened to 0.6 Hz, as the field report's: with
living-wood stiffness, allometric masses and crowns 20-30 DBH across, the
model's first mode sits at 0.37-0.49 Hz with the trunks in 8 links (it
follows the cantilever law, which broadleaves in the field do not)."""

LIMB_FACTOR = (0.5, 2.0)
"""Main limbs (the first mode with the trunk held) ring at "nearly the
same frequency as the tree" (Spatz, Bruechert & Pfisterer 2007, Douglas fir);
we allow half the tree band's low end to twice its high end."""


def conifer_band(height_m: float, dbh_m: float) -> tuple[float, float]:
    """Whole-tree band of a conifer of this size: the Milne line +- the spread."""
    f = MILNE_SLOPE * dbh_m / height_m**2
    return (round(f * (1 - CONIFER_SPREAD), 2), round(f * (1 + CONIFER_SPREAD), 2))


def limb_band(sway: tuple[float, float]) -> tuple[float, float]:
    return (round(sway[0] * LIMB_FACTOR[0], 3), round(sway[1] * LIMB_FACTOR[1], 3))


@dataclass(frozen=True)
class Species:
    """A documented parameter set.

    Attributes:
        name: the preset name (``treesway --preset NAME``).
        common, latin: what it is modelled on.
        description: one line on the architecture.
        params: TreeParams values that differ from the defaults; wood and leaf
            properties (:class:`Materials` fields) in ``params["materials"]``.
        sources: where each value comes from, by parameter name.
        size: nominal height and DBH (m) the band is stated for.
        sway_band_hz: (low, high) of the whole tree's first mode, Hz (``info``
            ``modes[0]``, the trunk free).
        limb_band_hz: (low, high) of the first mode with the trunk held, Hz
            (the main limbs ringing on the trunk).
        relation: which published relation the bands come from.
        leaf_tint, bark: leaf and bark albedo for the renderer (linear RGB;
            bark None: the renderer's default brown).
        reconfiguration: ``(V_r, v)`` of the crown's reconfiguration in the
            ``full`` model: a leaf cluster's area and its angle to the flow
            fall by ``R = (1 + (V / V_r)^2)^(v / 2)``, ``(V / V_r)^v`` above
            ``V_r`` (m/s; docs/physics.md, section 3).
        reconfiguration_source: where ``reconfiguration`` comes from.
    """

    name: str
    common: str
    latin: str
    description: str
    params: dict[str, Any]
    sources: dict[str, str]
    size: tuple[float, float]
    sway_band_hz: tuple[float, float]
    limb_band_hz: tuple[float, float]
    relation: str
    leaf_tint: tuple[float, float, float] = (0.10, 0.24, 0.035)
    bark: tuple[float, float, float] | None = None
    reconfiguration: tuple[float, float] = (2.0, -0.55)
    reconfiguration_source: str = ""

    def generator_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :class:`TreeParams` (materials as a Materials)."""
        kw = dict(self.params)
        kw["materials"] = Materials(**kw.get("materials", {}))
        return kw


# Sources cited by short name; the full references are in docs/species.md.
WOOD_HB = "Wood Handbook (USDA FPL)"
CANNELL = "living branches with bark 0.7-4.6 GPa, trunks 2.4-7.5 GPa (Cannell & Morgan 1987)"
CALIBRATED = "calibrated: puts the frequencies in the band (see docs/species.md)"
FIELD_CALIBRATED = ("with the crown, sets the whole-tree frequency and the motion in wind inside the field bands "
                    "(treesway analyze --field, docs/species.md)")
SPREAD = "open-grown broadleaves: crown diameter 20-30 x DBH, Hemery, Savill & Pryor 2005; Coombes et al. 2019"
SHAPE = "ours: the shape (checked in the picture)"
TRUNK_LINKS = ("the trunk bends as a beam: 8 links on the hinge law, the first whole-tree mode within about 4 % of "
               "the converged chain's (measured: docs/physics.md, section 1); 8 is the most the generator takes")
RECONFIG_ONSET = "crowns begin to streamline from about 2 m/s (Barois & de Langre 2013)"
VOLLSINGER = ("hardwood crowns in a wind tunnel keep 20-37 % of their frontal area at 20 m/s, C_D falling "
              "toward 0.15-0.22 (Vollsinger et al. 2005)")
RUDNICKI = ("conifer crowns lose 36-54 % of their frontal area by 20 m/s and C_D falls to 0.22-0.47 "
            "(Rudnicki et al. 2004)")

_CONIFER_SIZE = (15.0, 0.225)
_CONIFER_SWAY = conifer_band(*_CONIFER_SIZE)
_SAPLING_SWAY = (0.5, 1.0)

SPECIES: dict[str, Species] = {
    "conifer": Species(
        name="conifer", common="Norway spruce", latin="Picea abies",
        description="one excurrent stem; whorls of 4-6 branches every 0.45 m; flat, drooping sprays; "
                    "needle shoots as leaf-cluster planes",
        params=dict(
            architecture="excurrent", height_m=15.0, trunk_fraction=0.25, whorl_spacing_m=0.45,
            branches_per_whorl=5, whorl_angle_base_deg=100.0, whorl_angle_top_deg=55.0, crown_width_ratio=0.5,
            n_terminal=1400, n_branch=2760, leaves_per_terminal=12, flat_sprays=True,
            major_angle_deg=12.0, minor_angle_deg=55.0, angle_jitter_deg=8.0, split_min=0.2, split_max=0.45,
            length_exponent=0.5, phototropism=0.12, droop=0.35, limb_bend=0.05,
            diameter_exponent=2.0, tip_diameter_m=0.006,
            leaf_length_m=0.26, leaf_width_m=0.12, leaf_size_jitter=0.2, petiole_m=0.01, cluster_shelter=0.6,
            leaf_shape="needle",
            materials=dict(elastic_modulus_pa=4.5e9, twig_elastic_modulus_pa=3.0e9, wood_density_kg_m3=800.0,
                           leaf_mass_per_area_kg_m2=0.40),
            trunk_segments=8,
        ),
        sources=dict(
            architecture="spruce and fir grow one leading stem (excurrent) with annual whorls",
            height_m="15 m; the band's anchor, Milne's (1991) Sitka spruce, was 14.2 m",
            trunk_fraction="crown base at a quarter of the height, a live crown of 75 %: a tree with room (ours)",
            n_terminal="twigs enough for a dense crown (ours)",
            leaves_per_terminal="12 shoot sprays per twig: a dense crown (ours)",
            minor_angle_deg="side shoots at about 55 deg to their branch (Weber & Penn's balsam fir: 60 deg "
                            "at the second level)",
            split_min="unequal forks: each branch a main axis with side shoots",
            length_exponent="0.5: long first segments of the primaries (" + CALIBRATED + ")",
            droop="branches sag and their tips turn up (" + SHAPE + ")",
            whorl_spacing_m="a year's height growth of a dominant spruce, 0.3-0.6 m; branches per whorl follow "
                            "the annual shoot length (Moberg 2001)",
            branches_per_whorl="4-6 (no published mean found; ours), azimuths evenly spread within a whorl "
                               "(black spruce, Rayleigh test) from a random start (divergence between whorls "
                               "is uniform: Beyer et al. 2020)",
            whorl_angle_base_deg="branch angles of Norway spruce 40-70 deg, left-skewed, lower branches flatter "
                                 "(Fabrika et al. 2019); the lowest sag below horizontal (Weber & Penn's "
                                 "balsam fir: down angle 50 deg varying by -45 deg along the stem)",
            crown_width_ratio="conical crown (Weber & Penn's conifers, shape 0); ours",
            diameter_exponent="near Leonardo's rule (a = 2) as measured in trees, 1.8-2.3 (Eloy 2011); gives "
                              "the DBH of a 15 m spruce",
            leaf_length_m="a needle shoot (8-12 cm long, 3-5 cm across) as one blade; Weber & Penn's fir "
                          "leaves 0.13 x 0.065 m (leaf_scale, leaf_scale_x)",
            elastic_modulus_pa=CANNELL + ": a trunk in the middle of its band; " + FIELD_CALIBRATED,
            twig_elastic_modulus_pa=CANNELL + ": shoots in the upper half of the branches' band; " + FIELD_CALIBRATED,
            wood_density_kg_m3="green Engelmann spruce ships at 577 kg/m3 (" + WOOD_HB + "); living stems "
                               "and branches with bark and sap weigh more: 800 (ours)",
            leaf_mass_per_area_kg_m2="needles carry more mass per area than broad leaves (Poorter et al. "
                                     "2009); 0.4 kg per m2 of projected spray (ours)",
            trunk_segments="the bole below the crown in 8 links, 0.47 m each, as long as the internodes above; "
                           + TRUNK_LINKS + ". The internodes stay on Eq. 4 (stem_hinges false): on the hinge law "
                           "the stem's first mode falls from 0.57 to 0.38 Hz and the top sways 0.73 m in a fresh "
                           "breeze (band 0.5); with E 7.5 and the twigs' 4.5 GPa, the tops of their bands, 0.48 Hz "
                           "and 0.48-0.51 m (docs/species.md)",
        ),
        size=_CONIFER_SIZE, sway_band_hz=_CONIFER_SWAY, limb_band_hz=limb_band(_CONIFER_SWAY),
        relation=f"f = {MILNE_SLOPE:.0f} m/s x DBH/H^2 +- {CONIFER_SPREAD:.0%} (Moore & Maguire 2004 form, "
                 "Milne 1991 Sitka spruce)",
        leaf_tint=(0.016, 0.05, 0.028), bark=(0.15, 0.095, 0.07),
        reconfiguration=(2.0, -0.7),
        reconfiguration_source=RECONFIG_ONSET + "; " + RUDNICKI + ": area and C_D together about 0.2 of the "
                               "still crown's drag per dynamic pressure at 20 m/s, v = -0.7 (the model's "
                               "sprays lie edge-on already at rest, so R carries the C_D fall too)",
    ),
    "broadleaf": Species(
        name="broadleaf", common="sycamore maple", latin="Acer pseudoplatanus",
        description="a forking (decurrent) woodland crown, 17 m, trunk 41 cm, broad lobed leaves",
        params=dict(
            height_m=17.0, n_terminal=1000, n_branch=1999, leaves_per_terminal=32, trunk_fraction=0.3,
            tip_diameter_m=0.014, diameter_exponent=2.05, length_exponent=0.22, crown_squeeze=0.6,
            cluster_shelter=0.8,
            major_angle_deg=22.0, minor_angle_deg=45.0, phototropism=0.22, droop=0.25,
            leaf_length_m=0.12, leaf_width_m=0.13, leaf_shape="broad", petiole_m=0.07,
            materials=dict(elastic_modulus_pa=2.8e9, twig_elastic_modulus_pa=2.6e9, wood_density_kg_m3=900.0,
                           leaf_mass_per_area_kg_m2=0.15),
            trunk_segments=8,
        ),
        sources=dict(
            height_m="Wytham Woods sycamores 16-19 m with DBH 20-32 cm, ash 19-25 m with 21-37 cm "
                     "(Jackson et al. 2019 data)",
            diameter_exponent="2.05, within the 1.8-2.3 measured in trees (Eloy 2011); with 14 mm twigs it "
                              "gives a 41 cm trunk, the crown spread 27 x DBH (" + SPREAD + ")",
            crown_squeeze="a woodland crown, 11 m across on a 17 m tree (" + SPREAD + ")",
            cluster_shelter="0.8 of the leaves' area faces the wind: large, flat, long-stalked leaves in an open "
                            "crown; with it the leafy / leafless load is 2-3 and the crown's damping in wind "
                            "in its field band (" + FIELD_CALIBRATED + ")",
            n_branch="2 n_terminal - 1: no continuation segments, so the main limbs keep one long first "
                     "segment (" + CALIBRATED + ")",
            leaf_length_m="sycamore leaves 10-15 cm long and about as wide, five-lobed",
            elastic_modulus_pa=CANNELL + ": a trunk at the low end; " + FIELD_CALIBRATED,
            twig_elastic_modulus_pa=CANNELL + ": branches in the middle of their band; " + FIELD_CALIBRATED,
            wood_density_kg_m3="green hardwoods 800-1200 kg/m3",
            leaf_mass_per_area_kg_m2="dry 50-100 g/m2, fresh 2-2.5x (Wright et al. 2004)",
            trunk_segments=TRUNK_LINKS,
        ),
        size=(17.0, 0.41), sway_band_hz=BROADLEAF_SWAY_HZ, limb_band_hz=limb_band(BROADLEAF_SWAY_HZ),
        relation="temperate broadleaves 12-25 m: 0.17-0.26 Hz, size-independent (Jackson et al. 2019 field data)",
        reconfiguration=(2.0, -0.55),
        reconfiguration_source=RECONFIG_ONSET + "; " + VOLLSINGER + " (bigleaf maple among them): 28 % at "
                               "20 m/s, v = -0.55",
    ),
    "birch": Species(
        name="birch", common="silver birch", latin="Betula pendula",
        description="narrow, with arching limbs and long hanging twigs; small toothed leaves",
        params=dict(
            height_m=16.0, n_terminal=1000, n_branch=1999, leaves_per_terminal=110, trunk_fraction=0.25,
            tip_diameter_m=0.010, diameter_exponent=2.0, length_exponent=0.25, crown_squeeze=0.5,
            cluster_shelter=1.0,
            major_angle_deg=14.0, minor_angle_deg=34.0, phototropism=0.4, droop=0.3,
            twig_droop=0.75, limb_bend=-0.15,
            leaf_length_m=0.07, leaf_width_m=0.05, leaf_shape="ovate", petiole_m=0.03,
            materials=dict(elastic_modulus_pa=4.5e9, twig_elastic_modulus_pa=4.2e9, wood_density_kg_m3=850.0,
                           leaf_mass_per_area_kg_m2=0.17),
            trunk_segments=8,
        ),
        sources=dict(
            height_m="Wytham Woods birches 16-20 m, DBH 16-28 cm (Jackson et al. 2019 data)",
            twig_droop="Betula pendula: pendulous twigs hang from arching branches",
            limb_bend="the branches arch over (" + SHAPE + ")",
            n_branch="2 n_terminal - 1: no continuation segments (" + CALIBRATED + ")",
            leaf_length_m="triangular-ovate, doubly serrate, 3-7 cm long, 2-5 cm wide (the upper end)",
            diameter_exponent="2.0, Leonardo's rule, within the 1.8-2.3 measured in trees (Eloy 2011): with "
                              "10 mm twigs a 32 cm trunk, the crown spread 27 x DBH (" + SPREAD + ")",
            crown_squeeze="a narrow woodland crown, 8.5 m across on a 16 m tree (" + SPREAD + ")",
            leaves_per_terminal="110 leaves a twig: each terminal stands for a leafy shoot system, leaf area "
                                "300 m2 on the 57 m2 the crown covers (" + FIELD_CALIBRATED + ": the "
                                "leafy / leafless load 2-3)",
            cluster_shelter="1: small leaves on hanging shoots, each facing the wind (" + FIELD_CALIBRATED + ")",
            elastic_modulus_pa=CANNELL + "; " + FIELD_CALIBRATED + " (paper birch clear wood: 11 GPa at 12 % "
                               "moisture, " + WOOD_HB + ")",
            twig_elastic_modulus_pa=CANNELL + ": shoots near the top of the branches' band; " + FIELD_CALIBRATED,
            wood_density_kg_m3="green hardwoods 800-1200 kg/m3",
            leaf_mass_per_area_kg_m2="dry 60-80 g/m2, fresh about 2.5x (Wright et al. 2004 range)",
            trunk_segments=TRUNK_LINKS,
        ),
        size=(16.0, 0.32), sway_band_hz=BROADLEAF_SWAY_HZ, limb_band_hz=limb_band(BROADLEAF_SWAY_HZ),
        relation="temperate broadleaves 12-25 m: 0.17-0.26 Hz; the four birches 0.19-0.26 Hz "
                 "(Jackson et al. 2019 field data)",
        leaf_tint=(0.12, 0.27, 0.04), bark=(0.62, 0.60, 0.55),
        reconfiguration=(2.0, -0.65),
        reconfiguration_source=RECONFIG_ONSET + "; " + VOLLSINGER + " (paper birch among them): small "
                               "leaves on pendulous twigs, the lower end, 22 % at 20 m/s, v = -0.65",
    ),
    "sapling": Species(
        name="sapling", common="young broadleaf", latin="",
        description="a young forking tree, 4 m",
        params=dict(
            n_terminal=48, n_branch=95, leaves_per_terminal=20, height_m=4.0, tip_diameter_m=0.012,
            cluster_shelter=0.8, materials=dict(elastic_modulus_pa=1.3e9),
            trunk_segments=8,
        ),
        sources=dict(
            height_m="a few years old; the sapling preset of earlier versions",
            leaves_per_terminal="20 leaves a twig: a young tree in full leaf (" + FIELD_CALIBRATED + ")",
            cluster_shelter="0.8: an open young crown, most leaves exposed (" + FIELD_CALIBRATED + ")",
            n_branch="2 n_terminal - 1: no continuation segments (" + CALIBRATED + ")",
            elastic_modulus_pa=CANNELL + "; young wood is at the low end; " + CALIBRATED + " (1.0 GPa with the "
                               "trunk one link; 1.3 with it in 8 links, whose first mode is lower)",
            trunk_segments=TRUNK_LINKS,
        ),
        size=(4.0, 0.056), sway_band_hz=_SAPLING_SWAY, limb_band_hz=limb_band(_SAPLING_SWAY),
        relation="4-year-old saplings sway at 0.6-0.8 Hz (maritime pine, Sellier & Fourcaud 2005); widened",
        reconfiguration=(2.0, -0.55),
        reconfiguration_source=RECONFIG_ONSET + "; " + VOLLSINGER + ": the broadleaf's 28 % at 20 m/s",
    ),
    "beech": Species(
        name="beech", common="European beech", latin="Fagus sylvatica",
        description="a dome on a stout, smooth grey trunk; wide-angled limbs; ovate leaves",
        params=dict(
            height_m=18.0, n_terminal=1100, n_branch=2199, leaves_per_terminal=65, trunk_fraction=0.25,
            tip_diameter_m=0.014, diameter_exponent=2.1, length_exponent=0.3, crown_squeeze=0.5,
            cluster_shelter=0.9,
            major_angle_deg=28.0, minor_angle_deg=52.0, angle_jitter_deg=10.0, phototropism=0.2, droop=0.3,
            leaf_length_m=0.10, leaf_width_m=0.065, leaf_shape="ovate", petiole_m=0.05,
            materials=dict(elastic_modulus_pa=3.0e9, twig_elastic_modulus_pa=2.2e9, wood_density_kg_m3=1000.0,
                           leaf_mass_per_area_kg_m2=0.15),
            trunk_segments=8,
        ),
        sources=dict(
            height_m="a grown open beech: a broad oval crown (10.7 m across on 18 m); temperate broadleaves of "
                     "12-25 m in the field data of Jackson et al. 2019",
            diameter_exponent="2.1, near Leonardo's rule (Eloy 2011: 1.8-2.3): a trunk of 40 cm",
            crown_squeeze="a woodland dome, 11 m across on an 18 m tree, 28 x DBH (" + SPREAD + ")",
            leaves_per_terminal="65: a dense crown, leaf area 370 m2 on the 95 m2 it covers (beech: LAI 5-7 in "
                                "stands); " + FIELD_CALIBRATED,
            cluster_shelter="0.9: a beech's leaves spread flat in layers, most of them exposed (" + FIELD_CALIBRATED
                            + ")",
            twig_elastic_modulus_pa=CANNELL + ": branches in the middle of their band; " + FIELD_CALIBRATED,
            major_angle_deg="wide-angled limbs spreading into a dome",
            n_branch="2 n_terminal - 1: no continuation segments (" + CALIBRATED + ")",
            leaf_length_m="ovate, 5-10 cm long, 3-7 cm wide, wavy-toothed",
            elastic_modulus_pa=CANNELL + ": a trunk in the lower half of its band; " + FIELD_CALIBRATED
                               + " (American beech clear wood 11.9 GPa at 12 % moisture, " + WOOD_HB + ")",
            wood_density_kg_m3="green hardwoods 800-1200 kg/m3; beech among the dense ones",
            leaf_mass_per_area_kg_m2="dry 50-100 g/m2, fresh 2-2.5x (Wright et al. 2004)",
            trunk_segments=TRUNK_LINKS,
        ),
        size=(18.0, 0.39), sway_band_hz=BROADLEAF_SWAY_HZ, limb_band_hz=limb_band(BROADLEAF_SWAY_HZ),
        relation="temperate broadleaves 12-25 m: 0.17-0.26 Hz (Jackson et al. 2019 field data)",
        leaf_tint=(0.075, 0.2, 0.03), bark=(0.3, 0.3, 0.28),
        reconfiguration=(2.0, -0.55),
        reconfiguration_source=RECONFIG_ONSET + "; " + VOLLSINGER + " (no beech among them): the middle, "
                               "28 % at 20 m/s, v = -0.55",
    ),
}
"""The species presets, by name."""


# ---------------------------------------------------------------------------
# looks
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class SpeciesLook:
    """How the renderer draws a tree of a species: leaf outline
    (``TreeParams.leaf_shape``), leaf and bark albedo (linear RGB; bark None:
    the renderer's default)."""

    leaf_shape: str = "broad"
    leaf_tint: tuple[float, float, float] = (0.10, 0.24, 0.035)
    bark: tuple[float, float, float] | None = None


def species_look(tree_name: str) -> SpeciesLook:
    """The look of a tree by its ``tree_name`` (a species name, with or
    without ``-leafless``); the paper's broad green leaf for anything else."""
    sp = SPECIES.get(str(tree_name).removesuffix("-leafless"))
    if sp is None:
        return SpeciesLook()
    return SpeciesLook(leaf_shape=str(sp.params.get("leaf_shape", "broad")), leaf_tint=sp.leaf_tint, bark=sp.bark)
