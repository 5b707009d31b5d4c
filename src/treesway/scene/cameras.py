"""The camera names (``--camera`` presets, a scene file's ``[camera]
preset``) and the check of a camera spec, without a tree or GL: the scene
file is checked when it is read. :mod:`treesway.render.camera` frames them on
a tree."""

from __future__ import annotations

import math

from treesway.validate import ParameterError, close_hint

MAX_DISTANCE_M = 1.0e4
"""Farthest camera of ``--camera AZIMUTH,ELEVATION,DISTANCE``, m."""

PRESETS = {
    # name: (azimuth_deg, elevation_deg, distance in tree heights)
    "front": (0.0, 6.0, 1.75),
    "three-quarter": (35.0, 10.0, 1.75),
    "side": (90.0, 6.0, 1.75),
    "top": (0.0, 80.0, 1.9),
    "close": (15.0, 18.0, 0.9),
}
SCENE_PRESETS = ("overview", "walk")
"""Cameras that frame a whole scene (see :func:`treesway.render.camera.camera_for`)."""


def check_camera(spec: str, name: str = "--camera") -> str | tuple[float, float, float]:
    """A camera spec checked without a tree: a preset's name, or
    ``(azimuth, elevation, distance)``. ParameterError (naming ``name``) for
    anything else."""
    text = str(spec).strip()
    if text in SCENE_PRESETS or text in PRESETS:
        return text
    parts = text.split(",")
    if len(parts) == 3:
        try:
            az, el, d = (float(x) for x in parts)
        except ValueError:
            pass
        else:
            if (not all(math.isfinite(v) for v in (az, el, d)) or not 0 < d <= MAX_DISTANCE_M
                    or not -89.0 <= el <= 89.0 or abs(az) > 1e6):
                raise ParameterError(f"{name}: got {spec!r}, expected an azimuth within +-1e6 degrees, an "
                                     f"elevation in -89..89 degrees and a distance in m, > 0 and at most "
                                     f"{MAX_DISTANCE_M:g}")
            return az, el, d
    hint = close_hint(spec, (*PRESETS, *SCENE_PRESETS))
    raise ParameterError(f"{name}: got {spec!r}{hint}, expected one of {', '.join((*PRESETS, *SCENE_PRESETS))} or "
                         "AZIMUTH,ELEVATION,DISTANCE (degrees, degrees, m), e.g. 30,10,18")
