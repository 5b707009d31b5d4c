"""The viewer's pull (``treesway.render.pull``) without a window: picking a
branch with a ray, the spring's loads entering through ``State.force_ext``
only, the branch following the target and ringing down after release."""

from __future__ import annotations

import numpy as np
import pytest

from treesway.dynamics.state import rest_state
from treesway.render.camera import camera_for, fit_aspect
from treesway.render.pull import (
    PULL_DAMPING,
    PULL_DAMPING_DT,
    PULL_OMEGA_DT,
    PULL_STEP_S,
    Pick,
    Pull,
    advance_pulled,
    mouse_ray,
    pick,
)
from treesway.scene import Scene
from treesway.threads import one_blas_thread
from treesway.trees.modes import joint_axes, mass_matrix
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
    ({"fix_roots": True}, 4.0),  # full, the trunk held
])
def test_the_pull_writes_only_force_ext_and_follows_the_target_then_rings_down(dynamics, back_s):
    """Held 2 s, released, it swings back through where it was within
    ``back_s`` and dies down. The paper's limb on its own spring comes back
    within 2 s (measured: 0.58 of the way to the target). In the full model
    the spring is 2x the coupled tree's stiffness at the point: with the trunk
    free the limb swings with the whole tree (0.65 of the way; back through
    where it was within 4 s, not 2), with it held 0.47 of the way (the pull
    went non-finite at 1.1 s while it was sized from the branches' own
    springs and masses)."""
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


MODELS = [pytest.param({"model": "paper"}, id="paper"), pytest.param({}, id="full"),
          pytest.param({"fix_roots": True}, id="full-trunk-held")]


@pytest.mark.parametrize("fps", [24, 60])
@pytest.mark.parametrize("dynamics", MODELS)
def test_the_pull_stays_finite_and_bounded_at_the_frame_steps_users_use(dynamics, fps):
    """On the longest limb (0.8 of its length) and on the stiffest twig (0.9),
    held 1.5 s toward a target 30 cm (at most a branch's length) to the right
    at 1/24 s and 1/60 s frames: the spring's ``omega h`` on the point's
    lightest mass is at most PULL_OMEGA_DT and ``c h / m_min`` at most
    PULL_DAMPING_DT, the force stays well below its cap (the pull sized from
    the branches' own springs and masses chattered at its cap in the full
    model and went non-finite with the trunk held), the point stays within
    1.5x the target's distance of where it was and the state is finite, held
    and after release (measured: at most 0.42 of the cap, 1.17x the distance,
    the paper's twig)."""
    m = _still_small().model
    twig = int(np.argmax(np.where(m.branch_n_children == 0, m.branch_frequency_hz, 0.0)))
    for i, s in ((_limb(m), 0.8), (twig, 0.9)):
        scene = Scene.from_preset("small", wind=WindParams(speed=0.0, turbulence=0.0), **dynamics)
        st = scene.state
        p = st.pos[i] + s * (st.tip[i] - st.pos[i])
        cam, (o, d) = _aim_at(m, p)
        hit = pick(m, st, o, d, np.radians(cam.fov_deg) / SIZE[1])
        assert hit is not None and hit.branch == i
        pull = Pull.in_scene(scene, hit, np.asarray(cam.target) - cam.eye)
        assert pull.step_s <= PULL_STEP_S
        assert pull.omega_dt <= PULL_OMEGA_DT * (1 + 1e-12)
        assert np.sqrt(pull.stiffness / pull.min_mass) * pull.step_s == pytest.approx(pull.omega_dt)
        assert pull.damping * pull.step_s / pull.min_mass <= PULL_DAMPING_DT * (1 + 1e-12)
        dist = min(0.3, float(m.branch_length[i]))
        target = hit.point + dist * cam.view()[0, :3]
        pull.aim(cam.eye, (target - cam.eye) / np.linalg.norm(target - cam.eye))
        for _ in range(int(1.5 * fps)):
            advance_pulled(scene, pull, 1 / fps)
            assert np.linalg.norm(pull.force) < 0.9 * pull.max_force, (i, scene.time)
            assert np.linalg.norm(pull.point(st) - hit.point) < 1.5 * dist, (i, scene.time)
        moved = float((pull.point(st) - hit.point) @ (target - hit.point)) / dist ** 2
        assert moved > 0.3, (i, moved)  # and it still follows the target
        pull.release(st)
        for _ in range(fps):
            advance_pulled(scene, None, 1 / fps)
        assert np.isfinite(st.u).all() and np.isfinite(st.v).all()


