"""treesway: trees swaying in wind, in real time, with physically based branch motion.

The pipeline, one module a stage (each imports only what stands below it)::

    model / generate / treefile  ->  wind (noise)  ->  dynamics (aero, kernels)
    ->  leaves  ->  scene  ->  render / export / analysis (read state only)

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

from .aero import PlateCoefficients, TableCoefficients
from .dynamics import DynamicsParams, Simulator, State, rest_state
from .generate import PRESETS, TreeParams, generate_tree, preset
from .model import Materials, TreeModel, build_model, forest, without_leaves
from .notebook import Table, Video, compare, info, show
from .scene import Scene
from .validate import ParameterError, SimulationError
from .wind import WindField, WindParams

__version__ = "0.1.0"

__all__ = [
    "PRESETS", "DynamicsParams", "Materials", "ParameterError", "PlateCoefficients", "Scene", "SimulationError",
    "Simulator", "State", "Table", "TableCoefficients", "TreeModel", "TreeParams", "Video", "WindField",
    "WindParams", "build_model", "compare", "forest", "generate_tree", "info", "preset", "rest_state", "show",
    "without_leaves",
]
