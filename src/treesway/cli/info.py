"""``treesway info``: counts, size, mass and natural frequencies of a tree or forest."""

from __future__ import annotations

import argparse
import json

import numpy as np

from treesway.cli import options
from treesway.trees.info import tree_info
from treesway.validate import printable


def add_parser(sub) -> None:
    p = sub.add_parser("info", help="counts, size, mass and natural frequencies of a tree")
    options.add_tree_options(p)
    p.add_argument("--sway-trunk", action="store_true",
                   help="first frequency: the trunk's root link on its own spring (the paper model with "
                        "--sway-trunk) instead of the main limbs' with the trunk held; the whole-tree modes, "
                        "listed always, are the full model's (trunk swaying): its mode 1 is the tree's sway")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=run)



def run(args: argparse.Namespace) -> int:
    spec = options.scene_from_args(args)
    if spec is not None:  # a scene file's wind and dynamics checked as every command checks them, before growing
        options.wind_from_args(args)
        options.dynamics_from_args(args)
    model = options.tree_from_args(args)
    if spec is not None and spec.camera is not None:  # as render and view would frame it (an eye below the ground)
        options.check_camera_for(args, model, spec.camera)
    sway = bool(args.sway_trunk or (spec is not None and spec.dynamics.get("sway_trunk", False)))
    info = tree_info(model, fix_roots=not sway)
    if spec is not None or model.n_tree > 1:
        from treesway.scene.file import species_counts

        info["n_trees"] = model.n_tree
        info["species"] = species_counts(model)
    if args.json:
        clean = {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in info.items()}
        print(json.dumps(clean, indent=2))
    else:
        # the paper model's figure (each branch on its own spring); the whole-tree modes below are the
        # full model's, trunk swaying, as simulate, render and export step it by default
        limb_what = ("main limbs on their own springs (trunk held, the paper model)" if info["trunk_fixed"]
                     else "trunk's root link on its own spring (the paper model with --sway-trunk; the whole "
                          "tree's is mode 1 below)")
        print(f"{'forest' if info.get('n_trees', 1) > 1 else 'tree':16s}{printable(info['name'])}")
        if "n_trees" in info:
            kinds = ", ".join(f"{n} {printable(k)}" for k, n in info["species"].items())
            print(f"trees           {info['n_trees']}: {kinds}")
        print(f"branches        {info['n_branches']} ({info['n_terminal']} terminal), depth {info['depth']}")
        print(f"leaves          {info['n_leaves']} on {info['n_planes']} cluster planes, "
              f"{info['leaf_area_m2']:.1f} m^2")
        most = " (the tallest tree; the thickest trunk)" if info.get("n_trees", 1) > 1 else ""
        print(f"height          {info['height_m']:.2f} m, trunk diameter {info['trunk_diameter_m'] * 100:.1f} cm{most}")
        print(f"mass            {info['mass_kg']:.1f} kg")
        limb, twig = info["limb_frequency_hz"], info["twig_frequency_hz"]
        # a tree with no main limbs (one branch, its root held) has no first frequency to print
        limb_text = (f"{limb:.2f} Hz {limb_what}" if np.isfinite(limb) else
                     "none of main limbs (the trunk is held and carries none; --sway-trunk gives the trunk's)")
        twig_text = f"{twig:.2f} Hz" if np.isfinite(twig) else "none"
        lowest = " (the lowest over the trees)" if info.get("n_trees", 1) > 1 and np.isfinite(limb) else ""
        with_leaves = " with leaves" if info["n_leaves"] else ""
        print(f"first frequency {limb_text}{lowest}, {twig_text} typical terminal branch{with_leaves}")
        if info.get("modes_note"):
            print(f"whole-tree mode {info['modes_note']}")
        if info["modes"]:
            of = info.get("modes_tree")
            whose = "" if of is None else (f" of tree 0 ({printable(of['name'])}), the first of the {of['of']} "
                                            "(each tree has its own: a scene of that tree alone gives them)")
            print(f"whole-tree modes of the full model{whose} (trunk swaying, as simulate, render and export step "
                  "it):")
        for j, md in enumerate(info["modes"]):
            print(f"{'':16s}{j + 1}: {md['frequency_hz']:.3f} Hz, {md['moves']} "
                  f"(strain energy: trunk {md['shares']['trunk']:.0%}, limbs {md['shares']['limb']:.0%}, "
                  f"twigs {md['shares']['twig']:.0%}; most at depth {md['depth']})")
        n_over = info["overlapping_pairs_at_rest"]
        n_between = info["overlapping_pairs_between_trees_at_rest"]
        between = ""
        if n_between:
            apart = "trees placed farther apart keep them apart"  # (hand-placed, or a --forest scatter)
            if spec is not None and spec.forest is not None and getattr(args, "scene", None) is not None:
                apart = ("a wider forest.min_spacing, or the [[tree]] entries placed farther apart, keep them apart"
                         if spec.trees else "a wider forest.min_spacing keeps them apart")
            between = (f", {'all' if n_between == n_over else n_between} between neighbouring trees whose crowns "
                       f"interlock ({apart})")
        print(f"at rest         {n_over} branch pair{'' if n_over == 1 else 's'} overlapping"
              + (f" (left out of branch-branch contact){between}" if n_over else ""))
    return 0
