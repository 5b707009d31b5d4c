"""A wind set: one skinned rig, one looping animation per named wind and
direction (``treesway export --winds ... --wind-dirs ...``), the joints chosen
over every clip; the three.js page that blends them (examples/wind/)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from treesway.cli.main import main
from treesway.export import quat
from treesway.export.glb import glb_bytes, wind_set_glb_bytes
from treesway.export.options import GltfOptions
from treesway.export.skin import select_joints
from treesway.export.winds import bake_winds, clip_name, combined, parse_directions, parse_winds, wind_set
from treesway.trees.presets import make_tree
from treesway.validate import ParameterError

from .test_export import _validator_cmd
from .test_export_gltf import node_worlds, read_accessor

pygltflib = pytest.importorskip("pygltflib")

ROOT = Path(__file__).resolve().parents[2]
FPS = 20.0
SECONDS = 1.0
WINDS = ["light-breeze", "fresh-breeze"]
DIRS = [0.0, 90.0]
NAMES = ["light-breeze@0", "light-breeze@90", "fresh-breeze@0", "fresh-breeze@90"]
BUDGET = 12  # of the small tree's 31 branches: the choice matters


@pytest.fixture(scope="module")
def wind_clips():
    model = make_tree("small")
    clips = wind_set(WINDS, DIRS)
    motions = bake_winds(model, clips, SECONDS, FPS, warmup_s=0.5, loop_fade_s=0.3, seed=3)
    return model, clips, motions


@pytest.fixture(scope="module")
def set_files(wind_clips, tmp_path_factory):
    """The compact file at a budget that merges, and the exact one (float,
    every keyframe, every joint)."""
    _, clips, motions = wind_clips
    d = tmp_path_factory.mktemp("winds")
    out = {}
    for key, opt in (("compact", GltfOptions(max_joints=BUDGET)),
                     ("exact", GltfOptions(quantize=False, keyframe_tolerance_m=0.0))):
        data, stats, extras = wind_set_glb_bytes(clips, motions, opt)
        p = d / f"{key}.glb"
        p.write_bytes(data)
        out[key] = (p, stats, extras)
    return out


def load(path):
    doc = pygltflib.GLTF2().load(str(path))
    return doc, doc.binary_blob()


def anim_keys(doc, blob, anim) -> dict[int, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """node -> path -> (key times, values) of one animation, as stored."""
    out: dict[int, dict[str, tuple[np.ndarray, np.ndarray]]] = {}
    for ch in anim.channels:
        s = anim.samplers[ch.sampler]
        assert s.interpolation == "LINEAR"
        out.setdefault(ch.target.node, {})[ch.target.path] = (read_accessor(doc, blob, s.input)[:, 0],
                                                              read_accessor(doc, blob, s.output))
    return out


def anim_tracks(doc, blob, anim, n_frames: int) -> dict[int, dict[str, np.ndarray]]:
    """node -> path -> values at every frame of one animation, as glTF plays them."""
    times = np.arange(n_frames) / FPS
    out: dict[int, dict[str, np.ndarray]] = {}
    for node, paths in anim_keys(doc, blob, anim).items():
        for path, (t, v) in paths.items():
            if path == "weights":
                out.setdefault(node, {})[path] = v.reshape(len(t), -1).astype(np.float64)
                continue
            seg = np.clip(np.searchsorted(t, times + 1e-9, side="right") - 1, 0, len(t) - 2)
            w = np.clip((times - t[seg]) / (t[seg + 1] - t[seg]), 0.0, 1.0)
            a, b = v[seg].astype(np.float64), v[seg + 1].astype(np.float64)
            if path == "rotation":
                val = quat.slerp(a / np.linalg.norm(a, axis=1, keepdims=True),
                                 b / np.linalg.norm(b, axis=1, keepdims=True), w)
            else:
                val = (1 - w[:, None]) * a + w[:, None] * b
            out.setdefault(node, {})[path] = val
    return out


# ---------------------------------------------------------------------------
# parsing and naming
# ---------------------------------------------------------------------------

def test_names_and_directions_are_parsed_and_checked():
    assert parse_winds("fresh-breeze, light_breeze,Strong Breeze") == ["fresh-breeze", "light-breeze",
                                                                        "strong-breeze"]
    assert parse_directions("0, 22.5,359.5") == [0.0, 22.5, 359.5]
    assert clip_name("fresh breeze", 0.0) == "fresh-breeze@0"
    assert clip_name("near-gale", 22.5) == "near-gale@22.5"
    assert clip_name("calm", -0.0) == "calm@0"
    for bad in ("hurricane", "", "calm,,gale", "calm,calm"):
        with pytest.raises(ParameterError, match="^winds: "):
            parse_winds(bad)
    for bad in ("360", "-1", "x", "nan", "inf", "0,0.0", ""):
        with pytest.raises(ParameterError, match="^wind_dirs: "):
            parse_directions(bad)
    clips = wind_set(["gale"], [45], {"model": "paper"})
    assert clips[0].params.speed == pytest.approx(18.95) and clips[0].params.direction_deg == 45.0
    assert clips[0].params.model == "paper"


# ---------------------------------------------------------------------------
# one skin for every clip
# ---------------------------------------------------------------------------

def test_every_animation_drives_every_joint_of_the_one_skin(set_files):
    doc, _ = load(set_files["compact"][0])
    assert len(doc.skins) == 1
    joints = set(doc.skins[0].joints)
    assert len(joints) == BUDGET
    leaves = next(i for i, n in enumerate(doc.nodes) if n.name.endswith("_leaves"))
    moving = None
    for anim in doc.animations:
        by_path: dict[str, set[int]] = {}
        for ch in anim.channels:
            by_path.setdefault(ch.target.path, set()).add(ch.target.node)
        assert by_path["rotation"] == joints, anim.name  # a held joint too: each clip poses it itself
        assert by_path["weights"] == {leaves}
        if moving is None:
            moving = by_path.get("translation", set())
            assert moving and moving <= joints  # merged parents: translation tracks
        assert by_path.get("translation", set()) == moving


def test_the_joints_are_chosen_over_every_clip(wind_clips, set_files):
    """The skin's joints are the budget's choice over all clips together,
    which differs from the choice for some single clip (so one clip's rig
    would not serve the others)."""
    model, _, motions = wind_clips
    doc, _ = load(set_files["compact"][0])
    in_file = sorted(int(doc.nodes[j].name.split("_")[1]) for j in doc.skins[0].joints)
    branches = np.arange(model.n_branch)
    assert in_file == select_joints(combined(motions), branches, BUDGET, rebind=True).joints.tolist()
    singles = [select_joints(mo, branches, BUDGET, rebind=True).joints.tolist() for mo in motions]
    assert any(s != in_file for s in singles)
    for mo in motions:  # and a one-clip file keeps a joint set of its own
        d, _ = glb_bytes(mo, GltfOptions(max_joints=BUDGET))
        one = pygltflib.GLTF2.load_from_bytes(d)
        assert len(one.skins[0].joints) == BUDGET


def test_clip_names_and_extras(set_files):
    doc, _ = load(set_files["compact"][0])
    assert [a.name for a in doc.animations] == NAMES
    speeds = {"light-breeze": 2.4, "fresh-breeze": 9.35}
    for anim in doc.animations:
        wind, deg = anim.name.split("@")
        x = anim.extras
        assert x["wind"] == wind
        assert x["wind_speed_m_s"] == speeds[wind]
        assert x["wind_direction_deg"] == float(deg)
        assert x["loop"] is True and x["duration_s"] == SECONDS
        assert 0 < x["keyframes_kept"] <= x["keyframes_total"]
        assert x["tip_error_max_cm"] >= x["tip_error_rms_cm"] > 0
    scene = doc.scenes[0].extras["treesway"]
    assert [c["animation"] for c in scene["wind_set"]] == NAMES
    assert "wind_speed_m_s" not in scene  # the wind is each animation's


def test_each_animation_plays_its_own_clip(wind_clips, set_files):
    """The exact file: clip k's rotation tracks are clip k's simulated local
    rotations (within float rounding), and the clips differ from each other."""
    model, _, motions = wind_clips
    doc, blob = load(set_files["exact"][0])
    nf = motions[0].n_frames
    node_of = {int(n.name.split("_")[1]): i for i, n in enumerate(doc.nodes) if n.name.startswith("branch_")}
    assert len(node_of) == model.n_branch
    for anim, mo in zip(doc.animations, motions):
        tr = anim_tracks(doc, blob, anim, nf)
        for br, node in node_of.items():
            ang = quat.angle_between(tr[node]["rotation"], mo.local_quat[:, br])
            assert ang.max() < 1e-4, (anim.name, br)
    a = anim_tracks(doc, blob, doc.animations[0], nf)
    b = anim_tracks(doc, blob, doc.animations[2], nf)
    tip = node_of[model.n_branch - 1]
    assert quat.angle_between(a[tip]["rotation"], b[tip]["rotation"]).max() > 1e-3


def test_each_animation_loops(set_files):
    """First and last pose equal within the quantisation: every track of every
    animation (rotations up to sign, translations, flutter weights)."""
    doc, blob = load(set_files["compact"][0])
    nf = int(round(SECONDS * FPS)) + 1
    for anim in doc.animations:
        for node, paths in anim_tracks(doc, blob, anim, nf).items():
            for path, v in paths.items():
                if path == "rotation":
                    assert quat.angle_between(v[:1], v[-1:])[0] < 2e-4, (anim.name, node)
                else:
                    assert np.abs(v[0] - v[-1]).max() < 1e-6, (anim.name, node, path)
    # and the loop is not trivially still: the pose moves inside the clip
    tr = anim_tracks(doc, blob, doc.animations[-1], nf)
    spread = max(quat.angle_between(v["rotation"][:1], v["rotation"]).max() for v in tr.values() if "rotation" in v)
    assert spread > 1e-3


def test_blending_in_the_file_is_the_short_way(set_files):
    """Every clip's rotations start in the first clip's hemisphere, so an
    engine that blends without checking the sign turns the short way."""
    doc, blob = load(set_files["compact"][0])
    nf = int(round(SECONDS * FPS)) + 1
    first = anim_tracks(doc, blob, doc.animations[0], nf)
    for anim in doc.animations[1:]:
        tr = anim_tracks(doc, blob, anim, nf)
        for node, paths in tr.items():
            if "rotation" in paths:
                assert np.sum(paths["rotation"][0] * first[node]["rotation"][0]) > 0, (anim.name, node)


def test_khronos_validator_on_the_wind_set(set_files):
    cmd = _validator_cmd()
    files = [set_files["compact"][0], set_files["exact"][0]]
    proc = subprocess.run(cmd + [str(f) for f in files], capture_output=True, text=True, timeout=120)
    reports = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]
    assert len(reports) == len(files), proc.stdout + proc.stderr
    for rep in reports:
        assert rep["errors"] == 0 and rep["warnings"] == 0, rep
    assert proc.returncode == 0


# ---------------------------------------------------------------------------
# the command line
# ---------------------------------------------------------------------------

CLIP = ["--preset", "small", "--seconds", "0.5", "--fps", "10", "--warmup", "0.3", "--loop-fade", "0.2", "--quiet"]


def test_cli_writes_the_set(tmp_path, capsys):
    out = tmp_path / "set.glb"
    rc = main(["export", *CLIP, "--winds", "light-breeze,gale", "--wind-dirs", "0,180", "--max-joints", "9",
               "-o", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    assert "4 looping animations (2 winds x 2 directions)" in text
    assert "animation gale@180: 18.95 m/s toward 180 deg" in text
    doc, _ = load(out)
    assert [a.name for a in doc.animations] == ["light-breeze@0", "light-breeze@180", "gale@0", "gale@180"]
    assert len(doc.skins) == 1 and len(doc.skins[0].joints) == 9
    rc = main(["export", *CLIP, "--winds", "calm", "-o", str(tmp_path / "one.glb")])  # --wind-dirs defaults to 0
    assert rc == 0
    assert [a.name for a in load(tmp_path / "one.glb")[0].animations] == ["calm@0"]


@pytest.mark.parametrize("args, fragment", [
    (["--winds", "calm,hurricane"], "--winds: got 'hurricane'"),
    (["--winds", "calm,calm"], "--winds: 'calm' is given twice"),
    (["--winds", ""], "--winds: got ''"),
    (["--winds", "calm", "--wind", "gale"], "--winds: cannot be combined with --wind "),
    (["--winds", "calm", "--wind-speed", "3"], "--winds: cannot be combined with --wind-speed"),
    (["--winds", "calm", "--wind-dir", "30"], "--winds: cannot be combined with --wind-dir"),
    (["--winds", "calm", "--wind-dirs", "0,360"], "--wind-dirs: got '360'"),
    (["--winds", "calm", "--wind-dirs", "-5"], "--wind-dirs: got '-5'"),
    (["--winds", "calm", "--wind-dirs", "north"], "--wind-dirs: got 'north'"),
    (["--winds", "calm", "--wind-dirs", "90,90.0"], "--wind-dirs: 90 degrees is given twice"),
    (["--wind-dirs", "0,90"], "--wind-dirs: got '0,90', expected it only with --winds"),
    (["--winds", "calm", "--rig", "nodes"], "--rig: got 'nodes', expected skin with --winds"),
    (["--winds", "calm", "--workers", "1"], "--workers: not with --winds"),
    (["--winds", "calm", "--max-joints", "0"], "--max-joints: got 0"),
    # the wind flags mean in each clip what they mean in one clip's wind (they were dropped without a word)
    (["--winds", "light-breeze", "--beta", "1"], "--beta: the atmospheric wind has no spectral exponent"),
    (["--winds", "light-breeze", "--turbulence", "20"], "--turbulence: got 20 m/s at 2.4 m/s"),
    (["--winds", "calm", "--wind-model", "paper", "--canopy-height", "20"],
     "--canopy-height: the paper wind model has no height profile"),
])
def test_cli_bad_wind_set_is_one_line_and_leaves_nothing(tmp_path, capsys, args, fragment):
    rc = main(["export", *CLIP, *args, "-o", str(tmp_path / "x.glb")])
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("treesway export: error: ") and "\n" not in err, err
    assert fragment in err, err
    assert list(tmp_path.iterdir()) == []


def test_a_wind_sets_turbulence_flag_is_each_clips_intensity():
    """``--turbulence`` over a set of atmospheric winds sets each clip's
    intensity at its own speed, as over one named wind; in the paper model
    it is the turbulence itself."""
    from treesway.wind import TURBULENCE_PER_SIGMA

    clips = wind_set(["light-breeze", "gale"], [0.0], {"turbulence": 1.0})
    for c in clips:
        assert c.params.intensity == pytest.approx(1.0 / (TURBULENCE_PER_SIGMA * c.params.speed), rel=1e-12)
    paper = wind_set(["gale"], [0.0], {"turbulence": 1.0, "beta": 2.0, "model": "paper"})[0].params
    assert (paper.turbulence, paper.beta, paper.intensity) == (1.0, 2.0, None)


@pytest.mark.parametrize("out", ["x.vat", "x.usdz", "x.npz"])
def test_cli_wind_set_is_a_glb(tmp_path, capsys, out):
    rc = main(["export", *CLIP, "--winds", "calm", "-o", str(tmp_path / out)])
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and ("expected a .glb file with --winds" in err or "needs usd-core" in err), err
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------
# examples/wind/ in headless Chromium: the sliders blend the clips
# ---------------------------------------------------------------------------

def _chromium() -> str:
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if (shutil.which("node") is None or chromium is None
            or not (ROOT / "tools" / "node_modules" / "playwright-core").is_dir()
            or not (ROOT / "tools" / "node_modules" / "three").is_dir()):
        missing = pytest.fail if os.environ.get("TREESWAY_REQUIRE_CHROMIUM") == "1" else pytest.skip
        missing("needs node, chromium and `npm ci --prefix tools` (three, playwright-core)")
    assert chromium is not None
    return chromium


def test_wind_page_blends_the_clips_continuously(set_files, tmp_path):
    """examples/wind/ with the sliders moved as a user drags them: at a clip's
    own wind the page shows that clip's pose (as the file's tracks give it);
    small slider steps give small pose changes (speed, and direction across
    the wrap at 360); halfway between two speeds the pose lies between."""
    chromium = _chromium()
    sys.path.insert(0, str(ROOT / "scripts"))
    from export_pictures import serve

    src, _, _ = set_files["compact"]
    work = ROOT / ".pytest-pages-wind"
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir()
    t_still = 0.35  # a keyframe time (frame 7 at 20 fps)
    lo, hi = 2.4, 9.35
    speed_sweep = [{"speed": float(s), "dir": 0.0} for s in np.linspace(lo, hi, 41)]
    dir_sweep = [{"speed": lo, "dir": float(d)} for d in np.arange(0.0, 360.0, 5.0)] + [{"speed": lo, "dir": 0.0}]
    ends = [{"speed": lo, "dir": 0.0}, {"speed": hi, "dir": 0.0}, {"speed": (lo + hi) / 2, "dir": 0.0},
            {"speed": lo, "dir": 90.0}]
    steps = tmp_path / "steps.json"
    steps.write_text(json.dumps(ends + speed_sweep + dir_sweep))
    out = tmp_path / "probe.json"
    try:
        shutil.copy(src, work / "set.glb")
        server = serve(ROOT)
        try:
            url = (f"http://127.0.0.1:{server.server_address[1]}/examples/wind/?glb=../../.pytest-pages-wind/set.glb"
                   f"&t={t_still}&w=200&h=200")
            proc = subprocess.run(["node", str(ROOT / "tools" / "wind_probe.mjs"), url, str(steps), str(out)],
                                  capture_output=True, text=True, timeout=240, env={**os.environ, "CHROMIUM": chromium})
        finally:
            server.shutdown()
        assert proc.returncode == 0, proc.stdout + proc.stderr
    finally:
        shutil.rmtree(work, ignore_errors=True)
    res = json.loads(out.read_text())
    assert [c["name"] for c in res["clips"]] == NAMES
    rows = res["steps"]
    pose = [np.asarray(r["pose"]).reshape(-1, 3) for r in rows]
    w = [np.asarray(r["weights"]) for r in rows]
    for x in w:
        assert x.sum() == pytest.approx(1.0) and (x >= 0).all()

    # at a clip's own wind: that clip alone, and its pose as the file's tracks play it
    np.testing.assert_allclose(w[0], [1, 0, 0, 0])
    np.testing.assert_allclose(w[1], [0, 0, 1, 0])
    np.testing.assert_allclose(w[3], [0, 1, 0, 0])
    doc, blob = load(src)
    k = int(round(t_still * FPS))
    nf = int(round(SECONDS * FPS)) + 1
    for row, anim in ((0, 0), (1, 2), (3, 1)):
        worlds = node_worlds(doc, anim_tracks(doc, blob, doc.animations[anim], nf), k)
        expect = np.stack([worlds[j][:3, 3] for j in doc.skins[0].joints])
        np.testing.assert_allclose(pose[row], expect, atol=2e-4)
    a, b, mid = pose[0], pose[1], pose[2]
    gap = np.linalg.norm(a - b)
    assert gap > 1e-3  # the two winds pose the tree differently
    np.testing.assert_allclose(w[2], [0.5, 0, 0.5, 0], atol=2e-3)  # the slider's step rounds the speed
    # halfway: between the two poses (near their midpoint, far from either end)
    assert np.linalg.norm(mid - (a + b) / 2) < 0.1 * gap
    assert np.linalg.norm(mid - a) > 0.4 * gap and np.linalg.norm(mid - b) > 0.4 * gap

    def no_jumps(sweep: list[np.ndarray]) -> None:
        d = np.array([np.linalg.norm(q - p) for p, q in zip(sweep, sweep[1:])])
        assert d.sum() > 1e-3  # it moves
        assert d.max() <= 3.0 * d.mean() + 1e-9, d  # and never jumps

    n = len(ends)
    speed_poses = pose[n:n + len(speed_sweep)]
    no_jumps(speed_poses)
    assert np.linalg.norm(speed_poses[0] - a) < 1e-6 and np.linalg.norm(speed_poses[-1] - b) < 1e-6
    no_jumps(pose[n + len(speed_sweep):])  # 0 .. 355 and back to 0 degrees: across the wrap too
