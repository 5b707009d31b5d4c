"""A tree, its wind, its branch dynamics and its leaves, advanced in time.

This is what the renderer, the exporters and the analysis read::

    scene = Scene.from_preset("paper", method="aero", wind=WindParams(speed=5))
    scene = Scene.from_file("examples/forest.toml")      # a scene file (or a tree file)
    scene.advance(1 / 30)                 # a frame; sub-steps inside
    scene.branch_matrices()               # (n_branch, 4, 4) float32
    scene.leaf_matrices()                 # (n_leaf, 4, 4) float32
    clip = scene.bake(seconds=10, fps=30) # every frame's transforms as arrays

Readers never write into ``scene.sim.state``. ``scene.wind = WindParams(...)``
(or a wind's name) changes the wind in place, the state kept; changing the
method means building a new Scene (``scene.with_settings(...)``), which keeps
the state where the skeleton is the same.

Leaf transforms are computed only when something reads them
(:meth:`Scene.leaf_matrices`), once per frame however often they are read.

The compiled kernels are compiled (or loaded from numba's on-disk cache) at
the first :meth:`Scene.advance` (and the leaf kernels at the first
:meth:`Scene.leaf_matrices`), those a scene of its kind runs at once
(:func:`warm_up`), so timings taken after a warm-up are true speeds; a
first run says so on stderr, once per process, terminal or not.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from dataclasses import fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from treesway import validate
from treesway.dynamics import DynamicsParams, Simulator, State
from treesway.dynamics.params import MODELS, default_model, params_for
from treesway.dynamics.state import check_state
from treesway.leaves import LeafMotion, LeafParams
from treesway.model import TreeModel
from treesway.trees.presets import make_tree
from treesway.validate import ParameterError
from treesway.wind import WindField, WindParams

if TYPE_CHECKING:
    from treesway.scene.clip import Clip

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]


_WARMED: set[str] = set()
_WARMING = threading.local()
_SAID: list[bool] = [False]  # the compile line, once per process

COMPILE_S = {"aero-tree": 20, "aero-forest": 85, "spring-tree": 35, "spring-forest": 80, "leaves": 5,
             "full-tree": 20, "full-forest": 85, "lod": 10}
"""Seconds a first run takes to compile each group of kernels (numba, an
empty cache), each group alone, measured on a 2-core VM under load (load
average 4-6; on a quiet machine about half): the estimate the compile line
states. The ``full`` groups were not timed apart: the aero groups' figures;
``lod`` (the motion LOD's pose pass) is a guess."""


def _parts(method: str, n_tree: int, leaves: bool, model: str | None = None, lod: bool = False) -> list[str]:
    """The groups of kernels a scene of this method, model and size runs
    (``lod``: with reduced skeletons, motion LOD)."""
    model = default_model(method) if model is None else model
    kind = "full" if method == "aero" and model == "full" else method
    out = [f"{kind}-{'forest' if n_tree > 1 else 'tree'}"]
    if leaves:
        out.append("leaves")
    if lod:
        out.append("lod")
    return out


def canopy_height(model: TreeModel) -> float:
    """The canopy height the atmospheric wind takes for ``model``: the mean over
    its trees of each tree's height (its highest branch tip above its base), m,
    at least 0.5 m."""
    return canopy_of(tree_tops(model))


def tree_tops(model: TreeModel) -> NDArray[np.float64]:
    """(n_tree,) each tree's height: its highest branch tip above its base, m (at least 0)."""
    tips = model.branch_tip[:, 1] - model.tree_position[model.branch_tree, 1]
    top = np.full(model.n_tree, 0.0)
    np.maximum.at(top, model.branch_tree, tips)
    return top


def canopy_of(tops: NDArray[np.float64]) -> float:
    """The canopy height of trees of heights ``tops`` (:func:`tree_tops`): their mean, 0.5-200 m."""
    return float(min(max(np.asarray(tops, np.float64).mean(), 0.5), 200.0))


def _dispatchers(part: str) -> tuple[Any, ...]:
    from treesway import contacts, leaves, noise
    from treesway.dynamics import kernels

    # the dispatchers warm_up compiles (a kernel that only runs inside another,
    # kernels.propagate in spring_frame, or that the warm-up never calls,
    # kernels.sample_wind_many, has no cache entry of its own: never in here)
    common: tuple[Any, ...] = (kernels.kinematics,)
    tree = (contacts._contact_pass, contacts._grid_pairs)
    forest = (contacts._forest_resolve, contacts._between_pass, contacts._between_query)
    return common + {
        "aero-tree": (kernels.aero_tree, *tree),
        "aero-forest": (kernels.aero_frame, kernels.aero_tree, *forest),
        "full-tree": (kernels.articulated_factors, kernels.full_tree, *tree),
        "full-forest": (kernels.articulated_factors, kernels.full_frame, kernels.full_tree, *forest),
        "spring-tree": (kernels.spring_frame, noise.sample_noise_bank, *tree),
        "spring-forest": (kernels.spring_frame, noise.sample_noise_bank, *forest),
        "leaves": (leaves.leaf_frame, leaves.leaf_angles_frame, leaves.branch_gain, leaves.branch_across),
        "lod": (kernels.expand_pose, kernels.ride_tips),
    }[part]


def _kernels_cached(parts: list[str]) -> bool | None:
    """Whether numba's on-disk cache holds this version of every kernel of
    ``parts`` (None: cannot tell; :func:`treesway.progress.kernels_cached`)."""
    from treesway.progress import kernels_cached

    return kernels_cached(d for part in parts for d in _dispatchers(part))


def warm_up(method: str = "aero", n_tree: int = 1, leaves: bool = True, model: str | None = None,
            lod: bool = False) -> float:
    """Compile the kernels a scene of ``method`` and ``model`` (the aero
    method's mechanics, :class:`~treesway.dynamics.DynamicsParams`; default
    the method's own: ``full`` for aero) with ``n_tree`` trees runs
    (and the leaf kernels if ``leaves``), or load them from numba's on-disk
    cache, by stepping a tiny scene of as many trees once; each group once
    per process. When the cache lacks them it says so on stderr, terminal or
    not, once per process: ``compiling kernels, once, about N s ...`` (N from
    :data:`COMPILE_S`); when that cannot be told, the same line once it has
    taken 3 s. Returns the seconds it took (0 when already warm)."""
    parts = [x for x in _parts(method, n_tree, leaves, model, lod) if x not in _WARMED]
    if not parts or getattr(_WARMING, "active", False):
        return 0.0
    from treesway.model import build_model, forest

    t0 = time.perf_counter()
    timer = None
    if not _SAID[0]:
        cached = _kernels_cached(parts)
        if cached is False:
            _say_compiling(parts)
        elif cached is None:
            timer = threading.Timer(3.0, _say_compiling, (parts,))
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
        tiny = twig if n_tree == 1 else forest([twig, twig], np.array([[0.0, 0, 0], [3.0, 0, 0]]))
        # leaves that turn from the wind, so that their kernel (branch_across) is compiled too
        scene = Scene(tiny, dynamics=DynamicsParams(method=method, model=model), leaves=LeafParams(tilt_deg=30.0),
                      motion_lod=True if lod else None, lod_levels=1)
        scene.advance(1 / 30)
        if lod:
            scene.tips(np.arange(tiny.n_branch))  # the reduced trees' tips (ride_tips)
        if leaves:
            scene.leaf_matrices()
            scene.leaf_angles()  # float64, and float32 as the bake records them
            scene.leaf_angles(out=np.empty((tiny.n_leaf, 3), np.float32))
    finally:
        _WARMING.active = False
        if timer is not None:
            timer.cancel()
    _WARMED.update(parts)
    return time.perf_counter() - t0


def note_compiling(method: str = "aero", n_tree: int = 1, leaves: bool = True) -> bool:
    """Say the compile line of :func:`warm_up` (once per process) when numba's
    cache lacks the kernels a scene of ``method`` with ``n_tree`` trees runs,
    without compiling them here: for work that compiles them in other
    processes (the workers of a distributed bake). Returns whether it is a
    first run (the cache lacks them)."""
    parts = _parts(method, n_tree, leaves)
    cold = _kernels_cached(parts) is False
    if cold:
        _say_compiling(parts)
    return cold


def compile_wait_s(method: str = "aero", n_tree: int = 1, leaves: bool = True, model: str | None = None) -> int:
    """About how long the first step of a scene of ``method`` and ``model``
    with ``n_tree`` trees waits for numba to compile its kernels, s (0: numba's
    on-disk cache holds them, or they ran in this process already), for a
    program that wants to say so first (the viewer's M key)."""
    parts = _parts(method, n_tree, leaves, model)
    return 0 if _kernels_cached(parts) is not False else _compile_s(parts)


def _compile_s(parts: list[str]) -> int:
    """Seconds the kernel groups ``parts`` take to compile (:data:`COMPILE_S`)."""
    return int(sum(COMPILE_S.get(p, 20) for p in parts))


def compile_line(parts: list[str]) -> str:
    """The line a first run prints while it compiles the kernel groups ``parts``."""
    n = _compile_s(parts)
    return (f"compiling kernels, once, about {n} s on 2 cores (numba; later runs load them from its on-disk "
            "cache in about a second) ...")


def _say_compiling(parts: list[str]) -> None:
    if _SAID[0]:
        return
    _SAID[0] = True
    from treesway.progress import note

    note(compile_line(parts))


def _tips_out(out: Any, k: int) -> None:
    """Refuse an ``out`` of :meth:`Scene.tips` that is not a C-contiguous (k, 3) float64 array."""
    if out is not None and not (isinstance(out, np.ndarray) and out.dtype == np.float64
                                and out.shape == (k, 3) and out.flags.c_contiguous):
        raise ParameterError(f"out: expected a C-contiguous float64 array of shape ({k}, 3), got "
                             f"{getattr(out, 'dtype', type(out).__name__)} {getattr(out, 'shape', '')}")


class Scene:
    """A tree (or forest), its wind, its branch dynamics and its leaves.

    Build one with :meth:`from_preset`, :meth:`from_file` or from a
    :class:`~treesway.model.TreeModel` directly; :meth:`advance` steps it;
    the renderer (:class:`treesway.render.Renderer`), the exporters
    (:func:`treesway.export.save <treesway.export.api.save>`) and :meth:`bake` read it.

    Args:
        model: the tree (or forest, see :func:`treesway.model.forest`), or the
            name of a preset (``"small"``: its first individual).
        wind: the wind, or the name of a Beaufort wind
            (:func:`treesway.wind.named_wind`: ``"storm"``). Default
            ``WindParams()`` (the paper's: 3.8 m/s toward +X, turbulence
            2.2 m/s, beta 3).
        dynamics: the branch dynamics. Default ``DynamicsParams()`` (the
            aerodynamic method in the ``full`` model: whole-tree dynamics, the
            trunk sways; ``DynamicsParams(model="paper")`` is the paper's).
        leaves: the leaf flutter. Default ``LeafParams()``.
        seed: seed of the wind textures and every noise (>= 0). Default 0.
        state: start from this state (it is used, not copied). Default: at rest.
        motion_lod: which trees step a reduced skeleton (motion level of
            detail, :mod:`treesway.trees.lod`): ``True`` every tree, or one
            bool per tree; their last ``lod_levels`` twig generations ride
            rigidly on the branches they grow on, their leaves, planes and
            wood lumped there. Default None (every tree in full).
        lod_levels: twig generations a reduced tree drops, 1-8. Default 2
            (the paper tree: 388 of its 1160 branches stay; its first five
            modes move by 0.4 % at most).

    Raises:
        TypeError: an argument of the wrong type (naming it and the type expected).
        ParameterError: an unknown preset or wind name, or a value out of range.

    Attributes:
        model: the :class:`~treesway.model.TreeModel`.
        wind: the :class:`~treesway.wind.WindField`; assign a ``WindParams``
            or a wind's name to change it (the state kept).
        sim: the :class:`~treesway.dynamics.Simulator` (its ``state`` is what
            changes; readers never write it). With ``motion_lod`` it steps
            the reduced model (``sim.model``) and :attr:`state` is the full
            model's, posed from it.
        lod: the :class:`~treesway.trees.lod.Reduced` skeleton the simulator
            steps, None when every tree is in full.
        leaves: the :class:`~treesway.leaves.LeafMotion`.
        seed: the seed.
        camera: the camera a scene file names (``[camera] preset``), which the
            renderer uses when given none; None otherwise.
    """

    def __init__(self, model: TreeModel | str, wind: WindParams | str | None = None,
                 dynamics: DynamicsParams | None = None, leaves: LeafParams | None = None,
                 seed: int = 0, state: State | None = None, motion_lod: bool | Any = None, lod_levels: int = 2):
        self.seed = validate.integer("seed", seed, min=0, max=validate.MAX_SEED)
        model = _model_arg(model)
        wp = _wind_arg(wind) or WindParams()
        if dynamics is not None and not isinstance(dynamics, DynamicsParams):
            hint = ""
            if isinstance(dynamics, str):  # a model's name or a method's: say which parameter takes it
                hint = f"; for the {'model' if dynamics in MODELS else 'method'}, {params_for(dynamics)}"
            raise TypeError(f"dynamics: expected a DynamicsParams or None, got {_type_of(dynamics)}{hint}")
        _leaves_arg(leaves)
        self.model = model
        self._wind = self._field(wp)
        self._full: State | None = None
        self._full_out = False  # motion LOD: the full state may have been handed out (see advance)
        self._stale = False  # motion LOD: the full state is posed from the simulator's when next read
        self._fade: Any = None  # a dynamics.lod.Fade while the twigs of a tree just reduced ease to rest
        self._install(dynamics, state, motion_lod, lod_levels)
        self.leaves = LeafMotion(model, leaves, seed=self.seed)
        self.camera: str | None = None
        self._leaf_buf: F32 | None = None  # (n_leaf, 4, 4), made at the first leaf_matrices (64 bytes a leaf)
        self._leaf_key: tuple | None = None

    def _install(self, dynamics: DynamicsParams | None, state: State | None, trees: Any, levels: int,
                 blend_s: float = 0.0) -> None:
        """The simulator, on the model or (``trees``, see ``motion_lod``) its
        reduced skeleton, from the full state ``state`` (None: at rest); the
        twigs it prunes that are bent in ``state`` ease to rest over
        ``blend_s`` s (:class:`~treesway.dynamics.lod.Fade`; 0: at once)."""
        if state is not None:  # (the full model's state, before a reduced simulator takes part of it)
            check_state(state, self.model)
        self._leaf_key = None  # the leaves' pose is worked out again
        self.lod, self._expander = _motion_lod(self.model, trees, levels, dynamics)
        if self._expander is not None:
            d = (dynamics or DynamicsParams()).validated()
            warm_up(d.method, self.model.n_tree, leaves=False, model=d.model, lod=True)
        self._fade = None
        if self._expander is None:
            self.sim = Simulator(self.model, self._wind, dynamics, seed=self.seed, state=state)
            self._full = None
            return
        from treesway.dynamics.lod import Fade

        # the full state's force_ext is read at each advance once anyone outside may hold it (a pull sets it):
        # one given here, or one read from ``state``; a fresh one nobody has seen has none (a forest's scan
        # of it, 59 MB at 1,000 trees, took 2-3 ms a frame)
        self._full_out = state is not None
        red = None if state is None else self._expander.reduce_state(state)
        self.sim = Simulator(self._expander.reduced.model, self._wind, dynamics, seed=self.seed, state=red)
        self._full = state if state is not None else self._expander.full_state(self.sim.state)
        self._fade = Fade.at_switch(self._full, self._expander.pruned, blend_s)
        self._expander.rest_pruned(self._full)
        self._expand()

    def _expand(self) -> None:
        """Pose the full state from the simulator's (motion LOD), the fading
        twigs bent as the fade has them now."""
        assert self._expander is not None and self._full is not None
        if self._fade is not None and not self._fade.apply(self._full, self.sim.state.time):
            self._fade = None
        self._expander.expand(self.sim.state, self._full)
        self._stale = False

    def set_motion_lod(self, trees: Any, levels: int = 2, blend_s: float | None = None) -> None:
        """Step the trees marked in ``trees`` (``True``: all; one bool per
        tree; None or False: none) on their reduced skeletons from now on, the
        others in full (see ``motion_lod``), going on from the pose now: a
        tree that comes back to full starts with its twigs where the reduced
        tree had them (at rest on their branches, or as far as their fade
        had eased them); a tree that is reduced eases its pruned twigs' own
        bend to rest over ``blend_s`` s (default
        :data:`treesway.dynamics.lod.BLEND_S`, 0.5 s; 0: at once), so that
        neither switch makes a twig jump. The fade is display only: the
        reduced trees step as without it. Rebuilds the simulator (about as
        long as building the scene's); a no-op when the marks and levels are
        as they are."""
        from treesway.dynamics.lod import BLEND_S

        mask = _lod_mask(self.model, trees)
        levels = validate.integer("lod_levels", levels, min=1, max=8)
        blend_s = BLEND_S if blend_s is None else validate.number("blend_s", blend_s, min=0.0, max=60.0, unit="s")
        if self.lod is None:
            if mask is None or not mask.any():
                return
        elif mask is not None and np.array_equal(mask, self.lod.trees) and self.lod.levels == levels:
            return
        # the full state goes on; whoever may have held it before still may (in full: the simulator's)
        seen = self._full is None or self._full_out
        self._install(self.sim.params, self._posed(), mask, levels, blend_s)
        if self._full is not None:
            self._full_out = seen

    @classmethod
    def from_preset(cls, preset: str = "paper", method: str = "aero", wind: WindParams | None = None,
                    seed: int = 0, tree_seed: int = 0, *, leaves: LeafParams | None = None,
                    planes_per_cluster: int = 1, **dynamics: Any) -> Scene:
        """A scene of one preset tree at the origin.

        Args:
            preset: a name of ``treesway.PRESETS`` (``paper``: the paper's 10 m
                tree, 1160 branches and 16,380 leaves; ``small``: 31 branches).
                Default ``paper``.
            method: ``"aero"`` (the paper's) or ``"spring"`` (the baseline).
                Default ``aero`` (in the ``full`` model unless ``model="paper"``
                is given among ``dynamics``).
            wind: the wind. Default ``WindParams()`` (the paper's).
            seed: seed of the wind and every noise (>= 0). Default 0.
            tree_seed: which individual of the preset (>= 0). Default 0.
            leaves: the leaf flutter. Default ``LeafParams()``.
            planes_per_cluster: leaf-cluster planes per terminal branch, 1-30.
                Default 1 (the paper).
            **dynamics: other :class:`~treesway.dynamics.DynamicsParams` fields,
                e.g. ``model="paper"`` for the paper's model (trunk held),
                ``fix_roots=True`` to hold the trunk in ``full``.

        Raises:
            ParameterError: an unknown preset, method or dynamics field.
        """
        model = make_tree(preset, seed=tree_seed, planes_per_cluster=planes_per_cluster)
        return cls(model, wind, _dynamics(method, dynamics), leaves=leaves, seed=seed)

    @classmethod
    def create(cls, preset: str = "paper", method: str = "aero", wind: WindParams | None = None,
               seed: int = 0, tree_seed: int = 0, **dynamics: Any) -> Scene:
        """The same as :meth:`from_preset` (kept for existing code)."""
        return cls.from_preset(preset, method, wind, seed, tree_seed, **dynamics)

    @classmethod
    def from_file(cls, path: str | os.PathLike, *, method: str | None = None, wind: WindParams | None = None,
                  seed: int | None = None, leaves: LeafParams | None = None, progress: bool = False) -> Scene:
        """A scene from a scene file (``.toml``) or a tree file (any other name).

        A scene file (``docs/scene-format.md``) names its trees or forest, its
        wind, dynamics, seed and camera; its trees are grown and placed as
        :func:`treesway.scene.file.build_forest` does, and those marked
        ``lod = true`` step reduced skeletons (``motion_lod``;
        ``scene.set_motion_lod(None)`` steps them in full). A tree file
        (``docs/tree-format.md``: ``.json`` or ``.npz``) is one tree, simulated
        in the paper's wind unless ``wind`` is given.

        Args:
            path: the file.
            method: ``"aero"`` or ``"spring"``, over the file's
                ``[dynamics] method``. Default: the file's, else ``aero``.
            wind: this wind (a ``WindParams`` or the name of a Beaufort wind,
                ``"storm"``) instead of the file's ``[wind]``. Default: the
                file's (a tree file: ``WindParams()``).
            seed: this seed instead of the file's ``seed``. Default: the
                file's, else 0.
            leaves: the leaf flutter. Default ``LeafParams()``.
            progress: show a progress bar while a forest grows. Default False.

        Raises:
            ParameterError: a missing or malformed file, naming the key.
            TypeError: ``wind`` or ``leaves`` of the wrong type.
        """
        wind = _wind_arg(wind)
        _leaves_arg(leaves)
        p = Path(path).expanduser()
        if p.suffix.lower() != ".toml":
            from treesway.trees.treefile import load_tree

            try:
                model = load_tree(p)
            except ParameterError as e:  # say which argument gave the file
                raise ParameterError(f"path: {e}") from None
            return cls(model, wind, _dynamics(method or "aero", {}), leaves=leaves,
                       seed=0 if seed is None else seed)
        from treesway.scene.file import build_forest, load_scene

        spec = load_scene(p, name="path")
        model = build_forest(spec, progress=progress)
        dyn = _dynamics(method or spec.dynamics.get("method", "aero"), spec.dynamics_fields())
        marks = spec.lod_marks()
        scene = cls(model, wind or spec.wind_params(), dyn, leaves=leaves, seed=spec.seed if seed is None else seed,
                    motion_lod=list(marks) if any(marks) else None)
        scene.camera = spec.camera
        return scene

    def _field(self, wp: WindParams) -> WindField:
        """The WindField of ``wp`` in this scene: its canopy height (default
        this model's) and its seed offset by the scene's (``seed_offset``)."""
        if wp.canopy_height_m is None:
            wp = replace(wp, canopy_height_m=canopy_height(self.model))
        return WindField(wp, seed_offset=self.seed)

    @property
    def wind(self) -> WindField:
        """The :class:`~treesway.wind.WindField` the simulator steps in.

        Assign a :class:`~treesway.wind.WindParams` or a wind's name
        (``scene.wind = WindParams(speed=12)``, ``scene.wind = "storm"``), or
        another scene's ``wind`` (that very field), to
        change the wind from the next :meth:`advance` on: the simulator is
        rebuilt around the new wind and keeps the state (the branches sway on
        from where they are). The scene's seed still offsets the wind's, as
        when the scene was built; an independent scene in another wind is
        :meth:`copy` ``(wind=...)``. ``scene.wind.params`` are the
        parameters given (their seed without the scene's, which the field
        keeps apart: ``seed_offset``), so they can be given back:
        ``scene.wind = replace(scene.wind.params, speed=12)`` blows the same
        turbulence at another speed."""
        return self._wind

    @wind.setter
    def wind(self, wind: WindParams | str | WindField) -> None:
        if isinstance(wind, WindField):  # another scene's wind, as it blows there
            field = wind
        elif isinstance(wind, (WindParams, str)):
            field = self._field(_wind_arg(wind) or WindParams())
        else:
            got = "None" if wind is None else _type_of(wind)
            raise TypeError(f"wind: expected a WindParams, a wind name (such as 'storm') or another scene's wind, "
                            f"got {got}")
        self.sim = Simulator(self.sim.model, field, self.sim.params, seed=self.seed, state=self.sim.state)
        self._wind = field

    @property
    def state(self) -> State:
        """The current :class:`~treesway.dynamics.State` of :attr:`model` (read
        it, never write it; ``force_ext`` excepted, which a pull sets): the
        simulator's, or with ``motion_lod`` the full model's posed from it
        when it is read (a frame that nobody reads is not posed: with motion
        LOD, read ``scene.state`` again after each :meth:`advance` rather
        than keep the object from before it)."""
        if self._full is not None:
            self._full_out = True  # whoever has it may set its force_ext (a pull): advance reads it from now on
        return self._posed()

    def _posed(self) -> State:
        """:attr:`state` for the scene's own use (it does not count as handed out)."""
        if self._full is None:
            return self.sim.state
        if self._stale:
            self._expand()
        return self._full

    def tips(self, rows: NDArray, out: F64 | None = None) -> F64:
        """(k, 3) where the tips of the branches ``rows`` (indices into
        :attr:`model`) are now, m: ``state.tip[rows]``. With ``motion_lod`` a
        pruned twig's tip comes from the kept branch it rides on (its rest
        offset in that branch's frame, turned and moved with it: what
        :attr:`state` would pose, to rounding, about 1e-14 m), without posing
        the whole full state -- what ``simulate`` reads every frame. While a
        just-reduced tree's twigs still fade to rest, the full state's.
        ``rows``: branch indices (1-D integers, numpy's negative indices
        included) or an (n_branch,) bool mask. ``out``: a C-contiguous (k, 3)
        float64 array to write them into (returned), instead of a new one."""
        rows = self._rows_arg(rows)
        _tips_out(out, len(rows))
        return self._tips_now(rows, out, lambda ex: ex.ride_for(rows))

    def tip_reader(self, rows: NDArray) -> Callable[..., F64]:
        """A function ``read(out=None)`` that gives :meth:`tips` ``(rows, out)``
        now, with ``rows`` checked (and copied) once: for a loop that reads
        the same tips every frame (``simulate``'s statistics: checking and
        comparing a forest's 1.2 M rows took 2-3 ms a frame). Changing
        ``rows`` afterwards does not change what it reads; it follows the
        scene through a change of motion LOD."""
        rows = np.array(self._rows_arg(rows), np.int64)  # a copy of its own
        rows.setflags(write=False)
        ride: list[Any] = [None, None]  # the expander the offsets below were made for, and the offsets

        def offsets(ex) -> tuple:
            if ride[0] is not ex:  # the first read, or the motion LOD was chosen again
                ride[:] = [ex, ex.ride_of(rows)]
            return ride[1]

        def read(out: F64 | None = None) -> F64:
            _tips_out(out, len(rows))
            if self._expander is None:
                ride[:] = [None, None]  # (no expander kept alive after the scene went back to full)
            return self._tips_now(rows, out, offsets)

        return read

    def _tips_now(self, rows: NDArray, out: F64 | None, offsets: Callable[[Any], tuple]) -> F64:
        """:meth:`tips` of checked ``rows``: the state's, or with motion LOD
        (no fade running) from the kept branches, with ``offsets(expander)``
        giving the rows' :meth:`~treesway.dynamics.lod.Expander.ride_of`."""
        ex = self._expander
        if self._full is None or self._fade is not None or ex is None:
            if out is None:
                return self._posed().tip[rows]
            np.take(self._posed().tip, rows, axis=0, out=out)
            return out
        return ex.ride_tips(self.sim.state, offsets(ex), out)

    def _rows_arg(self, rows: NDArray) -> NDArray:
        """Branch indices (1-D integers) or an (n_branch,) bool mask as indices, checked."""
        rows = np.asarray(rows)
        n = self.model.n_branch
        if rows.dtype == np.bool_ and rows.shape == (n,):
            return np.flatnonzero(rows)
        if rows.ndim != 1 or not np.issubdtype(rows.dtype, np.integer):
            raise ParameterError(f"rows: expected a 1-D array of branch indices or an ({n},) bool mask, got "
                                 f"{rows.dtype} of shape {rows.shape}")
        if rows.size and (int(rows.min()) < -n or int(rows.max()) >= n):
            raise ParameterError(f"rows: indices must lie in -{n}..{n - 1} (the model's branches), got "
                                 f"{int(rows.min())}..{int(rows.max())}")
        return rows

    @property
    def time(self) -> float:
        """Simulated time, s."""
        return self.sim.state.time

    def advance(self, dt: float) -> None:
        """Advance by one frame step ``dt`` s: > 0 and at most
        :data:`treesway.validate.MAX_STEP_S` (1 s; call it again for longer);
        ParameterError otherwise, before any work. The simulator takes stable
        sub-steps inside (at most 1000 a frame for each tree). The first call in a process compiles
        the kernels first, visibly (:func:`warm_up`)."""
        dt = validate.number("dt", dt, min=0.0, min_inclusive=False, max=validate.MAX_STEP_S, unit="s")
        warm_up(self.sim.method, self.model.n_tree, leaves=False, model=self.sim.params.model,
                lod=self._expander is not None)
        if self._expander is None:
            self.sim.step(dt)
            return
        assert self._full is not None
        self._expander.push_forces(self._full, self.sim.state, full_seen=self._full_out)
        self.sim.step(dt)
        self._stale = True

    def branch_matrices(self) -> F32:
        """(n_branch, 4, 4) float32 world-from-branch-local transforms (column
        vectors; a branch's base at its local origin, its axis along local +Y), m."""
        return self._posed().matrices()

    def leaf_matrices(self, out: F32 | None = None) -> F32:
        """(n_leaf, 4, 4) float32 world transforms of the leaves at the current
        time, computed on first read after each frame (into ``out`` when given,
        else into a buffer the Scene reuses: copy it to keep it)."""
        warm_up(self.sim.method, self.model.n_tree, leaves=True, model=self.sim.params.model)
        st = self._posed()
        key = (st.time, st.n_steps)
        if out is not None:
            if self._leaf_key == key and self._leaf_buf is not None:
                out[...] = self._leaf_buf
                return out
            return self.leaves.matrices(st.time, st.rot, st.pos, st.wind_at, out=out)
        if self._leaf_buf is None:
            self._leaf_buf = np.empty((self.model.n_leaf, 4, 4), np.float32)
        if self._leaf_key != key:
            self.leaves.matrices(st.time, st.rot, st.pos, st.wind_at, out=self._leaf_buf)
            self._leaf_key = key
        return self._leaf_buf

    def leaf_angles(self, out: NDArray | None = None) -> NDArray:
        """(n_leaf, 3) flutter angles (theta_X, theta_Y, theta_R) at the current
        time, radians: a new float64 array, or into ``out`` (float32 or
        float64, C-contiguous) when given."""
        warm_up(self.sim.method, self.model.n_tree, leaves=True, model=self.sim.params.model)
        st = self._posed()
        if out is None:
            return self.leaves.angles(st.time, st.wind_at, rot=st.rot).copy()
        return self.leaves.angles(st.time, st.wind_at, out=out, rot=st.rot)

    def bake(self, seconds: float, fps: float = 30.0, *, warmup_s: float = 0.0, leaves: bool = False) -> Clip:
        """Step this scene in place and record every frame's transforms.

        The scene is advanced, not copied: it is left at the clip's last
        frame, ``warmup_s + seconds`` later (``scene.time``), and a second
        ``bake`` (or :func:`treesway.show`, or ``save``) continues from there.
        To keep the scene where it is, bake a copy: ``scene.copy().bake(...)``.

        Args:
            seconds: clip length, s of simulated time (> 0).
            fps: frames per second, 1/s (0-1000); the scene advances ``1 / fps``
                s a frame (stable sub-steps inside). Default 30.
            warmup_s: simulated time before the first frame, s (>= 0), so the
                clip starts in steady sway rather than where the scene is now.
                Default 0.
            leaves: also record every leaf's transform (64 bytes per leaf and
                frame: about 1 MB a frame for the ``paper`` tree). Default False.

        Returns:
            a :class:`~treesway.scene.clip.Clip` of ``round(seconds * fps) + 1``
            frames: ``branch_matrices`` (F, n_branch, 4, 4) float32, ``tips``
            (F, n_branch, 3) m, ``times`` (F,) s and, with ``leaves``,
            ``leaf_matrices`` (F, n_leaf, 4, 4) float32.
        """
        from treesway.scene.clip import record

        return record(self, seconds, fps, warmup_s=warmup_s, leaves=leaves)

    def with_settings(self, wind: WindParams | None = None, dynamics: DynamicsParams | None = None,
                      leaves: LeafParams | None = None) -> Scene:
        """A new Scene with other settings, continuing from this state (the
        state is handed over, not copied: keep stepping the new scene only)."""
        return self._rebuilt(wind, dynamics, leaves, self.state)

    def copy(self, wind: WindParams | None = None, dynamics: DynamicsParams | None = None,
             leaves: LeafParams | None = None, model: TreeModel | None = None) -> Scene:
        """An independent Scene at a copy of this state, with other settings
        where given (both scenes can then be stepped, e.g. to compare methods).

        Args:
            wind: another wind. Default this scene's.
            dynamics: other dynamics. Default this scene's.
            leaves: another leaf flutter. Default this scene's.
            model: another model with the same branches, e.g.
                ``without_leaves(scene.model)`` (or a preset's name, as
                :class:`Scene` takes). Default this scene's.
        """
        if model is not None:
            model = _model_arg(model)
        if model is not None and model.n_branch != self.model.n_branch:
            raise ParameterError(f"copy: model {model.name!r} has {model.n_branch} branches, expected the "
                                 f"{self.model.n_branch} of {self.model.name!r}")
        return self._rebuilt(wind, dynamics, leaves, self._posed().copy(), model)

    def _rebuilt(self, wind: WindParams | None, dynamics: DynamicsParams | None, leaves: LeafParams | None,
                 state: State, model: TreeModel | None = None) -> Scene:
        lod = None if self.lod is None else self.lod.trees
        scene = Scene(model or self.model, wind or self.wind.params,
                      dynamics or self.sim.params, leaves or self.leaves.params, seed=self.seed, state=state,
                      motion_lod=lod, lod_levels=self.lod.levels if self.lod is not None else 2)
        if wind is None and self.wind.seed_offset != self.seed:  # another scene's wind, as it blows there
            scene.wind = self.wind
        if wind is None and self.lod is None and scene.lod is None and state is not self.state:
            # a copy: the wind the scene holds at its tips for the next frame, so that both step alike
            from treesway.dynamics.aero import AeroMethod

            a, b = self.sim._method, scene.sim._method
            if isinstance(a, AeroMethod) and isinstance(b, AeroMethod):
                b.adopt_wind(a, self.state, state)
        scene.camera = self.camera
        if self._fade is not None and scene._expander is not None:  # the same twigs pruned: the fade goes on
            scene._fade = self._fade
            scene._expand()
        return scene


def _motion_lod(model: TreeModel, trees: Any, levels: int, dynamics: DynamicsParams | None):
    """``motion_lod`` and ``lod_levels`` of :class:`Scene`: the reduced
    skeleton and its expander, or (None, None) when no tree is reduced. A
    reduced branch's planes are merged into three where that gives the same
    forces: with plate-shaped coefficients (:func:`treesway.trees.lod.reduce`)."""
    from treesway.dynamics.coefficients import PlateCoefficients
    from treesway.trees.lod import reduce

    levels = validate.integer("lod_levels", levels, min=1, max=8)
    mask = _lod_mask(model, trees)
    if mask is None or not mask.any():
        return None, None
    from treesway.dynamics.lod import Expander

    plate = isinstance((dynamics or DynamicsParams()).coefficients, PlateCoefficients)
    reduced = reduce(model, levels, mask, merge_planes=plate)
    return reduced, Expander(reduced)


def _lod_mask(model: TreeModel, trees: Any) -> NDArray[np.bool_] | None:
    """``motion_lod`` as one bool per tree (None: none), or ParameterError."""
    if isinstance(trees, np.bool_):  # (a numpy bool, as True and False)
        trees = bool(trees)
    if trees is None or trees is False:
        return None
    mask = np.ones(model.n_tree, np.bool_) if trees is True else np.asarray(trees)
    if mask.shape != (model.n_tree,) or mask.dtype != np.bool_:
        if mask.dtype == np.bool_ and mask.ndim == 1:
            got = f"{mask.shape[0]} bool{'s' if mask.shape[0] != 1 else ''}"
        elif mask.ndim == 1 and mask.shape[0]:
            got = f"{mask.shape[0]} values of {mask.dtype}"
        else:
            got = _type_of(trees)
        raise ParameterError(f"motion_lod: expected True or {model.n_tree} bools (one per tree), got {got}")
    return mask


def _type_of(value: Any) -> str:
    if isinstance(value, (str, int, float)):
        return f"{value!r} ({type(value).__name__})"
    return f"a {type(value).__name__}"


def _model_arg(model: Any) -> TreeModel:
    """``model`` of :class:`Scene`: a TreeModel, or a preset's name."""
    if isinstance(model, TreeModel):
        return model
    if isinstance(model, str):
        from treesway.trees.presets import PRESETS

        if model not in PRESETS:
            raise ParameterError(f"model: got {model!r}, expected a TreeModel or one of {', '.join(PRESETS)}")
        return make_tree(model)
    raise TypeError(f"model: expected a TreeModel or a preset name, got {_type_of(model)}")


def _wind_arg(wind: Any) -> WindParams | None:
    """``wind`` of :class:`Scene`: None, a WindParams, or a named wind."""
    if wind is None or isinstance(wind, WindParams):
        return wind
    if isinstance(wind, str):
        from treesway.wind import named_wind

        return named_wind(wind, arg="wind")
    raise TypeError(f"wind: expected a WindParams, a wind name (such as 'storm') or None, got {_type_of(wind)}")


def _leaves_arg(leaves: Any) -> None:
    if leaves is not None and not isinstance(leaves, LeafParams):
        raise TypeError(f"leaves: expected a LeafParams or None, got {_type_of(leaves)}")


def _dynamics(method: str, extra: dict[str, Any]) -> DynamicsParams:
    """DynamicsParams from a method and other fields, with one-line errors."""
    names = [f.name for f in fields(DynamicsParams) if f.name != "method"]
    unknown = [k for k in extra if k not in names]
    if unknown:
        raise ParameterError(f"dynamics: unknown parameter {unknown[0]!r}, expected one of {', '.join(names)}")
    return DynamicsParams(method=method, **extra).validated()
