"""Orbit camera (azimuth, elevation, distance about a target) and the
``--camera`` presets.

Azimuth 0 puts the camera on +Z looking toward -Z, so a wind toward +X
(direction 0) blows left to right on screen; azimuth 90 puts it on +X.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from treesway.scene.cameras import MAX_DISTANCE_M, PRESETS, SCENE_PRESETS, check_camera  # noqa: F401 (re-exported)
from treesway.validate import ParameterError

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]

# the camera names and the check of a spec live with the scene (a scene file names its camera):
# treesway.scene.cameras; they are imported above under the same names


@dataclass(frozen=True)
class Camera:
    """A perspective orbit camera.

    Attributes:
        azimuth_deg: angle about +Y from +Z toward +X, degrees. Default 0.
        elevation_deg: angle above the horizon, degrees (-89..89). Default 8.
        distance_m: distance from the target, m. Default 17.
        target: point looked at, world m. Default (0, 4.5, 0).
        fov_deg: vertical field of view, degrees. Default 40.
        near_m, far_m: clip planes, m. Defaults 0.1 and 500.
    """

    azimuth_deg: float = 0.0
    elevation_deg: float = 8.0
    distance_m: float = 17.0
    target: tuple[float, float, float] = (0.0, 4.5, 0.0)
    fov_deg: float = 40.0
    near_m: float = 0.1
    far_m: float = 500.0

    @property
    def eye(self) -> F64:
        az, el = math.radians(self.azimuth_deg), math.radians(self.elevation_deg)
        d = np.array([math.cos(el) * math.sin(az), math.sin(el), math.cos(el) * math.cos(az)])
        return np.asarray(self.target, np.float64) + self.distance_m * d

    def view(self) -> F64:
        """(4, 4) world-to-camera matrix (column vectors)."""
        eye = self.eye
        f = np.asarray(self.target, np.float64) - eye
        f /= np.linalg.norm(f)
        up = np.array([0.0, 1.0, 0.0])
        s = np.cross(f, up)
        if np.linalg.norm(s) < 1e-6:
            s = np.array([1.0, 0.0, 0.0])
        s /= np.linalg.norm(s)
        u = np.cross(s, f)
        m = np.eye(4)
        m[0, :3], m[1, :3], m[2, :3] = s, u, -f
        m[:3, 3] = -m[:3, :3] @ eye
        return m

    def projection(self, aspect: float) -> F64:
        """(4, 4) OpenGL perspective matrix for width/height ``aspect``."""
        f = 1.0 / math.tan(math.radians(self.fov_deg) / 2.0)
        n, fa = self.near_m, self.far_m
        p = np.zeros((4, 4))
        p[0, 0] = f / aspect
        p[1, 1] = f
        p[2, 2] = (fa + n) / (n - fa)
        p[2, 3] = 2 * fa * n / (n - fa)
        p[3, 2] = -1.0
        return p

    def view_proj(self, aspect: float) -> F64:
        return self.projection(aspect) @ self.view()

    @property
    def right(self) -> F64:
        """Unit screen-right vector in the world."""
        return self.view()[0, :3]

    def orbit(self, d_azimuth: float, d_elevation: float) -> Camera:
        el = min(89.0, max(-10.0, self.elevation_deg + d_elevation))
        return replace(self, azimuth_deg=(self.azimuth_deg + d_azimuth) % 360.0, elevation_deg=el)

    def zoom(self, factor: float) -> Camera:
        return replace(self, distance_m=min(400.0, max(0.5, self.distance_m * factor)))

    def pan(self, dx: float, dy: float) -> Camera:
        """Move the target by (dx, dy) screen fractions of the distance."""
        v = self.view()
        t = np.asarray(self.target) + self.distance_m * (dx * v[0, :3] + dy * v[1, :3])
        return replace(self, target=(float(t[0]), float(t[1]), float(t[2])))


def fit_factor(aspect: float) -> float:
    """How far :func:`fit_aspect` moves a camera back for a view of
    width/height ``aspect``: 1 for 1.3 and wider, more for a narrower view."""
    return max(1.0, 1.3 / max(aspect, 1e-3))


def view_lod_distance(distance: float | None, spec: object, aspect: float) -> float | None:
    """The level-of-detail distance for a view of width/height ``aspect``
    whose camera is ``spec``: a named camera (or None) steps back in a
    narrow view (:func:`fit_aspect`) to show the tree at the same size in
    the picture, and the distance steps back with it (the detail goes by
    the picture, not the metres); a :class:`Camera` is taken as it is."""
    if distance is None:
        return None
    return distance * (1.0 if isinstance(spec, Camera) else fit_factor(aspect))


def fit_aspect(camera: Camera, aspect: float) -> Camera:
    """Move a camera back so a tree about as wide as tall fits a narrow view
    (width/height ``aspect`` below 1.3)."""
    return replace(camera, distance_m=camera.distance_m * fit_factor(aspect))


def tree_bounds(model) -> tuple[F64, F64]:
    """Rest bounding box (lo, hi) of branches and leaves, m."""
    pts = [model.branch_base, model.branch_tip]
    lo = np.min([p.min(axis=0) for p in pts], axis=0)
    hi = np.max([p.max(axis=0) for p in pts], axis=0)
    return lo, hi


def camera_for(model, spec: str = "front", name: str = "--camera") -> Camera:
    """The camera named by ``spec``: a preset name (front, three-quarter, side,
    top, close) or ``azimuth,elevation,distance`` (degrees, degrees, m), framed
    on the tree. Raises ParameterError for anything else, naming ``name``
    (the command line's flag; the library's argument is ``camera``)."""
    checked = check_camera(spec, name)
    lo, hi = tree_bounds(model)
    height = float(max(hi[1] - min(lo[1], 0.0), 1.0))
    target = (float((lo[0] + hi[0]) / 2), float(0.5 * height), float((lo[2] + hi[2]) / 2))
    if isinstance(checked, tuple):
        cam = Camera(*checked, target)
        ground = float(min(lo[1], 0.0))
        if cam.eye[1] < ground:  # (a picture of the ground's underside: plain green, or the shadow from below)
            raise ParameterError(f"{name}: got {spec!r}: the eye would be {ground - cam.eye[1]:.3g} m below the "
                                 f"ground (elevation {checked[1]:g} degrees, {checked[2]:g} m from a target "
                                 f"{target[1]:.3g} m up); raise the elevation or come closer")
        return cam
    if checked in SCENE_PRESETS:
        return scene_camera(model, checked)
    az, el, dist = PRESETS[checked]
    cam = Camera(az, el, dist * height, target)
    if model.n_tree > 1 and checked != "close":
        # a scene of several trees wider than tall: back until every tree's box is in view (a tree's
        # preset distance, in heights of the tallest, cut off the outer trees of three side by side)
        dist = max(cam.distance_m, fit_distance(cam, tree_boxes(model).reshape(-1, 3)).distance_m)
        # and its clip planes as the overview's, so that a long row 800 m back is not past the far plane
        cam = replace(cam, distance_m=dist, near_m=max(0.1, 0.02 * dist), far_m=max(500.0, 6.0 * dist))
    return cam


def default_camera(scene) -> str:
    """The camera a scene is shown from when none is asked for: the scene
    file's (``scene.camera``), else ``overview`` for several trees and
    ``front`` for one."""
    named = getattr(scene, "camera", None)
    if named is not None:
        return str(named)
    return "overview" if scene.model.n_tree > 1 else "front"


def resolve_camera(scene, spec: str | Camera | None, aspect: float, name: str = "camera") -> Camera:
    """The camera for a view of width/height ``aspect`` on ``scene``: a
    :class:`Camera` as it is; a name or ``AZIMUTH,ELEVATION,DISTANCE`` (see
    :func:`camera_for`) framed on the scene's trees and moved back for a
    narrow view (:func:`fit_aspect`); None for :func:`default_camera`.
    Errors name ``name`` (the library's argument; the command line's
    ``--camera`` was checked before)."""
    if isinstance(spec, Camera):
        return spec
    chosen = default_camera(scene) if spec is None else spec
    return fit_aspect(camera_for(scene.model, chosen, name), aspect)


OVERVIEW_ELEVATION_DEG = 28.0
"""Elevation of the ``overview`` camera, degrees."""
WALK_EYE_M = 1.7
"""Eye height of the ``walk`` camera, m."""
WALK_FOV_DEG = 55.0
"""Vertical field of view of the ``walk`` camera, degrees."""
FIT_ASPECT = 16 / 9
"""Width/height the scene cameras frame the trees for (narrower views move back, :func:`fit_aspect`)."""


def tree_boxes(model) -> F64:
    """(n_tree, 8, 3) corners of each tree's rest bounding box (branches), m."""
    starts = model.tree_branch_start[:-1]
    lo = np.minimum(np.minimum.reduceat(model.branch_base, starts), np.minimum.reduceat(model.branch_tip, starts))
    hi = np.maximum(np.maximum.reduceat(model.branch_base, starts), np.maximum.reduceat(model.branch_tip, starts))
    pick = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    both = np.stack([lo, hi], 1)                        # (n_tree, 2, 3)
    return np.stack([both[:, pick[:, a], a] for a in range(3)], -1)


