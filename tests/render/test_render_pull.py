"""The viewer's pull (``treesway.render.pull``) without a window: picking a
branch with a ray, the spring's loads entering through ``State.force_ext``
only, the branch following the target and ringing down after release."""

from __future__ import annotations

import numpy as np
import pytest

from treesway.render.camera import camera_for, fit_aspect
from treesway.render.pull import PULL_STEP_S, Pull, advance_pulled, mouse_ray, pick
from treesway.scene import Scene
from treesway.validate import SimulationError
from treesway.wind import WindParams

SIZE = (400, 300)


def _still_small():
    return Scene.from_preset("small", wind=WindParams(speed=0.0, turbulence=0.0))


def _aim_at(model, point):
    cam = fit_aspect(camera_for(model, "front"), SIZE[0] / SIZE[1])
    q = cam.view_proj(SIZE[0] / SIZE[1]) @ np.append(point, 1.0)
    x, y = (q[0] / q[3] + 1) / 2 * SIZE[0] - 0.5, (1 - q[1] / q[3]) / 2 * SIZE[1] - 0.5
    return cam, mouse_ray(cam, *SIZE, x, y)


def _limb(model):
    limbs = np.flatnonzero(model.branch_depth == 1)
    return int(limbs[np.argmax(model.branch_length[limbs])])


def test_mouse_ray_passes_through_the_pixel_it_was_cast_from():
    scene = _still_small()
    p = np.array([0.3, 1.7, 0.2])
    cam, (o, d) = _aim_at(scene.model, p)
    assert abs(np.linalg.norm(d) - 1.0) < 1e-12
    off = (p - o) - ((p - o) @ d) * d
    assert np.linalg.norm(off) < 1e-6


def test_pick_finds_the_branch_under_the_cursor_and_nothing_off_the_tree():
    scene = _still_small()
    m, st = scene.model, scene.state
    i = _limb(m)
    p = st.pos[i] + 0.8 * (st.tip[i] - st.pos[i])
    cam, (o, d) = _aim_at(m, p)
    hit = pick(m, st, o, d, np.radians(cam.fov_deg) / SIZE[1])
    assert hit is not None and hit.branch == i
    assert abs(hit.s - 0.8) < 0.05 and np.linalg.norm(hit.point - p) < 0.02
    # a ray through empty sky above the tree hits nothing
    cam, (o, d) = _aim_at(m, np.array([2.5, 6.0, 0.0]))
    assert pick(m, st, o, d, np.radians(cam.fov_deg) / SIZE[1]) is None


@pytest.mark.parametrize("dynamics, back_s", [
    ({"model": "paper"}, 2.0),
    ({}, 4.0),  # the default: full, the trunk swaying
    pytest.param({"fix_roots": True}, 4.0, marks=pytest.mark.xfail(
        strict=True, raises=SimulationError,
        reason="open: the pull on the full model with the trunk held goes non-finite at 1.1 s (the pull's "
               "spring is sized from the branches' own springs and masses, not the coupled tree's)")),
])
def test_the_pull_writes_only_force_ext_and_follows_the_target_then_rings_down(dynamics, back_s):
    """Held 2 s, released, it swings back through where it was within
    ``back_s`` and dies down. The full model's limb swings with the whole
    tree (its trunk free), slower and farther (measured: 0.99 of the way to
    the target, back to 0.2 of its largest swing in 4 s, not in 2); the
    paper's limb on its own spring comes back within 2 s."""
    scene = Scene.from_preset("small", wind=WindParams(speed=0.0, turbulence=0.0), **dynamics)
    m, st = scene.model, scene.state
    i = _limb(m)
    p = st.pos[i] + 0.8 * (st.tip[i] - st.pos[i])
    cam, (o, d) = _aim_at(m, p)
    hit = pick(m, st, o, d, np.radians(cam.fov_deg) / SIZE[1])
    pull = Pull.in_scene(scene, hit, np.asarray(cam.target) - cam.eye)
    target = hit.point + 0.3 * cam.view()[0, :3]  # 30 cm to the right on screen
    pull.aim(cam.eye, (target - cam.eye) / np.linalg.norm(target - cam.eye))
    assert np.linalg.norm(pull.target - target) < 1e-9
    # apply() reads the state and writes its two rows of force_ext, nothing else
    before = {k: np.array(getattr(st, k), copy=True) for k in ("u", "v", "rot", "pos", "tip")}
    f = pull.apply(st, PULL_STEP_S)
    for k, a in before.items():
        assert np.array_equal(a, getattr(st, k)), k
    rows = np.flatnonzero(np.abs(st.force_ext).sum(1) > 0)
    assert set(rows) <= {i, int(m.branch_parent[i])} and i in rows
    assert np.allclose(st.force_ext[rows].sum(0), f)  # the loads add up to the spring's force
    # held for 2 s the point goes a good part of the way toward the target
    for _ in range(60):
        advance_pulled(scene, pull, 1 / 30)
    moved = float((pull.point(st) - hit.point) @ (target - hit.point)) / 0.3 ** 2
    assert moved > 0.3, moved
    assert np.isfinite(st.u).all()
    pull.release(st)
    assert not st.force_ext.any()
    swing = []
    for _ in range(180):  # 6 s of ringing down in still air
        advance_pulled(scene, None, 1 / 30)
        swing.append(np.linalg.norm(pull.point(st) - hit.point))
    swing = np.array(swing)
    n = int(round(back_s * 30))
    assert swing[:n].min() < 0.3 * swing[:60].max()  # it swings back through where it was
    assert swing[-45:].max() < 0.6 * swing[:60].max()  # and the swing dies down
