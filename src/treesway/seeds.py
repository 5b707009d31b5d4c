"""Every random stream of a simulation, derived from one seed in one place.

A scene's ``seed`` (the ``--seed`` flag) picks the wind textures, the gust
series, the spring baseline's noise and the leaves' noise. Each consumer asks
:func:`rng` for its own stream, so adding a stream never shifts another, and
the scene, the analysis and the tests cannot drift apart by copying a rule.
(Tree shapes have their own seed, the tree seed, in ``generate``.)
"""

from __future__ import annotations

import numpy as np

from . import validate

STREAMS: dict[str, int] = {
    "wind": 0x57494E44,          # turbulence textures, then the gust series (WindField)
    "wind-box": 0x4D414E4E,      # the atmospheric wind's Mann box (WindField, cached_mann_box)
    "wind-box-offsets": 0x4F464653,  # its cross-fade offsets (drawn apart: a cached box draws nothing)
    "spring-noise": 0x535052,    # the spring baseline's 1/f^beta load noise (Simulator)
    "leaves": 0x4C454146,        # leaf flutter noise (LeafMotion)
    "forest": 0x464F5245,        # forest scatter: positions, species order, tree seeds, yaw, sizes
    "leaf-tint": 0x54494E54,     # per-leaf colour variation (renderer, exporters)
}


def rng(seed: int, stream: str) -> np.random.Generator:
    """The generator of ``stream`` (one of :data:`STREAMS`) for ``seed`` (>= 0)."""
    s = validate.integer("seed", seed, min=0)
    if stream not in STREAMS:
        raise validate.ParameterError(f"random stream: got {stream!r}, expected one of {', '.join(STREAMS)}")
    return np.random.default_rng(np.random.SeedSequence([s, STREAMS[stream]]))


def wind_seed(wind_seed: int, scene_seed: int) -> int:
    """The texture seed of a scene's wind: the wind's own seed offset by the
    scene's, so ``--seed`` changes the wind and a WindParams seed still can."""
    return validate.integer("wind seed", wind_seed, min=0) + validate.integer("seed", scene_seed, min=0)
