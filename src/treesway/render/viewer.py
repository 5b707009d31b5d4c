"""``treesway view``: the swaying tree in a window (moderngl-window, pyglet).

Mouse: left-drag orbits, right-drag pans, the wheel zooms. In pull mode (P),
left-drag on a branch pulls it toward the cursor with a spring (a load at
its tip, through ``State.force_ext``: :mod:`treesway.render.pull`); let go
and it rings down. Left-drag off the tree still orbits.
Keys:
    Left/Right   wind direction -/+ 15 degrees
    Up/Down      wind speed +/- 0.5 m/s
    T / G        turbulence +/- 0.2 m/s (the atmospheric wind: its intensity +/- 0.05)
    B / V        beta +/- 0.25 (the paper wind's; the atmospheric wind has none)
    M            method aero <-> spring
    L            foliage leafy <-> leafless
    Space        pause / run;  S  one frame step while paused
    R            reset (tree at rest, time 0, camera)
    C            next camera preset
    P            pull mode on / off
    F12          screenshot (PNG) into --screenshot-dir
    H            help on screen;  Q / Esc  quit
The simulation advances by the real frame time (at most 1/20 s a frame), so
motion runs in real time whatever the frame rate.
"""

from __future__ import annotations

import io
import sys
import textwrap
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from treesway.dynamics import DynamicsParams
from treesway.model import TreeModel, without_leaves
from treesway.validate import ParameterError, SimulationError, printable
from treesway.wind import WindParams, turbulence_used

MOTION_LOD_REST_S = 1.0
"""The viewer chooses the trees that step reduced skeletons again once the
camera has rested this long after a move, s (it rebuilds the simulator)."""

HELP = ("Left/Right wind dir   Up/Down speed   T/G turbulence   B/V beta\n"
        "M method   L leaves   W wind sheen   Space pause   S step\n"
        "R reset   C camera   F12 shot   Q quit\n"
        "P pull mode: drag a branch, let go: it rings down")  # (short lines: a small window wraps fewer)


class _Screen:
    """The window's framebuffer, shaped like a RenderTarget."""

    def __init__(self, wnd):
        self.wnd = wnd

    @property
    def size(self):
        return tuple(self.wnd.buffer_size)

    def use(self):
        self.wnd.fbo.use()

    def clear(self):
        self.wnd.fbo.use()
        self.wnd.fbo.clear(0.6, 0.7, 0.85, 1.0, depth=1.0)


def save_screenshot(folder: Path, start: int, png: bytes) -> tuple[Path, int]:
    """Save an F12 screenshot as ``folder/treesway-NNNN.png``, NNNN the first
    free number from ``start``: an existing file (or link) of that name is
    never replaced, even one made a moment ago by another viewer
    (:func:`treesway.fileio.write_new_numbered`). Returns the path and NNNN."""
    from treesway.fileio import write_new_numbered

    return write_new_numbered(folder, "treesway-{:04d}.png", start, png)


