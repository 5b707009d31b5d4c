"""What a run will cost, said before it starts.

Every command estimates its work from the tree and the options -- dynamics
sub-steps times branches, plus leaf transforms per frame -- and, before
simulating anything, refuses a run estimated over :data:`REFUSE_S` and warns
(one line on stderr) about one over :data:`WARN_S`. The rates are rough
figures measured on one core of a 2-core x86-64 machine (``treesway simulate``
on the ``paper`` and ``small`` presets: 0.6-1.0e7 branch sub-steps/s; the
leaf transforms 5.5e7/s on one thread, 8e7/s on two, ``--leaves``' frame
split); a faster machine finishes sooner, the estimate is meant to tell
minutes from days.
"""

from __future__ import annotations

import sys

import numpy as np

from treesway.progress import human
from treesway.validate import ParameterError, physical_memory_bytes

BRANCH_SUBSTEPS_PER_S = 1.0e7
"""Dynamics sub-steps of one branch per second of computing (measured, rough)."""
LEAF_FRAMES_PER_S = 4.0e7
"""Leaf transforms per second of computing (measured, rough: 5.5e7 on one
thread; it was 4e6, from before the leaves' kernels, and refused runs of
hours as days)."""
STEP_OVERHEAD_S = 3.0e-5
"""The fixed cost of one frame step (one ``advance`` call), s (measured, rough)."""
DRAW_S_PER_PIXEL = 2.5e-8
"""Drawing and encoding one pixel of one frame, s (measured, a floor: a
small tree in Mesa's software GL on a 2-core machine, 27 ns a pixel between
320x240 and 1920x1080; forests and shadows cost more)."""
DRAW_S_PER_FRAME = 5.0e-3
"""The fixed cost of drawing one frame, s (measured, a floor: 8 ms for the
small tree at 320x240, 16 ms for the sapling, on a 2-core machine)."""
WARN_S = 600.0
"""A run estimated longer than this (s) is announced before it starts."""
REFUSE_S = 86400.0
"""A run estimated longer than this (s) is refused before it starts."""


GENERATE_WARN_S = 30.0
"""Generating a tree estimated longer than this (s) is announced before it starts."""


def check_generator(command: str, params, stream=None) -> float:
    """A one-line note, before the tree is generated, when generating it
    (:class:`~treesway.trees.generate.TreeParams`, or a list of them: every
    tree of a scene) is estimated over :data:`GENERATE_WARN_S`: a tall conifer
    with whorls centimetres apart takes minutes before anything else can be
    said. Returns the estimate, s."""
    many = isinstance(params, (list, tuple))
    every = list(params) if many else [params]
    est = sum(p.estimated_seconds() for p in every)
    if est > GENERATE_WARN_S:
        n_branch = sum(p.estimated_counts()[0] for p in every)
        n_leaf = sum(p.estimated_counts()[1] for p in every)
        one = every[0]
        whorls = (f", whorls {one.whorl_spacing_m:.3g} m apart on {one.height_m:.3g} m"
                  if not many and one.architecture == "excurrent" else "")
        what = "the tree" if not many else f"{len(every)} tree{'s' if len(every) > 1 else ''}"
        print(f"treesway {command}: note: generating {what} (up to about {n_branch} branches and {n_leaf} leaves"
              f"{whorls}) takes roughly {human(est)} of computing", file=stream or sys.stderr)
    return est


SCENE_BYTES_PER_BRANCH = 1500
"""Memory a scene holds per branch, bytes (model, state, packed arrays, contacts; rough)."""
SCENE_BYTES_PER_LEAF = 400
"""Memory a scene holds per leaf, bytes (model rows, noise, layout; rough). With
:data:`SCENE_BYTES_PER_BRANCH`: 8.3 MB a ``paper`` tree, where ``simulate
--forest 200`` peaked at 1.86 GB and ``--forest 1000 --motion-lod 5`` at 10.1
GB (9.3 and 10.1 MB a tree with the process's own 0.3 GB)."""


def check_scene_memory(flag: str, spec) -> None:
    """A ParameterError naming ``flag`` (``--forest`` or ``--scene``) when
    the generated trees of a scene (:class:`~treesway.scene.file.SceneSpec`)
    would need more memory than the machine has now, before any is grown
    (growing 10,000 trees takes minutes, and a run out of memory is killed
    without a word)."""
    from treesway import validate
    from treesway.scene.file import all_trees, overrides_of
    from treesway.trees.presets import tree_params

    counts: dict = {}
    n_branch = n_leaf = n_tree = 0
    for t in all_trees(spec):
        if t.file is not None or t.preset is None:
            continue
        key = (t.preset, round(t.scale, 9), t.params)
        if key not in counts:
            counts[key] = tree_params(t.preset, overrides_of(t.params), t.scale).estimated_counts()
        n_branch += counts[key][0]
        n_leaf += counts[key][1]
        n_tree += 1
    need = SCENE_BYTES_PER_BRANCH * n_branch + SCENE_BYTES_PER_LEAF * n_leaf
    avail = validate.available_memory_bytes()
    if avail is not None and need > avail:
        raise validate.ParameterError(
            f"{flag}: {n_tree} trees of about {n_branch} branches and {n_leaf} leaves need about "
            f"{need / 2**30:.3g} GiB of memory, and {avail / 2**30:.3g} GiB is available; fewer or smaller trees")


