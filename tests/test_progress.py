"""What a user sees of long work when stderr is not a terminal (a log, a
pipe, CI): the compile line of a first run, and plain progress lines -- a
start line, a line every few seconds, a last line -- instead of a tqdm bar;
nothing at all for a short run."""

import json
import re
import time

import pytest

from treesway import progress
from treesway.cli.main import main
from treesway.scene import Scene, warm_up
from treesway.scene import scene as scene_mod


@pytest.fixture
def quick_lines(monkeypatch):
    """Progress lines at a test's pace: the start line after 0.3 s, a line at most every 0.5 s."""
    monkeypatch.setattr(progress, "START_AFTER_S", 0.3)
    monkeypatch.setattr(progress, "INTERVAL_S", 0.5)


@pytest.fixture
def slow_frames(monkeypatch):
    """Each frame step takes at least 10 ms of wall time, so a run's length is known."""
    real = Scene.advance

    def advance(self, dt):
        time.sleep(0.01)
        real(self, dt)

    monkeypatch.setattr(Scene, "advance", advance)


@pytest.fixture
def warm(monkeypatch):
    """The kernels compiled and the compile line already said: only progress on stderr."""
    for method in ("aero", "spring"):
        warm_up(method, 1, leaves=True)
    monkeypatch.setattr(scene_mod, "_SAID", [True])


LINE = r"{what}: (\d+)/{total} frames, (\d+) %, \d+ s"


def _check_lines(err: str, what: str, total: int) -> None:
    lines = [x for x in err.splitlines() if x.startswith(f"{what}:")]
    assert lines, err
    assert lines[0] == f"{what}: {total} frames ...", lines[0]  # the start line
    middle = [re.fullmatch(LINE.format(what=re.escape(what), total=total) + r"(, about \d+ s left)?", x)
              for x in lines[1:-1]]
    assert all(m.group(3) for m in middle[1:]), lines  # (the first may come before the pace is known)
    assert middle and all(middle), lines  # at least one progress line, each of this form
    done = [int(m.group(1)) for m in middle]
    assert done == sorted(done) and 0 < done[0] < total, done
    assert all(int(m.group(2)) == round(100 * int(m.group(1)) / total) for m in middle), lines
    assert re.fullmatch(LINE.format(what=re.escape(what), total=total) + ", done", lines[-1]), lines[-1]
    assert lines[-1].startswith(f"{what}: {total}/{total} frames, 100 %")
    assert "\r" not in err  # no bar drawn into the log


def test_simulate_off_a_terminal_prints_a_start_line_and_progress_lines(capsys, quick_lines, slow_frames, warm):
    assert main(["simulate", "--preset", "small", "--seconds", "2", "--dt", "0.01", "--json"]) == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out)["seconds"] == pytest.approx(2.0)  # stdout stays the JSON alone
    _check_lines(cap.err, "simulate", 200)


def test_export_off_a_terminal_prints_progress_lines_of_the_bake(tmp_path, capsys, quick_lines, slow_frames, warm):
    out = tmp_path / "clip.npz"
    assert main(["export", "--preset", "small", "--seconds", "2", "--fps", "100", "--warmup", "0",
                 "-o", str(out)]) == 0
    _check_lines(capsys.readouterr().err, "export: baking", 201)
    assert out.is_file()


def test_the_bakes_progress_says_its_count_holds_the_warm_up(tmp_path, capsys, quick_lines, slow_frames, warm):
    """``export: baking: 106 frames`` came before ``wrote ...: 31 frames``: the
    75 others were the warm-up, unsaid."""
    out = tmp_path / "clip.npz"
    assert main(["export", "--preset", "small", "--seconds", "2", "--fps", "100", "--warmup", "1",
                 "-o", str(out)]) == 0
    _check_lines(capsys.readouterr().err, "export: baking (100 warm-up frames, then the clip's 201)", 301)


def test_render_off_a_terminal_prints_progress_lines(tmp_path, capsys, ctx, quick_lines, slow_frames, warm):
    out = tmp_path / "frames"
    assert main(["render", "--preset", "small", "--seconds", "1.5", "--fps", "100", "--size", "32x32",
                 "--warmup", "0", "-o", str(out)]) == 0
    _check_lines(capsys.readouterr().err, "render", 150)


def test_quiet_and_short_runs_print_no_progress(tmp_path, capsys, monkeypatch, slow_frames, warm):
    # a run shorter than the start line's delay prints nothing on stderr (the delay 5 s here, not 1 s, so a
    # loaded machine cannot stretch these runs past it)
    monkeypatch.setattr(progress, "START_AFTER_S", 5.0)
    assert main(["simulate", "--preset", "small", "--seconds", "0.3", "--dt", "0.01"]) == 0
    assert capsys.readouterr().err == ""
    assert main(["export", "--preset", "small", "--seconds", "0.3", "--fps", "100", "--warmup", "0",
                 "-o", str(tmp_path / "a.npz")]) == 0
    assert capsys.readouterr().err == ""