def fit_distance(camera: Camera, points: F64, aspect: float = FIT_ASPECT, margin: float = 0.92) -> Camera:
    """``camera`` moved along its line of sight to the nearest distance at
    which every point lies inside ``margin`` of the view (a bisection)."""
    lo, hi = 0.5, 4000.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        q = np.c_[points, np.ones(len(points))] @ replace(camera, distance_m=mid).view_proj(aspect).T
        ok = np.all(q[:, 3] > 0) and np.all(np.abs(q[:, :2] / q[:, 3:4]) <= margin)
        lo, hi = (lo, mid) if ok else (mid, hi)
    return replace(camera, distance_m=hi)


def scene_camera(model, name: str) -> Camera:
    """``overview``: from above the scene's front (+Z) side, looking down at
    :data:`OVERVIEW_ELEVATION_DEG`, as near as sees every tree; ``walk``: at
    eye height (:data:`WALK_EYE_M`), 1.2 tree heights in front of the front
    edge, looking in along -Z and up into the crowns (the tallest tree's top
    near the top of the view), with a :data:`WALK_FOV_DEG` field of view."""
    boxes = tree_boxes(model)
    pts = boxes.reshape(-1, 3)
    lo, hi = pts.min(0), pts.max(0)
    centre = (lo + hi) / 2.0
    height = float(max(hi[1] - min(lo[1], 0.0), 1.0))
    span = float(max(hi[0] - lo[0], hi[2] - lo[2], height))
    if name == "overview":
        cam = Camera(0.0, OVERVIEW_ELEVATION_DEG, span, (float(centre[0]), 0.25 * height, float(centre[2])))
        cam = fit_distance(cam, pts)
        return replace(cam, near_m=max(0.1, 0.02 * cam.distance_m), far_m=max(500.0, 6.0 * cam.distance_m))
    # walk: stand a little way in front of the front row and look up into the crowns
    fov = WALK_FOV_DEG
    back = 1.2 * height
    eye = np.array([float(centre[0]), WALK_EYE_M, float(hi[2]) + back])
    top = math.degrees(math.atan2(height - WALK_EYE_M, back))
    pitch = min(max(top - 0.42 * fov, 0.0), 0.5 * fov)
    dist = max(20.0, 0.4 * span)
    p = math.radians(pitch)
    target = eye + dist * np.array([0.0, math.sin(p), -math.cos(p)])
    return Camera(0.0, -pitch, dist, (float(target[0]), float(target[1]), float(target[2])), fov_deg=fov,
                  near_m=0.1, far_m=max(500.0, 4 * span))


def as_uniform(m) -> bytes:
    """A (4, 4) row-major matrix as GLSL column-major bytes."""
    return np.ascontiguousarray(np.asarray(m, np.float32).T).tobytes()
