"""treesway: trees swaying in wind, in real time, with physically based branch motion.

The pipeline, one module a stage (each imports only what stands below it)::

    model / generate / treefile  ->  wind (noise)  ->  dynamics (aero, kernels)
    ->  leaves  ->  scene  ->  render / export / analysis (read state only)

``import treesway`` loads no GL, plotting or glTF library.
"""

from .aero import PlateCoefficients, TableCoefficients
from .dynamics import DynamicsParams, Simulator, State, rest_state
from .generate import PRESETS, TreeParams, generate_tree, preset
from .model import Materials, TreeModel, build_model, forest, without_leaves
from .validate import ParameterError, SimulationError
from .wind import WindField, WindParams

__version__ = "0.1.0"

__all__ = [
    "PRESETS", "DynamicsParams", "Materials", "ParameterError", "PlateCoefficients", "SimulationError", "Simulator",
    "State", "TableCoefficients", "TreeModel", "TreeParams", "WindField", "WindParams",
    "build_model", "forest", "generate_tree", "preset", "rest_state", "without_leaves",
]