def test_quiet_prints_no_progress_on_a_long_run(tmp_path, capsys, quick_lines, slow_frames, warm):
    assert main(["export", "--preset", "small", "--seconds", "1", "--fps", "100", "--warmup", "0", "--quiet",
                 "-o", str(tmp_path / "a.npz")]) == 0
    assert capsys.readouterr().err == ""


def test_lines_are_rate_limited(capsys, monkeypatch):
    monkeypatch.setattr(progress, "START_AFTER_S", 0.0)
    monkeypatch.setattr(progress, "INTERVAL_S", 3600.0)
    bar = progress.bar(total=10_000, desc="work", unit="step")
    time.sleep(0.2)  # the start line's timer fires
    for _ in range(10_000):
        bar.update(1)
    bar.close()
    lines = capsys.readouterr().err.splitlines()
    # the start line and the last: no line per step, however many steps
    assert lines[0] == "work: 10000 steps ..." and len(lines) == 2, lines
    assert lines[1].startswith("work: 10000/10000 steps, 100 %") and lines[1].endswith(", done")


def test_an_unfinished_run_has_no_done_line_and_a_disabled_bar_says_nothing(capsys, monkeypatch):
    monkeypatch.setattr(progress, "START_AFTER_S", 0.0)
    bar = progress.bar(total=10, desc="work", unit="frame")
    time.sleep(0.2)
    bar.update(3)
    bar.close()  # an error stopped the work at 3 of 10
    assert capsys.readouterr().err.splitlines() == ["work: 10 frames ..."]
    with progress.bar(total=10, desc="quiet", enabled=False) as b:
        time.sleep(0.2)
        b.update(10)
    assert capsys.readouterr().err == ""


def test_a_first_run_says_it_compiles_off_a_terminal_once(capsys, monkeypatch):
    warm_up("aero", 1, leaves=True)
    warm_up("aero", 2, leaves=False)
    monkeypatch.setattr(scene_mod, "_WARMED", set())
    monkeypatch.setattr(scene_mod, "_SAID", [False])
    monkeypatch.setattr(scene_mod, "_kernels_cached", lambda parts: False)  # as with an empty cache
    warm_up("aero", 1, leaves=True)
    err = capsys.readouterr().err
    est = scene_mod.COMPILE_S["aero-tree"] + scene_mod.COMPILE_S["leaves"]
    assert err.startswith(f"compiling kernels, once, about {est} s on 2 cores") and err.count("\n") == 1, err
    warm_up("aero", 2, leaves=False)  # another group compiles: the line was said, once per process
    assert capsys.readouterr().err == ""


def test_under_the_command_line_the_compile_line_is_a_note_of_the_command_and_quiet_silences_it(
        capsys, monkeypatch, tmp_path):
    warm_up("aero", 1, leaves=False)
    for argv, said in ((["simulate", "--preset", "small", "--seconds", "0.1", "--json"], True),
                       (["export", "--preset", "small", "--seconds", "0.1", "--quiet", "-o",
                         str(tmp_path / "t.glb")], False)):
        monkeypatch.setattr(scene_mod, "_WARMED", set())
        monkeypatch.setattr(scene_mod, "_SAID", [False])
        monkeypatch.setattr(scene_mod, "_kernels_cached", lambda parts: False)  # as with an empty cache
        assert main(argv) == 0
        err = capsys.readouterr().err
        lines = [ln for ln in err.splitlines() if "compiling kernels" in ln]
        if said:
            assert len(lines) == 1 and lines[0].startswith(f"treesway {argv[0]}: note: compiling kernels, once"), err
        else:
            assert lines == [], err
    monkeypatch.setattr(scene_mod, "_WARMED", set())
    monkeypatch.setattr(scene_mod, "_SAID", [False])
    warm_up("aero", 1, leaves=False)  # from Python after the command: the line as is
    assert capsys.readouterr().err.startswith("compiling kernels, once")


def test_a_warm_cache_says_nothing_and_the_check_sees_every_kernel_cached(capsys, monkeypatch):
    for method in ("aero", "spring"):
        for n in (1, 2):
            warm_up(method, n, leaves=True)
            if method == "aero":  # its paper model's kernels too (aero alone warms the full model's)
                warm_up(method, n, leaves=True, model="paper")
    for part in ("aero-tree", "aero-forest", "spring-tree", "spring-forest", "leaves"):
        # every dispatcher the check reads is one the warm-up compiled (a kernel with no cache entry of
        # its own would make every run look like a first one)
        assert all(d.signatures for d in scene_mod._dispatchers(part)), part
    assert scene_mod._kernels_cached(["aero-tree", "aero-forest", "spring-tree", "spring-forest", "leaves"])
    monkeypatch.setattr(scene_mod, "_WARMED", set())
    monkeypatch.setattr(scene_mod, "_SAID", [False])
    warm_up("spring", 1, leaves=True)
    assert capsys.readouterr().err == ""


