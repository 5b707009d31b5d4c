"""treesway: trees swaying in wind, in real time, with physically based branch motion.

The pipeline, one package or module a stage, each importing only what stands
below it (docs/layout.md; ``tests/test_layers.py`` keeps it so)::

    trees  ->  wind  ->  dynamics  ->  contacts  ->  leaves  ->  scene
           ->  render / export / analysis (read the state, never write it)
    cli on the roof: argparse and the commands; nothing below imports it

Common jobs::

    import treesway
    scene = treesway.Scene.from_preset("paper")     # or Scene.from_file("forest.toml")
    scene.advance(1 / 30)                           # s
    clip = scene.bake(seconds=5, fps=30)            # every frame's transforms as arrays
    treesway.show(scene, seconds=4)                 # an inline video in a notebook
    treesway.info(scene)                            # counts, size, frequencies (a table)

``treesway.render.Renderer`` returns frames as arrays, ``treesway.export.save``
writes a .glb. ``import treesway`` loads no GL, plotting or glTF library (the
notebook helpers load them when they make a video).
"""

from treesway.dynamics import DynamicsParams, Simulator, State, rest_state
from treesway.dynamics.coefficients import PlateCoefficients, TableCoefficients
from treesway.model import Materials, TreeModel, build_model, forest, without_leaves
from treesway.notebook import Table, Video, compare, info, show
from treesway.scene import Scene
from treesway.trees import PRESETS, TreeParams, generate_tree, make_tree
from treesway.validate import ParameterError, SimulationError
from treesway.version import __version__
from treesway.wind import WindField, WindParams

preset = make_tree
"""The same function as :func:`treesway.trees.make_tree` (``treesway.preset("paper")``)."""

__all__ = [
    "PRESETS", "DynamicsParams", "Materials", "ParameterError", "PlateCoefficients", "Scene", "SimulationError",
    "Simulator", "State", "Table", "TableCoefficients", "TreeModel", "TreeParams", "Video", "WindField",
    "WindParams", "__version__", "build_model", "compare", "forest", "generate_tree", "info", "make_tree", "preset",
    "rest_state", "show", "without_leaves",
]
