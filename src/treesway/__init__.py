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

The names below are loaded on first use (PEP 562): ``import treesway`` itself
imports nothing heavy, so the ``treesway`` command can install its signal
handlers before numpy and numba load (``treesway.cli.main``).
"""

from __future__ import annotations

import importlib
import os

# The kernels' thread pool (numba's OpenMP layer) sleeps while it waits instead
# of spinning, unless the user chose: on a machine where other programs hold
# the cores, spinning threads take the CPU the working ones need, and two
# threads ran slower than one (benchmarks/bench_busy.py, docs/physics.md:
# 100 trees, 2 cores, two busy loops: 0.47 with spinning threads against 0.72
# on one thread; sleeping, 1.11). Read by the OpenMP runtime when numba first
# starts its threads, which is after this import.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
from typing import TYPE_CHECKING, Any

from treesway.version import __version__

if TYPE_CHECKING:
    from treesway.dynamics import DynamicsParams, Simulator, State, rest_state
    from treesway.dynamics.coefficients import PlateCoefficients, TableCoefficients
    from treesway.leaves import LeafParams
    from treesway.model import Materials, TreeModel, build_model, forest, without_leaves
    from treesway.notebook import Table, Video, compare, info, show
    from treesway.scene import Scene
    from treesway.trees import PRESETS, TreeParams, generate_tree, make_tree
    from treesway.validate import ParameterError, SimulationError
    from treesway.wind import WindField, WindParams

    preset = make_tree

_LAZY = {
    "DynamicsParams": "treesway.dynamics", "Simulator": "treesway.dynamics", "State": "treesway.dynamics",
    "rest_state": "treesway.dynamics",
    "PlateCoefficients": "treesway.dynamics.coefficients", "TableCoefficients": "treesway.dynamics.coefficients",
    "Materials": "treesway.model", "TreeModel": "treesway.model", "build_model": "treesway.model",
    "forest": "treesway.model", "without_leaves": "treesway.model",
    "LeafParams": "treesway.leaves",
    "Table": "treesway.notebook", "Video": "treesway.notebook", "compare": "treesway.notebook",
    "info": "treesway.notebook", "show": "treesway.notebook",
    "Scene": "treesway.scene",
    "PRESETS": "treesway.trees", "TreeParams": "treesway.trees", "generate_tree": "treesway.trees",
    "make_tree": "treesway.trees", "preset": "treesway.trees",
    "ParameterError": "treesway.validate", "SimulationError": "treesway.validate",
    "WindField": "treesway.wind", "WindParams": "treesway.wind",
}
"""Each public name and the module it comes from (``preset`` is ``make_tree``)."""


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'treesway' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), "make_tree" if name == "preset" else name)
    globals()[name] = value  # once: later lookups are plain attribute reads
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})


__all__ = [
    "PRESETS", "DynamicsParams", "LeafParams", "Materials", "ParameterError", "PlateCoefficients", "Scene",
    "SimulationError", "Simulator", "State", "Table", "TableCoefficients", "TreeModel", "TreeParams", "Video",
    "WindField", "WindParams", "__version__", "build_model", "compare", "forest", "generate_tree", "info",
    "make_tree", "preset", "rest_state", "show", "without_leaves",
]
