"""A wind set: one rig, many winds.

An engine that blends the sway of a tree between winds (a blend space, a
blend tree, an ``AnimationMixer``) needs every clip on one skeleton. One
clip per wind with its own joint budget does not give that: the joints a
budget keeps depend on the motion (the ``paper`` tree exported in a light
and in a strong breeze keeps different joints). A wind set bakes one looping
clip per named wind and direction and chooses the joints, the flutter morph
targets and the meshes *once* for all of them
(:func:`treesway.export.glb.wind_set_glb_bytes`): the joint choice sums the
tip error over the frames of every clip (:func:`combined`), so the skeleton
depends on the tree and on the winds asked for, not on one clip.

Clip names are ``WIND@DEG``: the named wind of
:data:`treesway.wind.NAMED_WINDS` hyphenated, ``@``, and the direction it
blows toward in degrees (``fresh-breeze@0``, ``strong-breeze@90``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from treesway.validate import ParameterError, name_key
from treesway.wind import NAMED_WINDS, WindParams, named_wind, with_given

from .motion import BakedMotion, JoinedLeafClip

MAX_CLIPS = 256
"""The most clips (winds x directions) one wind set may hold."""


def hyphenated(name: str) -> str:
    """A named wind as clip names spell it: ``fresh breeze`` -> ``fresh-breeze``."""
    return name.replace(" ", "-")


def clip_name(wind: str, direction_deg: float) -> str:
    """``fresh-breeze@0``: the wind hyphenated, ``@``, the direction in degrees (``%g``)."""
    return f"{hyphenated(name_key(wind))}@{float(direction_deg) + 0.0:g}"


@dataclass(frozen=True)
class WindClip:
    """One animation of a wind set.

    Attributes:
        wind: the named wind, hyphenated (``fresh-breeze``).
        direction_deg: the direction the wind blows toward, degrees, [0, 360).
        speed_m_s: its mean speed, m/s (:data:`treesway.wind.NAMED_WINDS`).
        params: the wind of the clip's simulation.
    """

    wind: str
    direction_deg: float
    speed_m_s: float
    params: WindParams

    @property
    def name(self) -> str:
        """The animation's name, ``WIND@DEG``."""
        return clip_name(self.wind, self.direction_deg)

    def extras(self) -> dict:
        """What the animation's ``extras`` say about its wind."""
        return {"wind": self.wind, "wind_speed_m_s": float(self.speed_m_s),
                "wind_direction_deg": float(self.direction_deg)}


def parse_winds(value: str | Iterable[str], name: str = "winds") -> list[str]:
    """Named winds from ``"light-breeze,fresh-breeze"`` (or a list of names),
    hyphenated, in the order given. A ParameterError names ``name`` for an
    empty list, an unknown or a repeated wind."""
    expected = ("expected a comma-separated list of named winds: "
                + ", ".join(hyphenated(n) for n in NAMED_WINDS))
    items = value.split(",") if isinstance(value, str) else list(value)
    if not items or all(not str(s).strip() for s in items):
        raise ParameterError(f"{name}: got {value!r}, {expected}")
    out: list[str] = []
    for item in items:
        key = name_key(item)
        if key not in NAMED_WINDS:
            raise ParameterError(f"{name}: got {str(item).strip()!r} in {value!r}, {expected}")
        if hyphenated(key) in out:
            raise ParameterError(f"{name}: {hyphenated(key)!r} is given twice in {value!r}, expected each wind once")
        out.append(hyphenated(key))
    if len(out) > MAX_CLIPS:
        raise ParameterError(f"{name}: got {len(out)} winds, expected at most {MAX_CLIPS}")
    return out


def parse_directions(value: str | float | Iterable[float | str], name: str = "wind_dirs") -> list[float]:
    """Directions in degrees from ``"0,90"`` (or numbers), each in [0, 360)
    and distinct as clip names spell them. A ParameterError names ``name``."""
    expected = "expected a comma-separated list of directions in degrees, each at least 0 and below 360"
    if isinstance(value, str):
        items: list = value.split(",")
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        items = [value]
    elif isinstance(value, bool):
        raise ParameterError(f"{name}: got {value!r}, {expected}")
    else:
        items = list(value)
    if not items:
        raise ParameterError(f"{name}: got {value!r}, {expected}")
    out: list[float] = []
    seen: dict[str, float] = {}
    for item in items:
        if isinstance(item, bool):
            raise ParameterError(f"{name}: got {item!r}, {expected}")
        try:
            d = float(item.strip() if isinstance(item, str) else item)
        except (TypeError, ValueError):
            raise ParameterError(f"{name}: got {str(item).strip()!r} in {value!r}, {expected}") from None
        if not math.isfinite(d) or not 0.0 <= d < 360.0:
            raise ParameterError(f"{name}: got {str(item).strip()!r} in {value!r}, {expected}")
        label = f"{d + 0.0:g}"
        if label in seen:
            raise ParameterError(f"{name}: {label} degrees is given twice in {value!r}, expected each direction once")
        seen[label] = d
        out.append(d + 0.0)
    if len(out) > MAX_CLIPS:
        raise ParameterError(f"{name}: got {len(out)} directions, expected at most {MAX_CLIPS}")
    return out


