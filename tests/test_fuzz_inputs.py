"""Property-based (hypothesis): mutated tree files and command-line values
give either success or the one-line error -- never a traceback.

The examples are derandomized so CI runs the same ones every time; set
``TREESWAY_FUZZ_EXAMPLES`` (and ``TREESWAY_FUZZ_RANDOM=1``) for a longer,
random search. The command-line part replaces each command's long work (the
simulation, GL, the bake) with a stand-in that checks what reached it: the
property is about what is let through, not about running it.
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import math
import os
import warnings
from pathlib import Path

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, event, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from treesway import ParameterError  # noqa: E402
from treesway.cli import main  # noqa: E402
from treesway.trees.info import tree_info  # noqa: E402
from treesway.trees.treefile import load_tree, to_dict  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "y-tree.json"
EXAMPLES = int(os.environ.get("TREESWAY_FUZZ_EXAMPLES", "150"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=not os.environ.get("TREESWAY_FUZZ_RANDOM"),
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                       HealthCheck.filter_too_much], database=None)


def _plain(v):
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    return v.tolist() if isinstance(v, np.ndarray) else v


def _bases() -> list[dict]:
    """The example with foliage; the same with explicit planes and leaves (and frames)."""
    with_foliage = json.loads(EXAMPLE.read_text())
    explicit = _plain(to_dict(load_tree(EXAMPLE)))
    explicit["leaves"] = {k: v[:6] for k, v in explicit["leaves"].items()}  # keep the file small
    return [with_foliage, explicit]


BASES = _bases()


def _paths(d, prefix=()):
    """Every place in the document: keys, and the first entries of lists."""
    out = []
    if isinstance(d, dict):
        for k, v in d.items():
            out.append((*prefix, k))
            out += _paths(v, (*prefix, k))
    elif isinstance(d, list):
        for i, v in enumerate(d[:3]):
            out.append((*prefix, i))
            out += _paths(v, (*prefix, i))
    return out


WEIRD = st.one_of(
    st.floats(min_value=0.001, max_value=5.0), st.integers(0, 6),  # plausible, so that some files load
    st.none(), st.booleans(),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e308, -1e308, 1e300, 1e-300, 1e-9, 0.0, -1.0, 1e7, 3, 2**63]),
    st.text(max_size=4),
    st.lists(st.floats(-1e3, 1e3), max_size=4),
    st.lists(st.lists(st.integers(-3, 10), max_size=3), max_size=8),
    st.dictionaries(st.sampled_from(["branch", "area", "normal", "seed", "x"]), st.integers(-2, 5), max_size=3),
)


@st.composite
def mutated_tree(draw):
    doc = copy.deepcopy(draw(st.sampled_from(BASES)))
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(_paths(doc) or [("name",)]))
        parent = doc
        try:
            for p in path[:-1]:
                parent = parent[p]
            if draw(st.integers(0, 5)) == 0 and isinstance(parent, dict):
                parent.pop(path[-1], None)
            else:
                parent[path[-1]] = draw(WEIRD)
        except (KeyError, IndexError, TypeError):
            pass  # an earlier mutation changed the shape there
    if draw(st.booleans()):
        doc[draw(st.sampled_from(["planes", "leaves", "foliage", "materials"]))] = draw(WEIRD)
    return doc, draw(st.sampled_from(["json", "npz", "npz", "bytes"])), draw(st.integers(0, 2**31))


def _write(tmp: Path, doc: dict, how: str, seed: int) -> Path:
    if how == "json":
        p = tmp / "t.json"
        p.write_text(json.dumps(doc))
        return p
    p = tmp / "t.npz"
    flat = {}
    for k, v in doc.items():
        if isinstance(v, dict) and k in ("branches", "planes", "leaves"):
            for kk, vv in v.items():
                flat[f"{k}.{kk}"] = _array(vv)
        elif k in ("materials", "foliage"):
            flat[k] = np.array(json.dumps(v))
        else:
            flat[k] = _array(v)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with open(p, "wb") as f:
            np.savez(f, **flat)  # objects are pickled: the reader must refuse them
    if how == "bytes":  # damage the archive: a few random bytes, or the end cut off
        rng = np.random.default_rng(seed)
        b = bytearray(p.read_bytes())
        if rng.random() < 0.5:
            b = b[: rng.integers(0, len(b))]
        else:
            for i in rng.integers(0, len(b), size=4):
                b[i] = int(rng.integers(0, 256))
        p.write_bytes(bytes(b))
    return p


def _array(v):
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return np.asarray(v)
    except (ValueError, TypeError):
        return np.asarray(v, dtype=object)


def _call(argv):
    """(exit status, stdout, stderr) of the command line; argparse's exit too."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except SystemExit as e:
            rc = e.code
    return rc, out.getvalue(), err.getvalue()


