"""A tree, its wind, its branch dynamics and its leaves, advanced in time.

This is what the renderer, the exporters and the analysis read::

    scene = Scene.create(preset="paper", method="aero", wind=WindParams(speed=5))
    scene.advance(1 / 30)                 # a frame; sub-steps inside
    scene.branch_matrices()               # (n_branch, 4, 4) float32
    scene.leaf_matrices()                 # (n_leaf, 4, 4) float32

Readers never write into ``scene.sim.state``; changing the wind or the method
means building a new Scene (``scene.with_settings(...)``), which keeps the
state where the skeleton is the same.

Leaf transforms are computed only when something reads them
(:meth:`Scene.leaf_matrices`), once per frame however often they are read.

The compiled kernels are compiled (or loaded from numba's on-disk cache) at
the first :meth:`Scene.advance` (:func:`warm_up`), all at once, so timings
taken after a warm-up are true speeds; on a terminal, a first run says so.
"""

from __future__ import annotations

import sys
import threading
import time
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import validate
from .dynamics import DynamicsParams, Simulator, State
from .generate import preset as make_preset
from .leaves import LeafMotion, LeafParams
from .model import TreeModel
from .wind import WindField, WindParams

F32 = NDArray[np.float32]


_WARM = False
_WARMING = threading.local()


def _kernels_cached() -> bool | None:
    """Whether numba's on-disk cache holds this version of every kernel a
    scene runs (None: cannot tell)."""
    from . import kernels, leaves, noise

    dispatchers: tuple[Any, ...] = (kernels.aero_frame, kernels.spring_frame, kernels.kinematics,
                                    kernels.propagate, kernels.sample_wind_many, leaves.leaf_frame,
                                    noise.sample_noise_bank)
    try:
        return all(bool(d._cache._cache_file._load_index()) for d in dispatchers)  # numba's cache index
    except Exception:  # another numba's internals
        return None


def warm_up(force: bool = False) -> float:
    """Compile every kernel a scene runs (or load it from numba's on-disk
    cache) by stepping a tiny forest of two two-branch trees once with each
    method and computing its leaves; once per process. On a terminal (stderr
    a tty), says "compiling kernels (first run only)" when the cache lacks
    them (when that cannot be told: when it takes more than 3 s). Returns the
    seconds it took (0 when already warm)."""
    global _WARM
    if (_WARM and not force) or getattr(_WARMING, "active", False):
        return 0.0
    from .model import build_model, forest

    t0 = time.perf_counter()
    timer = None
    if sys.stderr.isatty():
        def say() -> None:
            print("compiling kernels (first run only) ...", file=sys.stderr, flush=True)

        cached = _kernels_cached()
        if cached is False:
            say()
        elif cached is None:
            timer = threading.Timer(3.0, say)
            timer.daemon = True
            timer.start()
    _WARMING.active = True
    try:
        twig = build_model(np.array([-1, 0]), np.array([[0.0, 0, 0], [0, 0.5, 0]]),
                           np.array([[0.0, 1, 0], [0.3, 1, 0]]), np.array([0.5, 0.3]), np.array([0.01, 0.005]),
                           plane_branch=np.array([1]), plane_area=np.array([0.05]),
                           plane_normal=np.array([[0.0, 1, 0]]), leaf_branch=np.array([1]),
                           leaf_offset=np.zeros((1, 3)), leaf_rot=np.eye(3)[None], leaf_length=np.array([0.1]),
                           leaf_width=np.array([0.05]))
        pair = forest([twig, twig], np.array([[0.0, 0, 0], [3.0, 0, 0]]))
        for method in ("aero", "spring"):
            scene = Scene(pair, dynamics=DynamicsParams(method=method))
            scene.advance(1 / 30)
            scene.leaf_matrices()
    finally:
        _WARMING.active = False
        if timer is not None:
            timer.cancel()
    _WARM = True
    return time.perf_counter() - t0


class Scene:
    """Attributes: ``model``, ``wind`` (:class:`WindField`), ``sim``
    (:class:`Simulator`), ``leaves`` (:class:`LeafMotion`), ``seed``."""

    def __init__(self, model: TreeModel, wind: WindParams | None = None,
                 dynamics: DynamicsParams | None = None, leaves: LeafParams | None = None,
                 seed: int = 0, state: State | None = None):
        self.seed = validate.integer("seed", seed, min=0)
        self.model = model
        wp = wind or WindParams()
        self.wind = WindField(replace(wp, seed=wp.seed + self.seed))
        self.sim = Simulator(model, self.wind, dynamics, seed=self.seed, state=state)
        self.leaves = LeafMotion(model, leaves, seed=self.seed)
        self._leaf_buf = np.empty((model.n_leaf, 4, 4), np.float32)
        self._leaf_key: tuple | None = None

    @classmethod
    def create(cls, preset: str = "paper", method: str = "aero", wind: WindParams | None = None,
               seed: int = 0, tree_seed: int = 0, **dynamics) -> Scene:
        model = make_preset(preset, seed=tree_seed)
        return cls(model, wind, DynamicsParams(method=method, **dynamics), seed=seed)

    @property
    def state(self) -> State:
        return self.sim.state

    @property
    def time(self) -> float:
        return self.sim.state.time

    def advance(self, dt: float) -> None:
        """Advance by one frame step ``dt`` s (the first call in a process
        compiles the kernels first, visibly: :func:`warm_up`)."""
        if not _WARM:
            warm_up()
        self.sim.step(dt)

    def branch_matrices(self) -> F32:
        """(n_branch, 4, 4) float32 world-from-branch-local transforms."""
        return self.sim.state.matrices()

    def leaf_matrices(self, out: F32 | None = None) -> F32:
        """(n_leaf, 4, 4) float32 world transforms of the leaves at the current
        time, computed on first read after each frame (into ``out`` when given,
        else into a buffer the Scene reuses: copy it to keep it)."""
        st = self.sim.state
        key = (st.time, st.n_steps)
        if out is not None:
            if self._leaf_key == key:
                out[...] = self._leaf_buf
                return out
            return self.leaves.matrices(st.time, st.rot, st.pos, st.wind_at, out=out)
        if self._leaf_key != key:
            self.leaves.matrices(st.time, st.rot, st.pos, st.wind_at, out=self._leaf_buf)
            self._leaf_key = key
        return self._leaf_buf

    def leaf_angles(self) -> NDArray[np.float64]:
        """(n_leaf, 3) flutter angles (theta_X, theta_Y, theta_R), radians."""
        st = self.sim.state
        return self.leaves.angles(st.time, st.wind_at).copy()

    def with_settings(self, wind: WindParams | None = None, dynamics: DynamicsParams | None = None,
                      leaves: LeafParams | None = None) -> Scene:
        """A new Scene with other settings, continuing from this state."""
        return Scene(self.model, wind or replace(self.wind.params, seed=self.wind.params.seed - self.seed),
                     dynamics or self.sim.params, leaves or self.leaves.params, seed=self.seed,
                     state=self.sim.state)