def run_viewer(model: TreeModel, wind: WindParams, dynamics: DynamicsParams, seed: int = 0,
               size: tuple[int, int] = (1280, 720), camera: str = "front", samples: int = 0,
               leaves: bool = True, arrow: bool = True, screenshot_dir: Path = Path("."),
               cpu_leaves: bool = False, shadows: bool = True, lod_distance: float | None = 40.0,
               pull_log: Path | None = None, motion_lod: int = 2, lod_marks: Any = None,
               leaf_params: Any = None, wind_sheen: bool = True, keep_full: Any = None) -> int:
    """Open the viewer window; returns an exit code when it closes. With
    ``pull_log``, every frame after the first pull is written there when the
    window closes, one JSON object a line: ``t`` (s), ``branch``, ``held``,
    ``point`` (the picked point, world m), ``target`` (the cursor's, or
    null), ``rest`` (where the point was picked) and ``force_N``.
    ``motion_lod``: twig generations the trees beyond ``lod_distance`` drop
    from their motion (reduced skeletons, chosen again when the camera has
    rested for :data:`MOTION_LOD_REST_S` after a move; 0: none), and the
    trees of ``lod_marks`` (a scene file's ``lod`` marks) always; those of
    ``keep_full`` (its ``lod = false``) never for their distance.
    ``leaf_params``: the leaves' :class:`~treesway.leaves.LeafParams`
    (None: the defaults). ``wind_sheen``: the gusts as paler foliage
    (:mod:`treesway.render.sheen`)."""
    import moderngl_window as mglw

    from treesway.scene import Scene
    from treesway.scene.scene import compile_wait_s

    from .camera import PRESETS, SCENE_PRESETS, camera_for, fit_aspect, fit_factor
    from .lod import far_trees
    from .overlay import Overlay
    from .pull import Pull, advance_pulled, mouse_ray, pick
    from .renderer import TreeRenderer

    leafless_model = without_leaves(model) if model.has_leaves else model

    class Viewer(mglw.WindowConfig):
        gl_version = (3, 3)
        title = "treesway"
        window_size = size
        aspect_ratio = None  # type: ignore[assignment]  # free aspect: the camera refits
        resizable = True
        vsync = False
        samples = 0

        def __init__(self, **kw):
            super().__init__(**kw)
            self.wind_params = wind
            self.dyn = dynamics
            self.leafy = leaves and model.has_leaves
            self.screen = _Screen(self.wnd)
            self.cam_names = [*PRESETS, *SCENE_PRESETS]
            self.cam_index = self.cam_names.index(camera) if camera in self.cam_names else 0
            self.camera = camera_for(model, camera)
            self._lod_camera = self._lod_last = self._view_key()
            self._lod_still = time.perf_counter()
            self.scene = self._new_scene(None)
            self.renderer = TreeRenderer(self.ctx, model, seed=seed, show_arrow=arrow, cpu_leaves=cpu_leaves,
                                         shadows=shadows, lod_distance=lod_distance, wind_sheen=wind_sheen)
            self.overlay = Overlay(self.ctx, font_px=16)
            self.paused = False
            self.step_once = False
            self.show_help = False
            self.fps = 0.0
            self._frames = 0
            self._fps_t = time.perf_counter()
            self._readout = ""
            self.shots = 0
            self.message = ""
            self.pull_mode = False
            self.pull: Pull | None = None
            self.pulled: Pull | None = None  # the last branch pulled (logged while it rings down)
            self.log: list[str] = []
            self._message_until = 0.0
            self.failed: str | None = None  # a SimulationError: shown instead of the torn tree
            # M to a method whose kernels numba has still to compile: the switch waits a frame, so that the
            # window says so before it freezes for the compile (half a minute)
            self._pending_dyn: DynamicsParams | None = None
            self._pending_frames = 0

        def _new_scene(self, state):
            """A scene from ``state`` (None: at rest), its far trees reduced
            by the camera now (one simulator built, not two)."""
            m = model if self.leafy else leafless_model
            marks = self._lod_marks()
            return Scene(m, self.wind_params, self.dyn, leaves=leaf_params, seed=seed, state=state,
                         motion_lod=marks, lod_levels=max(1, motion_lod))

        def _lod_marks(self):
            """The trees to step reduced: a scene file's marked ones and those
            beyond ``lod_distance`` from the camera as the renderer fits it
            to the window (None: none)."""
            self._lod_camera = self._view_key()
            if motion_lod <= 0:
                return None
            marks = np.zeros(model.n_tree, np.bool_)
            if lod_distance is not None:
                w, h = self.screen.size
                aspect = w / max(h, 1)
                marks |= far_trees(model, fit_aspect(self.camera, aspect).eye, lod_distance * fit_factor(aspect),
                                   keep_full)
            if lod_marks is not None:
                marks |= True if lod_marks is True else np.asarray(lod_marks, np.bool_)
            return marks if marks.any() else None

        def _view_key(self):
            """What the far trees are chosen by: the camera and how far the
            window's shape steps it back (a resize moves both switches)."""
            w, h = self.screen.size
            return self.camera, round(fit_factor(w / max(h, 1)), 6)

        def _motion_lod(self) -> None:
            """Choose the reduced trees again, by the camera now."""
            self.scene.set_motion_lod(self._lod_marks(), max(1, motion_lod))

        def _motion_lod_when_rested(self, now: float) -> None:
            """Choose the reduced trees again once the camera has rested
            :data:`MOTION_LOD_REST_S` after a move (it rebuilds the simulator:
            not while the user drags, nor while a branch is held)."""
            key = self._view_key()
            if key != self._lod_last:
                self._lod_last, self._lod_still = key, now
            elif (key != self._lod_camera and now - self._lod_still >= MOTION_LOD_REST_S
                  and self.pull is None):
                self._motion_lod()

        def _rebuild(self):
            self.scene = self._new_scene(self.scene.state)

        def on_render(self, t: float, frametime: float):
            if self._pending_dyn is not None and self._pending_frames >= 2:  # the message is on the screen
                self.dyn, self._pending_dyn = self._pending_dyn, None
                self._rebuild()
                self.scene.advance(1e-3)  # the compile, here, while the message shows
                self.message = f"{self.dyn.method} method: kernels compiled"
                self._message_until = time.perf_counter() + 2.0
            if self.failed is None and (not self.paused or self.step_once):
                dt = min(max(frametime, 1e-3), 0.05) if not self.step_once else 1 / 30
                try:
                    advance_pulled(self.scene, self.pull, dt)
                except SimulationError as e:
                    self.failed = str(e)
                self.step_once = False
                self._log_pull()
            if self.failed is not None:  # never draw a non-finite state
                self.screen.clear()
                w, h = self.screen.size
                text = "\n".join(["simulation stopped:", *textwrap.wrap(self.failed, 72), "R: reset   Q: quit"])
                self.overlay.draw(text, (w, h), 10, 10, "tl")
                return
            self.renderer.show_leaves = self.leafy
            w, h = self.screen.size
            if lod_distance is not None:  # the camera steps back in a narrow window, the detail's switch with it
                self.renderer.set_lod_distance(lod_distance * fit_factor(w / max(h, 1)))
            self.renderer.update(self.scene)
            self.screen.clear()
            self.renderer.render(fit_aspect(self.camera, w / max(h, 1)), self.screen, (0, 0, w, h))
            self._frames += 1
            if self._pending_dyn is not None:
                self._pending_frames += 1
            now = time.perf_counter()
            self._motion_lod_when_rested(now)
            if now - self._fps_t > 0.5:
                self.fps = self._frames / (now - self._fps_t)
                self._frames, self._fps_t = 0, now
                wp = self.wind_params
                paused = "   PAUSED" if self.paused else ""
                paused += "   PULL MODE" if self.pull_mode else ""
                foliage = "leafy" if self.leafy else "leafless"
                lod = self.scene.lod
                if lod is not None:
                    foliage += f", {int(lod.trees.sum())}/{self.scene.model.n_tree} trees reduced"
                if self.leafy and not self.renderer.sheen_shown:
                    foliage += ", no sheen"
                if wp.model == "atmospheric":  # (its turbulence is its intensity; it has no beta)
                    turb, _, intensity = turbulence_used(wp)
                    gusts = f"atmospheric, intensity {intensity:.2f} ({turb:.1f} m/s)"
                else:
                    gusts = f"turbulence {wp.turbulence:.1f} m/s, beta {wp.beta:.2f}"
                self._readout = (f"{self.fps:5.1f} fps   t = {self.scene.time:6.1f} s{paused}\n"
                                 f"{self.dyn.method} ({self.scene.sim.params.model}), {foliage}   wind "
                                 f"{wp.speed:.1f} m/s toward "
                                 f"{round(wp.direction_deg % 360.0) % 360:.0f} deg\n{gusts}   (H: keys)")
            if self._readout:
                self.overlay.draw(self._readout, (w, h), 10, 10, "tl")
            bottom = h - 10
            if self.show_help:
                _, help_h = self.overlay.draw(HELP, (w, h), 10, bottom, "bl")
                bottom -= help_h + 6  # a message goes above the help, not over it
            if self.message and time.perf_counter() < self._message_until:
                self.overlay.draw(self.message, (w, h), w // 2, bottom, "bc")

        def _wind(self, **kw):
            self.wind_params = replace(self.wind_params, **kw).validated()
            self._rebuild()

        def on_key_event(self, key, action, modifiers):
            k = self.wnd.keys
            if action != k.ACTION_PRESS:
                return
            wp = self.wind_params
            if key == k.LEFT:
                self._wind(direction_deg=(wp.direction_deg - 15.0) % 360.0)
            elif key == k.RIGHT:
                self._wind(direction_deg=(wp.direction_deg + 15.0) % 360.0)
            elif key == k.UP:
                self._wind(speed=min(wp.speed + 0.5, 40.0))
            elif key == k.DOWN:
                self._wind(speed=max(wp.speed - 0.5, 0.0))
            elif key in (k.T, k.G) and wp.model == "atmospheric":  # its turbulence is its intensity
                step = 0.05 if key == k.T else -0.05
                self._wind(intensity=min(max(turbulence_used(wp)[2] + step, 0.0), 2.0))
            elif key == k.T:
                self._wind(turbulence=min(wp.turbulence + 0.2, 20.0))
            elif key == k.G:
                self._wind(turbulence=max(wp.turbulence - 0.2, 0.0))
            elif key in (k.B, k.V) and wp.model == "atmospheric":
                self.message = "no beta: the atmospheric wind has Mann's spectrum (T/G change its intensity)"
                self._message_until = time.perf_counter() + 3.0
            elif key == k.B:
                self._wind(beta=min(wp.beta + 0.25, 6.0))
            elif key == k.V:
                self._wind(beta=max(wp.beta - 0.25, 0.0))
            elif key == k.M and self._pending_dyn is None:
                other = "spring" if self.dyn.method == "aero" else "aero"  # as that method runs alone
                new = dynamics if other == dynamics.method else dynamics.variant(method=other)
                wait = compile_wait_s(new.method, model.n_tree, self.leafy, new.model)
                if wait:
                    self._pending_dyn, self._pending_frames = new, 0
                    self.message = (f"{other} method: compiling its kernels, once, about {wait} s (the window "
                                    "waits) ...")
                    self._message_until = time.perf_counter() + 3600.0
                else:
                    self.dyn = new
                    self._rebuild()
            elif key == k.L and model.has_leaves:
                self.leafy = not self.leafy
                self._rebuild()
            elif key == k.W:
                self._toggle_sheen()
            elif key == k.SPACE:
                self.paused = not self.paused
            elif key == k.S:
                self.step_once = True
            elif key == k.R:
                self.pull = self.pulled = None
                self.failed = None
                self.camera = camera_for(model, self.cam_names[self.cam_index])
                self.scene = self._new_scene(None)
            elif key == k.P:
                self.pull_mode = not self.pull_mode
                if not self.pull_mode:
                    self._let_go()
            elif key == k.C:
                self.cam_index = (self.cam_index + 1) % len(self.cam_names)
                self.camera = camera_for(model, self.cam_names[self.cam_index])
                self.message = f"camera: {self.cam_names[self.cam_index]}"  # (the --camera name of the view)
                self._message_until = time.perf_counter() + 2.0
            elif key == k.H:
                self.show_help = not self.show_help
            elif key == k.F12:
                self.try_screenshot()
            elif key in (k.Q, k.ESCAPE):
                self.wnd.close()
            self._fps_t = 0.0  # refresh the readout now

        def _toggle_sheen(self) -> None:
            """W: hide or show the wind sheen (a view opened with ``--wind-sheen off`` has none to show:
            it says so)."""
            r = self.renderer
            if r.wind_sheen:
                r.sheen_shown = not r.sheen_shown
                self.message = f"wind sheen {'on' if r.sheen_shown else 'off'}"
            else:
                self.message = "no wind sheen: this view was opened with --wind-sheen off"
            self._message_until = time.perf_counter() + 2.0

        def try_screenshot(self) -> None:
            """F12: a screenshot, or -- if it cannot be written -- say so on
            stderr and in the window, and keep running."""
            try:
                path = self.screenshot()
            except (OSError, ValueError) as e:
                reason = getattr(e, "strerror", None) or " ".join(str(e).split())
                self.message = f"screenshot not saved: cannot write into {str(screenshot_dir)!r} ({reason})"
                print(f"treesway view: warning: {printable(self.message)}", file=sys.stderr, flush=True)
            else:
                self.message = f"saved {path}"
            self._message_until = time.perf_counter() + 4.0

        def screenshot(self) -> Path:
            from PIL import Image

            w, h = self.screen.size
            # the window's size now: the framebuffer object keeps the size it was opened with
            data = self.wnd.fbo.read(viewport=(0, 0, w, h), components=3, alignment=1)
            img = np.frombuffer(data, np.uint8).reshape(h, w, 3)[::-1]
            buf = io.BytesIO()
            Image.fromarray(np.ascontiguousarray(img)).save(buf, format="PNG")
            path, n = save_screenshot(screenshot_dir, self.shots, buf.getvalue())
            self.shots = n + 1
            return path

        def _ray(self, x, y):
            w, h = self.wnd.size
            return mouse_ray(fit_aspect(self.camera, w / max(h, 1)), w, h, x, y)

        def on_mouse_press_event(self, x, y, button):
            if not self.pull_mode or button != 1:
                return
            w, h = self.wnd.size
            origin, direction = self._ray(x, y)
            cam = fit_aspect(self.camera, w / max(h, 1))
            hit = pick(self.scene.model, self.scene.state, origin, direction,
                       np.radians(cam.fov_deg) / max(h, 1))
            if hit is not None:
                self._let_go()
                self.pull = self.pulled = Pull.in_scene(self.scene, hit, np.asarray(cam.target) - cam.eye)
                self.pull.aim(origin, direction)

        def on_mouse_release_event(self, x, y, button):
            if button == 1:
                self._let_go()

        def _let_go(self):
            if self.pull is not None:
                self.pull.release(self.scene.state)
                self.pull = None

        def _log_pull(self):
            p = self.pulled
            if pull_log is None or p is None:
                return
            import json

            held = self.pull is p
            self.log.append(json.dumps({
                "t": round(self.scene.time, 5), "branch": p.branch, "held": held,
                "point": [round(float(v), 6) for v in p.point(self.scene.state)],
                "target": [round(float(v), 6) for v in p.target] if held else None,
                "rest": [round(float(v), 6) for v in p.rest], "force_N": [round(float(v), 4) for v in p.force]}))

        def _write_log(self):
            if pull_log is not None and self.log:
                from treesway.fileio import atomic_write_bytes

                atomic_write_bytes(pull_log, ("\n".join(self.log) + "\n").encode(), name="--pull-log")

        def on_close(self):
            self._write_log()

        def on_mouse_drag_event(self, x, y, dx, dy):
            if self.pull is not None:
                self.pull.aim(*self._ray(x, y))
                return
            buttons = self.wnd.mouse_states
            if getattr(buttons, "right", False) or getattr(buttons, "middle", False):
                self.camera = self.camera.pan(-dx / 800.0, dy / 800.0)
            else:
                self.camera = self.camera.orbit(-dx * 0.3, dy * 0.3)

        def on_mouse_scroll_event(self, x_offset, y_offset):
            self.camera = self.camera.zoom(0.9 ** y_offset)

    Viewer.samples = samples
    import logging

    Viewer.log_level = logging.WARNING  # (moderngl-window's INFO lines, versions and the fps at exit, are not ours)
    try:
        mglw.run_window_config(Viewer, args=["--window", "pyglet"])
    except ParameterError as e:  # a value refused while running: say which, not "no window"
        print(f"treesway view: error: {printable(e)}", file=sys.stderr)
        return 2
    except Exception as e:  # no usable display / GL in the window system
        import os

        msg = " ".join(str(e).split()) or type(e).__name__
        display = os.environ.get("DISPLAY")
        if display and "None" in msg:  # pyglet names the display it could not reach 'None'
            msg = msg.replace('"None"', repr(display)).replace("None", repr(display))
        print(f"treesway view: error: cannot open a window ({printable(msg)}); for headless video use "
              "`treesway render -o out/treesway.mp4`", file=sys.stderr)
        return 1
    return 0