def _is_one_line_error(cmd: str, err: str) -> bool:
    lines = [ln for ln in err.strip().splitlines() if ": note: " not in ln]
    return len(lines) == 1 and lines[0].startswith(f"treesway {cmd}: error: ") and "Traceback" not in err


@FUZZ
@given(case=mutated_tree())
def test_mutated_tree_files_load_or_give_one_line(tmp_path_factory, case):
    doc, how, seed = case
    path = _write(tmp_path_factory.mktemp("fuzz"), doc, how, seed)
    try:
        model = load_tree(path)
    except ParameterError as e:
        event(f"refused ({how})")
        assert "\n" not in str(e) and str(e).startswith("tree file"), str(e)
        rc, out, err = _call(["info", "--tree", str(path), "--json"])
        assert rc == 2 and _is_one_line_error("info", err), err
        return
    event(f"accepted ({how})")  # a physically sane tree, whose numbers are all finite
    info = tree_info(model)
    for k in ("height_m", "mass_kg", "leaf_area_m2", "trunk_diameter_m", "twig_frequency_hz"):
        assert math.isfinite(info[k]) and info[k] >= 0, (k, info[k])
    assert np.isfinite(model.branch_eff_mass).all() and np.isfinite(model.branch_stiffness).all()
    rc, out, err = _call(["info", "--tree", str(path), "--json"])
    assert rc == 0 and err == "", err
    json.loads(out)


# ---------------------------------------------------------------------------
# command-line values
# ---------------------------------------------------------------------------


class _Reached(BaseException):
    """The stand-in for a command's long work was called: validation let the values through."""


LIMIT_S = 1.0e5  # the documented longest duration (docs/guarantees.md, validate.MAX_SECONDS)


def _bounded(*values):
    for v in values:
        assert math.isfinite(v) and 0 <= v <= LIMIT_S, v


def _stand_ins(mp):
    import treesway.analysis.run as analysis_run
    import treesway.cli.simulate as cli
    import treesway.export.motion as motion
    import treesway.render.context as context
    import treesway.render.headless as headless
    import treesway.render.viewer as viewer

    def run_summary(scene, seconds, dt, warmup=None, progress=True, leaves=False):
        _bounded(seconds, dt, warmup or 0.0)
        raise _Reached

    def bake(scene, seconds, fps, *, warmup_s=5.0, loop=False, loop_fade_s=1.0, leaves=True, progress=False):
        _bounded(seconds, warmup_s, loop_fade_s)
        assert 1 <= seconds * fps and fps <= 1000
        raise _Reached

    class Context:
        def release(self):
            pass

    def render_video(out, model, wind, dynamics, seed=0, settings=None, ctx=None, motion_lod=None):
        _bounded(settings.seconds, settings.warmup)
        assert 1 <= settings.fps <= 240 and 1 <= settings.seconds * settings.fps
        raise _Reached

    def run_analysis(model, wind, params=None, progress=True):
        _bounded(params.seconds, params.warmup)
        raise _Reached

    def run_viewer(*a, **k):
        raise _Reached

    mp.setattr(cli, "run_summary", run_summary)
    mp.setattr(motion, "bake", bake)
    mp.setattr(context, "create_headless_context", lambda *a, **k: Context())
    mp.setattr(context, "is_software", lambda ctx: True)
    mp.setattr(context, "renderer_string", lambda ctx: "stand-in")
    mp.setattr(headless, "render_video", render_video)
    mp.setattr(analysis_run, "run_analysis", run_analysis)
    mp.setattr(viewer, "run_viewer", run_viewer)
    mp.setenv("DISPLAY", ":0")