def _pull_step_map(model, fix_roots, pull, n_sub):
    """The linearised full model under a pull, one pull step: ``M``, ``K``
    (trees.modes) and the structural damping ``C``, ``n_sub`` implicit
    midpoint sub-steps (the kernels' rule) under the force held from the step's
    start, ``F = -k x - c (x - x_prev) / h`` at the point (``x = J u``); the
    state (u, v, x_prev). Still air (the planes' drag would only add damping)."""
    M, K, moving = mass_matrix(model, fix_roots)
    C = np.repeat(model.branch_damping[moving], 2)
    col = np.full(model.n_branch, -1)
    col[moving] = np.arange(moving.size)
    w = joint_axes(model)
    x = model.branch_base[pull.branch] + model.branch_frame[pull.branch] @ pull.local
    nd = M.shape[0]
    J = np.zeros((3, nd))
    b = pull.branch
    while b >= 0:
        if col[b] >= 0:
            for e in range(2):
                J[:, 2 * col[b] + e] = np.cross(w[b, e], x - model.branch_base[b])
        b = int(model.branch_parent[b])
    H = pull.step_s
    h = H / n_sub
    Ai = np.linalg.inv(M + h / 2 * np.diag(C) + h * h / 4 * np.diag(K))
    Wu, Wv = -Ai * K[None, :], -Ai @ np.diag(C + h / 2 * K)
    S = np.block([[np.eye(nd) + h * h / 2 * Wu, h * np.eye(nd) + h * h / 2 * Wv], [h * Wu, np.eye(nd) + h * Wv]])
    SQ = np.vstack([h * h / 2 * Ai, h * Ai])
    P, PQ = np.eye(2 * nd), np.zeros((2 * nd, nd))
    for _ in range(n_sub):
        P, PQ = S @ P, S @ PQ + SQ
    k, c = pull.stiffness, pull.damping
    Ju = np.hstack([J, np.zeros((3, nd))])
    top = np.hstack([P - PQ @ J.T @ ((k + c / H) * Ju), PQ @ J.T * (c / H)])
    return np.vstack([top, np.hstack([Ju, np.zeros((3, 3))])])


def _radius(a):
    return float(np.abs(np.linalg.eigvals(a)).max())


@pytest.mark.parametrize("fix_roots", [False, True])
def test_the_linearised_full_tree_under_the_pull_is_stable_at_every_branch(fix_roots):
    """The cause, in the linearised full model of the small tree (the
    kernels' implicit midpoint rule under the pull's force held over each
    pull step): sized from the branches' own springs and masses the pull on
    the longest limb grows 1.42x a step with the trunk held (1.32x free),
    its damping 247 N s/m on a point whose lightest apparent mass is 0.095 kg
    (c h / m = 10.8); sized from the coupled tree, bounded in omega h, it is
    stable at every branch."""
    sim = Scene.from_preset("small", wind=WindParams(speed=0.0, turbulence=0.0), fix_roots=fix_roots).sim
    m = sim.model
    st = rest_state(m)
    view = np.array([0.0, 0.0, -1.0])

    def pull_at(i, s, mechanics):
        x = m.branch_base[i] + s * m.branch_length[i] * m.branch_frame[i, :, 1]
        return Pull(m, st, Pick(branch=i, s=s, point=x, depth=1.0), view, fix_roots, mechanics)

    limb = _limb(m)
    old = pull_at(limb, 0.8, "paper")  # the per-branch sizing the full model's pull had
    assert old.damping == pytest.approx(246.86 if fix_roots else 207.18, rel=1e-3)
    with one_blas_thread():  # small matrices: a threaded BLAS only waits on the other work here
        assert _radius(_pull_step_map(m, fix_roots, old, sim.substeps(old.step_s)[0])) > 1.25
        worst = 0.0
        for i in range(m.n_branch):
            if fix_roots and m.branch_parent[i] < 0:
                continue
            for s in (0.5, 1.0):
                pull = pull_at(i, s, "full")
                worst = max(worst, _radius(_pull_step_map(m, fix_roots, pull, sim.substeps(pull.step_s)[0])))
    assert worst < 1.0, worst


def _free_mass_radius(omega_h, b):
    """Spectral radius of the pull's step on a free mass: the force
    ``-k x - c (x - x_prev) / h`` held over each step (``a = (omega h)^2``,
    ``b = c h / m``), state (x, h v, x_prev)."""
    a = omega_h ** 2
    return _radius(np.array([[1 - (a + b) / 2, 1, b / 2], [-(a + b), 1, b], [1, 0, 0]]))


def test_the_pull_step_bounds_are_inside_the_free_mass_stability_region():
    """PULL_OMEGA_DT with any damping from the damping ratio's (on the lightest
    mass) to PULL_DAMPING_DT is stable on a free mass; past about 0.83 no
    damping is (why the step is bounded)."""
    for wh in np.linspace(0.01, PULL_OMEGA_DT, 25):
        for b in np.linspace(2 * PULL_DAMPING * wh, PULL_DAMPING_DT, 9):
            assert _free_mass_radius(wh, b) < 1.0, (wh, b)
    assert _free_mass_radius(0.8, 1.4 * 0.8) > 1.0
    assert min(_free_mass_radius(0.85, b) for b in np.linspace(0.0, 3.0, 301)) > 1.0