def estimate_s(n_branch: int, substeps: float, n_leaf: int = 0, frames: float = 0) -> float:
    """Rough computing time, s, of ``substeps`` dynamics sub-steps of a tree
    of ``n_branch`` branches in ``frames`` frame steps, with ``n_leaf`` leaves
    each frame."""
    return (n_branch * substeps / BRANCH_SUBSTEPS_PER_S + n_leaf * frames / LEAF_FRAMES_PER_S
            + frames * STEP_OVERHEAD_S)


def model_substeps(model, params, dt: float, frames: float) -> float:
    """:func:`substeps` of the simulator a model and its dynamics
    parameters would make, without making it (no wind field, no packed
    arrays, no contact lists: a scene of 200 trees took 3.1 s to build
    on a 2-core machine): the aero method's trees each take the sub-steps of the
    integrator's rule; the spring method steps once a frame."""
    from treesway.dynamics.integrator import tree_max_substep, tree_substeps

    params = params.validated()
    if params.method != "aero":
        return float(frames)
    n_sub, _ = tree_substeps(tree_max_substep(model, params), dt)
    sizes = np.diff(model.tree_branch_start)
    return float(np.dot(n_sub.astype(np.float64), sizes)) / max(model.n_branch, 1) * frames


def substeps(sim, dt: float, frames: float) -> float:
    """Sub-steps of ``frames`` frames of ``dt`` s on simulator ``sim``, as
    many as the model's branch sub-steps over its branches (each tree of a
    forest takes its own sub-steps)."""
    return sim.branch_substeps(dt) / max(sim.model.n_branch, 1) * frames


MEMORY_LIMIT_BYTES = 4 * 2**30
"""A run whose recorded series are estimated over this (bytes) is refused before it starts."""


def memory_limit_bytes() -> int:
    """:data:`MEMORY_LIMIT_BYTES`, or the machine's memory where that is less."""
    phys = physical_memory_bytes()
    return MEMORY_LIMIT_BYTES if phys is None else min(MEMORY_LIMIT_BYTES, phys)


def check_memory(what: str, n_bytes: float, limit_flag: str | None = None) -> None:
    """Refuse (ParameterError) a run whose stored series would exceed
    :func:`memory_limit_bytes`; ``limit_flag``: the flag that sets another
    limit, named in the message."""
    limit = memory_limit_bytes()
    if n_bytes > limit:
        phys = physical_memory_bytes()
        more = limit_flag and (phys is None or limit < phys)  # (the machine's memory: no flag allows more)
        raise_it = f" ({limit_flag} GIB allows more)" if more else ""
        raise ParameterError(f"{what}: the run would keep about {n_bytes / 2**30:.3g} GiB of series in memory, "
                             f"over the limit of {limit / 2**30:.3g} GiB{raise_it}; shorten the run")


def _stiffest(sim) -> str:
    if hasattr(sim, "stiffest_line"):  # a scene spec's stand-in (treesway.export.recipe): no branches held
        return sim.stiffest_line()
    if sim.params.method != "aero":
        return "spring method: one step per frame"
    m = sim.model
    f = np.asarray(m.branch_frequency_hz, np.float64)
    if getattr(sim.params, "fix_roots", True):
        f = np.where(m.branch_parent >= 0, f, 0.0)
    i = int(np.argmax(f)) if f.size else 0
    return (f"the shortest sub-step is {sim.dt_max:.3g} s, set by branch {i} "
            f"({m.branch_length[i]:.3g} m long, {m.branch_radius[i]:.3g} m radius, {f[i]:.3g} Hz)")


def check(command: str, sim, substeps_total: float, n_leaf: int = 0, frames: float = 0,
          stream=None, drawn: float = 0, frame_pixels: float = 0.0) -> float:
    """Refuse (ParameterError) a run estimated over :data:`REFUSE_S`; print a
    one-line note for one over :data:`WARN_S`. ``drawn``: the frames the run
    draws, of ``frame_pixels`` pixels each (:data:`DRAW_S_PER_FRAME` and
    :data:`DRAW_S_PER_PIXEL`). Returns the estimate, s."""
    est = (estimate_s(sim.model.n_branch, substeps_total, n_leaf, frames)
           + drawn * (DRAW_S_PER_FRAME + frame_pixels * DRAW_S_PER_PIXEL))
    drawn_text = f", {drawn:.3g} frames of {frame_pixels:.3g} pixels drawn" if drawn else ""
    what = (f"about {substeps_total:.3g} dynamics sub-steps of {sim.model.n_branch} branches"
            f" in {frames:.3g} frame steps{f', {n_leaf * frames:.3g} leaf transforms' if n_leaf else ''}{drawn_text}")
    if est > REFUSE_S:
        raise ParameterError(f"this run needs {what}, roughly {human(est)} of computing, over the limit of "
                             f"{human(REFUSE_S)} ({_stiffest(sim)}); shorten the run or check the tree")
    if est > WARN_S:
        print(f"treesway {command}: note: this run needs {what}, roughly {human(est)} of computing",
              file=stream or sys.stderr)
    return est