COMMON = ["--seed", "--wind-speed", "--wind-dir", "--turbulence", "--gust", "--gust-dir", "--beta",
          "--planes-per-cluster", "--preset", "--collisions", "--model"]
OPTIONS = {
    "info": ["--preset", "--planes-per-cluster"],
    "simulate": ["--seconds", "--dt", "--warmup", "--method", "--threads", *COMMON],
    "render": ["--seconds", "--fps", "--warmup", "--size", "--camera", "--samples", "--compare", "--method",
               "--leaf-tilt", *COMMON],
    "view": ["--size", "--camera", "--samples", "--method", "--leaf-tilt", *COMMON],
    "export": ["--seconds", "--fps", "--warmup", "--loop-fade", "--flutter-targets", "--tube-sides", "--method",
               "--leaf-tilt", *COMMON],
    "analyze": ["--seconds", "--warmup", "--seeds", "--dt", "--planes-per-cluster", "--preset", "--wind-speed",
                "--turbulence", "--beta"],
}
TEXT = st.one_of(
    st.floats(min_value=0.0, max_value=100.0).map(lambda v: f"{v:.3g}"), st.integers(0, 40).map(str),
    st.sampled_from(["1e308", "-1e308", "nan", "inf", "-inf", "0", "-0", "1e-320", "1e-9", "abc", "", " ", "1,2,3",
                     "1e7", "3", "0.001", "99999999999999999999", "0x10", "1_000", "\u0663", "\u00b2", "--5", "\uff11",
                     "1e5", "100000",
                     "30,5,1e308", "0,95,10", "10,10,1e4", "small", "small-leafless", "sapling", "aero", "spring",
                     "leafy,leafless", "aero,spring", "paper,full",
                     "1280x720", "0x0", "16x16", "8192x8192", "2", "0.5", "-1"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(min_value=-(10**25), max_value=10**25).map(str),
    st.text(alphabet=st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=6),
)


def _num(lo, hi):
    return st.floats(min_value=lo, max_value=hi).map(lambda v: f"{v:.4g}")


VALID = {  # values each option accepts, so that many examples get through and reach the work
    "--seconds": _num(0.1, 20), "--fps": st.integers(1, 60).map(str), "--warmup": _num(0, 10),
    "--dt": _num(0.01, 0.5), "--loop-fade": _num(0.05, 1), "--seeds": st.integers(1, 4).map(str),
    "--size": st.tuples(st.integers(16, 640), st.integers(16, 480)).map(lambda t: f"{t[0]}x{t[1]}"),
    "--camera": st.one_of(st.sampled_from(["front", "side", "top", "close", "three-quarter"]),
                          st.tuples(_num(-720, 720), _num(-89, 89), _num(0.5, 100)).map(",".join)),
    "--samples": st.integers(0, 16).map(str),
    "--compare": st.sampled_from(["aero,spring", "paper,full", "leafy,leafless"]),
    "--method": st.sampled_from(["aero", "spring"]), "--model": st.sampled_from(["paper", "full"]),
    "--seed": st.integers(0, 2**40).map(str),
    "--collisions": st.sampled_from(["on", "off"]),
    "--wind-speed": _num(0, 100), "--wind-dir": _num(-1e4, 1e4), "--turbulence": _num(0, 100),
    "--gust": _num(0, 1), "--gust-dir": _num(0, 90), "--beta": _num(0, 6),
    "--planes-per-cluster": st.integers(1, 30).map(str), "--preset": st.sampled_from(["small", "small-leafless"]),
    "--flutter-targets": st.integers(0, 32).map(str), "--tube-sides": st.integers(3, 64).map(str),
    "--threads": st.integers(1, 2).map(str), "--leaf-tilt": _num(0, 90),
}


@st.composite
def command_line(draw):
    cmd = draw(st.sampled_from(sorted(OPTIONS)))
    argv = [cmd, "--preset=small"]
    for opt in draw(st.lists(st.sampled_from(OPTIONS[cmd]), min_size=1, max_size=3, unique=True)):
        argv.append(f"{opt}={draw(st.one_of(VALID[opt], VALID[opt], VALID[opt], TEXT))}")
    if cmd == "export":
        argv.append("--loop") if draw(st.booleans()) else None
    return argv


@FUZZ
@given(argv=command_line())
def test_command_line_values_pass_or_give_one_line(tmp_path_factory, argv):
    tmp = tmp_path_factory.mktemp("cli")
    out = {"render": ["-o", str(tmp / "x.mp4")], "export": ["-o", str(tmp / "x.glb")],
           "analyze": ["-o", str(tmp / "an")]}.get(argv[0], [])
    if argv[0] == "render" and "--preset=paper" in argv:
        return
    with pytest.MonkeyPatch.context() as mp:
        _stand_ins(mp)
        try:
            rc, _, err = _call([*argv, *out])
        except _Reached:
            event(f"{argv[0]}: accepted")
            return  # every value was accepted and the work began
    event(f"{argv[0]}: exit {rc}")
    if argv[0] == "info" and rc == 0:
        return
    assert rc == 2 and _is_one_line_error(argv[0], err), (argv, rc, err)
    assert not [p for p in tmp.rglob("*") if p.is_file()], "a refused run left a file"


# ---------------------------------------------------------------------------
# integers spelt with other digits than 0-9
# ---------------------------------------------------------------------------

_TREE_INTEGERS = ["--forest", "--planes-per-cluster", "--tree-seed"]
INTEGER_FLAGS = {  # every flag of every command that takes an integer
    "info": _TREE_INTEGERS,
    "simulate": [*_TREE_INTEGERS, "--threads", "--seed", "--motion-lod"],
    "render": [*_TREE_INTEGERS, "--threads", "--seed", "--samples", "--size", "--motion-lod"],
    "view": [*_TREE_INTEGERS, "--threads", "--seed", "--samples", "--size", "--motion-lod"],
    "export": [*_TREE_INTEGERS, "--threads", "--seed", "--flutter-targets", "--tube-sides", "--max-joints",
               "--workers", "--tiles", "--tile-halo"],
    "analyze": ["--planes-per-cluster", "--tree-seed", "--seeds"],
}
# int() takes '\u0663' (Arabic-Indic three) and '\uff11' (a fullwidth one); '\u00b2'.isdigit() is true
# and int('\u00b2') raises; '--5' passed a check that stripped every '-'
NOT_ASCII_INTEGERS = ["\u00b2", "\u00b3", "\u0663", "\uff11", "1\u0663", "--5", "+-3", "\u0663x\u0663"]


@pytest.mark.parametrize("cmd, flag", [(c, f) for c, flags in INTEGER_FLAGS.items() for f in flags])
@pytest.mark.parametrize("value", NOT_ASCII_INTEGERS)
def test_integer_flags_take_only_ascii_digits(tmp_path, cmd, flag, value):
    if flag == "--size" and "x" not in value:
        value = f"{value}x{value}"
    out = {"render": ["-o", str(tmp_path / "x.mp4")], "export": ["-o", str(tmp_path / "x.glb")],
           "analyze": ["-o", str(tmp_path / "an")]}.get(cmd, [])
    with pytest.MonkeyPatch.context() as mp:
        _stand_ins(mp)
        try:
            rc, _, err = _call([cmd, "--preset=small", f"{flag}={value}", *out])
        except _Reached:
            raise AssertionError(f"{cmd} {flag}={value!r} was accepted") from None
    assert rc == 2 and _is_one_line_error(cmd, err), (rc, err)
    assert f"{flag}: got {value!r}" in err, err
