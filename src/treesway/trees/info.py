"""What a tree is: counts, size, mass, natural frequencies (``treesway info``),
and the species tables of ``docs/species.md``.

Library code: the command line prints what :func:`tree_info` returns, and the
docs' tables are written by :func:`frequency_table` and
:func:`parameter_tables` (a test checks the page agrees).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from treesway.contacts import rest_overlaps
from treesway.model import stem_links
from treesway.trees.modes import whole_tree_modes
from treesway.trees.presets import make_tree
from treesway.trees.species import SHAPE, SPECIES
from treesway.validate import ParameterError


def tree_info(model, fix_roots: bool = True, n_modes: int = 5) -> dict:
    """Counts, size, mass and natural frequencies of a tree (see ``treesway info``).

    ``limb_frequency_hz`` and ``twig_frequency_hz`` are branches on their own
    springs, everything they carry held rigid (the ``paper`` model's
    frequencies); ``modes`` the ``n_modes`` lowest modes of the whole
    linearised tree, trunk swaying (:func:`treesway.trees.modes.whole_tree_modes`,
    the ``full`` model's; of the first tree of a forest, which ``modes_tree``
    names (None for one tree); none, and
    ``modes_note`` saying why, for a tree too large for the dense eigen-solve)."""
    roots = model.roots
    trunk = stem_links(model)  # a root and the links of a split trunk above it
    limbs = np.flatnonzero(~trunk & trunk[np.maximum(model.branch_parent, 0)] & (model.branch_parent >= 0))
    limbs = limbs if fix_roots else roots
    f = model.branch_frequency_hz
    term = model.terminal
    over = rest_overlaps(model)
    return {
        "name": model.name,
        "n_branches": model.n_branch,
        "n_terminal": int(term.size),
        "n_leaves": model.n_leaf,
        "n_planes": model.n_plane,
        "depth": model.n_level,
        "height_m": float(model.branch_tip[:, 1].max() - model.branch_base[:, 1].min()),
        "mass_kg": float(model.branch_mass.sum() + model.branch_leaf_mass.sum()),
        "leaf_area_m2": float(model.leaf_area.sum()),
        "trunk_diameter_m": float(2 * model.branch_radius[roots].max()),
        # first natural frequency of the main limbs: the lowest among them
        "limb_frequency_hz": float(f[limbs].min()) if limbs.size else float("nan"),  # null in JSON
        # a typical terminal branch with its leaves: the median over terminals
        "twig_frequency_hz": float(np.median(f[term])),
        "trunk_fixed": bool(fix_roots),
        # branch pairs whose capsules overlap at rest: branch-branch contact leaves them out
        "overlapping_pairs_at_rest": int(over.shape[0]),
        # of them, pairs of two trees (neighbouring crowns that interlock)
        "overlapping_pairs_between_trees_at_rest": int(np.count_nonzero(
            model.branch_tree[over[:, 0]] != model.branch_tree[over[:, 1]])),
        **_modes(model, n_modes),
        # whose modes those are: a forest's first tree (a tree alone: null)
        "modes_tree": (None if model.n_tree <= 1 else
                       {"index": 0, "name": str(model.tree_name[0]), "of": int(model.n_tree)}),
    }


def _modes(model, n: int) -> dict:
    """``modes`` of :func:`tree_info`; where the tree is too large for the
    eigen-solve, none and ``modes_note`` saying why."""
    if n <= 0:
        return {"modes": []}
    try:
        return {"modes": whole_tree_modes(model, n)}
    except ParameterError as e:
        return {"modes": [], "modes_note": f"not computed: {e}"}


def frequencies(model) -> dict[str, float]:
    """The whole tree's first mode (the eigen-solve of ``treesway info``'s
    ``modes``, trunk free: ``sway_hz``) and the main limbs' (the first mode
    with the trunk held: ``limb_hz``), Hz, with the tree's height and trunk
    diameter (m)."""
    held = tree_info(model, fix_roots=True, n_modes=1)
    limbs = whole_tree_modes(model, 1, fix_roots=True)
    return {"sway_hz": held["modes"][0]["frequency_hz"], "limb_hz": limbs[0]["frequency_hz"],
            "height_m": held["height_m"], "dbh_m": held["trunk_diameter_m"]}


def frequency_table(seeds: tuple[int, ...] = (0,)) -> str:
    """The Markdown table of docs/species.md: each species' bands and the
    frequencies of its trees for ``seeds`` (height and DBH of the first)."""
    rows = ["| species | modelled on | height (m) | DBH (cm) | whole tree, Hz: seeds " + ", ".join(map(str, seeds))
            + " (band) | main limbs, Hz (band) | relation |", "|---|---|---|---|---|---|---|"]
    for sp in SPECIES.values():
        got = [frequencies(make_tree(sp.name, seed=s)) for s in seeds]
        fs = " / ".join(f"{g['sway_hz']:.2f}" for g in got)
        fl = " / ".join(f"{g['limb_hz']:.2f}" for g in got)
        latin = f" (*{sp.latin}*)" if sp.latin else ""
        rows.append(f"| `{sp.name}` | {sp.common}{latin} | {got[0]['height_m']:.1f} | {100 * got[0]['dbh_m']:.0f} "
                    f"| {fs} ({_band(sp.sway_band_hz)}) | {fl} ({_band(sp.limb_band_hz)}) | {sp.relation} |")
    return "\n".join(rows) + "\n"


COMMON_NOTES = {
    "n_terminal": "twigs enough for a full crown (ours)",
    "n_branch": "forks (2 n_terminal - 1) plus continuation segments that let limbs curve",
    "leaves_per_terminal": "with the leaf size, the leaf area (leaf_area_m2 of treesway info)",
    "trunk_fraction": "height of the first fork (decurrent) or of the crown base (excurrent): " + SHAPE,
    "tip_diameter_m": "twig diameter: Eq. 1 builds every other diameter from it",
    "leaf_width_m": "see leaf_length_m", "leaf_size_jitter": SHAPE, "petiole_m": SHAPE,
    "cluster_shelter": "share of its leaves' area a cluster plane presents to the wind (the paper tree: 0.5)",
    "leaf_shape": "the outline the renderer draws", "whorl_angle_top_deg": "see whorl_angle_base_deg",
    "flat_sprays": "spruce and fir branch in flat sprays, side shoots alternating left and right",
    "architecture": "one leading stem (excurrent) or a forking crown (decurrent)",
}


def parameter_tables() -> str:
    """Markdown: for each species, every parameter it sets, its value and its source."""
    out = []
    for sp in SPECIES.values():
        latin = f", *{sp.latin}*" if sp.latin else ""
        out.append(f"### `{sp.name}`: {sp.common}{latin}\n\n{sp.description[0].upper()}{sp.description[1:]}.\n")
        out.append("| parameter | value | source |\n|---|---|---|")
        items = [(k, v) for k, v in sp.params.items() if k != "materials"]
        items += [(f"materials.{k}", v) for k, v in sp.params.get("materials", {}).items()]
        for key, value in items:
            src = sp.sources.get(key.removeprefix("materials."), COMMON_NOTES.get(key, SHAPE))
            out.append(f"| `{key}` | {_value(value)} | {src} |")
        out.append("")
    return "\n".join(out)


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.3g}" if abs(v) < 1e4 else f"{v:.3g}"
    return str(v)


def _band(b: tuple[float, float]) -> str:
    return f"{b[0]:g}-{b[1]:g}"


def in_band(value: float, band: tuple[float, float]) -> bool:
    return math.isfinite(value) and band[0] <= value <= band[1]