def test_a_distributed_bake_says_how_the_scene_was_split_and_when_contact_keeps_workers_idle(capsys, warm):
    import numpy as np

    from treesway.export import distributed
    from treesway.export.motion import plan
    from treesway.model import forest
    from treesway.trees.presets import make_tree

    a = make_tree("small")
    scene = Scene(forest([a] * 3, np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]])))  # crowns that touch
    groups = distributed.scene_groups(scene)
    assert groups == [[0, 1, 2]]
    # the bake here (no cluster): the split line starts the progress at once, off a terminal too
    distributed.distributed_bake(scene.copy(), plan(0.2, 10.0, warmup_s=0.0), None, progress=True)
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "export: baking 3 trees on 1 worker: 1 group (its 3 trees may touch), 1 task ...", err
    assert not [x for x in err if "note:" in x]  # one worker: nobody idle
    lines = distributed._split_lines(scene, groups, 1, 2)  # two workers, one task
    assert len(lines) == 2 and lines[1].startswith("export: note: 1 task for 2 workers: branch contact joins"), lines
    assert "largest holds 3 of the 3 trees" in lines[1] and "without contact every tree bakes on its own" in lines[1]
    assert distributed._split_lines(scene, [[0], [1], [2]], 3, 2)[1:] == []  # enough tasks: no note


def test_the_last_step_gets_one_line_the_done_line(capsys, monkeypatch):
    monkeypatch.setattr(progress, "INTERVAL_S", 0.0)  # a line at every step
    with progress.bar(total=3, desc="work", unit="task", start="work: 3 tasks, begun") as b:  # said at once
        for _ in range(3):
            b.update(1)
    lines = capsys.readouterr().err.splitlines()
    assert [x.split(",")[0] for x in lines] == ["work: 3 tasks", "work: 1/3 tasks", "work: 2/3 tasks",
                                                "work: 3/3 tasks"], lines
    assert lines[-1].endswith(", done") and "left" not in lines[1] and "left" in lines[2]  # (a pace from step 2)


def test_the_time_left_is_the_pace_since_the_first_step(monkeypatch):
    """A first step that waited 8 s (numba compiling) made the first line say
    'about 7449 s left' of a run that took 45 s."""
    clock = [0.0]
    monkeypatch.setattr(progress.time, "perf_counter", lambda: clock[0])
    b = progress.Lines(total=101, desc="work", unit="frame", enabled=False)
    clock[0] = 8.0
    b.update(1)  # the first step, after the compile
    assert "left" not in b.line(clock[0])
    clock[0] = 9.0
    b.update(10)  # ten steps a second from here
    assert b.line(clock[0]).endswith("about 9 s left"), b.line(clock[0])


def test_compile_wait_is_zero_once_cached_and_the_estimate_when_not(monkeypatch):
    """What the viewer's M key says before it freezes for a compile."""
    from treesway.scene import scene as scene_mod

    warm_up("spring", 1, leaves=True)
    assert scene_mod.compile_wait_s("spring", 1, True) == 0 or scene_mod._kernels_cached(
        scene_mod._parts("spring", 1, True)) is None
    monkeypatch.setattr(scene_mod, "_kernels_cached", lambda parts: False)
    assert scene_mod.compile_wait_s("spring", 1, True) == scene_mod.COMPILE_S["spring-tree"] + \
        scene_mod.COMPILE_S["leaves"]
    assert scene_mod.compile_wait_s("aero", 3, False) == scene_mod.COMPILE_S["full-forest"]


def test_a_long_time_left_reads_in_minutes_hours_or_days():
    """A 3,000,000-frame render said 'about 17282254 s left'."""
    assert progress.human(42.4) == "42 s"
    assert progress.human(1500) == "25 min"
    assert progress.human(3.5 * 3600) == "3.5 h"
    assert progress.human(17282254) == "200 days"

    clock = [0.0]
    import unittest.mock as mock

    with mock.patch.object(progress.time, "perf_counter", lambda: clock[0]):
        b = progress.Lines(total=3_000_000, desc="render", unit="frame", enabled=False)
        clock[0] = 1.0
        b.update(1)
        clock[0] = 7.0
        b.update(1)  # 6 s a frame from here
        assert b.line(clock[0]).endswith("about 208 days left"), b.line(clock[0])