def wind_set(winds: Sequence[str], directions: Sequence[float] = (0.0,), overrides: dict | None = None, *,
             winds_name: str = "winds", directions_name: str = "wind_dirs",
             override_names: dict[str, str] | None = None) -> list[WindClip]:
    """The clips of a wind set, wind-major (every direction of the first
    wind, then of the next): each the named wind toward the direction
    (:func:`treesway.wind.named_wind`), with ``overrides`` (WindParams fields
    other than the speed and the direction, e.g. ``{"model": "paper"}``) on
    top, made to mean something in each clip's wind model as one clip's are
    (:func:`treesway.wind.with_given`: a ``turbulence`` is the atmospheric
    wind's intensity at that wind's speed; a ``beta`` in it, a
    ``canopy_height_m`` in the paper model are refused), errors naming a
    field as ``override_names`` does (default: the field)."""
    names = parse_winds(winds, winds_name)
    dirs = parse_directions(directions, directions_name)
    if len(names) * len(dirs) > MAX_CLIPS:
        raise ParameterError(f"{winds_name}/{directions_name}: {len(names)} winds x {len(dirs)} directions is "
                             f"{len(names) * len(dirs)} clips, expected at most {MAX_CLIPS}")
    extra = dict(overrides or {})
    bad = {"speed", "direction_deg"} & set(extra)
    if bad:
        raise ParameterError(f"overrides: {', '.join(sorted(bad))} is set by each clip's wind and direction")
    out = []
    for w in names:
        for d in dirs:
            wp = replace(named_wind(w, direction_deg=d, arg=winds_name), **extra).validated()
            wp = with_given(wp, {f: (override_names or {}).get(f, f) for f in extra}).validated()
            out.append(WindClip(wind=w, direction_deg=d, speed_m_s=float(NAMED_WINDS[name_key(w)]), params=wp))
    return out


def bake_winds(model, clips: Sequence[WindClip], seconds: float, fps: float, *, dynamics=None, seed: int = 0,
               warmup_s: float = 5.0, loop_fade_s: float = 1.0, leaves: bool = True, progress: bool = False,
               on_clip: Callable[[int, WindClip], None] | None = None, leaf_params=None) -> list[BakedMotion]:
    """One looping clip per wind of ``clips``: a fresh
    :class:`~treesway.scene.Scene` of ``model`` in that wind (the same
    dynamics, leaf parameters ``leaf_params`` and seed for every clip), warmed up and baked with
    ``loop=True`` (:func:`treesway.export.motion.bake`: the end cross-faded
    into the start over ``loop_fade_s``). ``on_clip(i, clip)``: called before
    clip ``i`` is baked."""
    from treesway.scene import Scene

    from .motion import bake

    out = []
    for i, clip in enumerate(clips):
        if on_clip is not None:
            on_clip(i, clip)
        scene = Scene(model, clip.params, dynamics, leaves=leaf_params, seed=seed)
        out.append(bake(scene, seconds, fps, warmup_s=warmup_s, loop=True, loop_fade_s=loop_fade_s, leaves=leaves,
                        progress=progress))
    return out


def combined(motions: Sequence[BakedMotion]) -> BakedMotion:
    """The clips one after the other as one motion (frames of clip ``i`` at
    ``i * n_frames ..``): what the joint choice and the flutter targets of a
    wind set are fitted to, so they serve every clip. The clips must be of
    one model, at one frame rate and of one length."""
    first = motions[0]
    for mo in motions[1:]:
        if mo.model is not first.model and mo.model.n_branch != first.model.n_branch:
            raise ValueError("combined: the clips are of different models")
        if mo.n_frames != first.n_frames or mo.fps != first.fps:
            raise ValueError("combined: the clips differ in length or frame rate")
    q = np.concatenate([mo.local_quat for mo in motions])
    leaves = None
    clip = None
    if all(mo.leaf_clip is not None for mo in motions):  # made tree by tree when they are read
        clip = JoinedLeafClip([mo.leaf_clip for mo in motions])
    elif all(mo.has_leaf_angles for mo in motions):
        leaves = np.concatenate([mo.leaf_angles for mo in motions])  # type: ignore[misc]
    return BakedMotion(first.model, first.fps, q, leaves, first.start_time_s, loop=first.loop,
                       loop_fade_s=first.loop_fade_s, settings=dict(first.settings), leaf_clip=clip)
