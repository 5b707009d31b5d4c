"""One rule for compiled code: a jitted function calls jitted functions of its own file only.

numba's on-disk cache (``cache=True``) keys a compiled function on its own
file: edit a jitted helper in *another* file and the caller's cached machine
code, which inlined the old helper, is loaded unchanged. So each compiled
unit is one file (``dynamics/kernels.py``, ``contacts/kernels.py``, ...), and
where two units need the same arithmetic each keeps a copy, pinned here to
the original bit for bit (the wind lookup; the branch pose of contacts is
pinned in ``tests/test_contact_pose_copy.py``).
"""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import numpy as np
import pytest

SRC = Path(__file__).resolve().parent.parent / "src"
JIT_DECORATORS = {"njit", "jit", "vectorize", "guvectorize", "generated_jit", "intrinsic"}


def _decorated_jit(fn: ast.FunctionDef) -> bool:
    for d in fn.decorator_list:
        node = d.func if isinstance(d, ast.Call) else d
        name = node.attr if isinstance(node, ast.Attribute) else getattr(node, "id", "")
        if name in JIT_DECORATORS:
            return True
    return False


def _module_of(path: Path, src: Path = SRC) -> str:
    parts = list(path.relative_to(src).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def jitted_functions(src: Path = SRC) -> dict[str, set[str]]:
    """Module -> names of its top-level jitted functions."""
    out = {}
    for p in src.rglob("*.py"):
        tree = ast.parse(p.read_text())
        out[_module_of(p, src)] = {n.name for n in tree.body if isinstance(n, ast.FunctionDef) and _decorated_jit(n)}
    return out


def foreign_jit_calls(src: Path = SRC) -> list[str]:
    """``module.function calls other.name`` for each call, inside a jitted
    function, of a jitted function defined in another file of the package."""
    jitted = jitted_functions(src)
    bad = []
    for p in src.rglob("*.py"):
        mod = _module_of(p, src)
        is_pkg = p.name == "__init__.py"
        tree = ast.parse(p.read_text())
        names: dict[str, str] = {}  # local name -> "module:function" or "module:" (a module alias)
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = mod.split(".") if is_pkg else mod.split(".")[:-1]
                    base = base[:len(base) - (node.level - 1)]
                    src_mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    src_mod = node.module or ""
                for a in node.names:
                    full = f"{src_mod}.{a.name}"
                    names[a.asname or a.name] = f"{full}:" if full in jitted else f"{src_mod}:{a.name}"
            elif isinstance(node, ast.Import):
                for a in node.names:
                    if a.asname:
                        names[a.asname] = f"{a.name}:"
        for fn in tree.body:
            if not (isinstance(fn, ast.FunctionDef) and _decorated_jit(fn)):
                continue
            for call in ast.walk(fn):
                if not isinstance(call, ast.Call):
                    continue
                f = call.func
                target = None
                if isinstance(f, ast.Name) and f.id in names:
                    m, _, fname = names[f.id].partition(":")
                    target = (m, fname) if fname else None
                elif isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name) and f.value.id in names:
                    m, _, rest = names[f.value.id].partition(":")
                    target = (m if not rest else f"{m}.{rest}", f.attr)
                if target and target[0] != mod and target[1] in jitted.get(target[0], ()):
                    bad.append(f"{mod}.{fn.name} calls {target[0]}.{target[1]}")
    return sorted(bad)


def test_no_jitted_function_calls_one_of_another_file():
    bad = foreign_jit_calls()
    assert not bad, "jitted calls across files (numba's cache would not see an edit of the callee):\n" + "\n".join(bad)


def test_the_rule_sees_a_call_across_files(tmp_path):
    pkg = tmp_path / "treesway"
    pkg.mkdir()
    (pkg / "a.py").write_text("from numba import njit\n\n@njit(cache=True)\ndef helper(x):\n    return x\n")
    (pkg / "b.py").write_text("from numba import njit\nfrom treesway.a import helper\nfrom treesway import a\n\n"
                              "@njit\ndef f(x):\n    return helper(x) + a.helper(x)\n")
    assert foreign_jit_calls(tmp_path) == ["treesway.b.f calls treesway.a.helper"] * 2


# ---- the copies, pinned ----------------------------------------------------------


def test_the_wind_lookup_is_the_dynamics_kernels_copy():
    """wind.py samples the field with a copy of the dynamics kernels' lookup
    (the aero step inlines its own): the same text, and the same bits."""
    from treesway import wind
    from treesway.dynamics import kernels

    for name in ("_bilinear", "sample_wind", "sample_wind_many"):
        assert inspect.getsource(getattr(wind, name).py_func) == inspect.getsource(getattr(kernels, name).py_func), name
    assert wind.FASTMATH == kernels.FASTMATH


@pytest.mark.parametrize("size", [64, 48])  # a power of two (masked indices) and not (wrapped coordinates)
def test_the_wind_lookups_give_the_same_bits(size):
    from treesway import wind
    from treesway.dynamics import kernels

    field = wind.WindField(wind.WindParams(texture_size=size, gust=0.3, seed=4))
    rng = np.random.default_rng(0)
    pts = rng.uniform(-300, 300, (2000, 3))
    for t in (0.0, 1.7, 123.4):
        mean = np.array(field.mean_at(t))
        a = np.empty_like(pts)
        b = np.empty_like(pts)
        wind.sample_wind_many(field.textures, mean, field.shift, field.texel, t, pts, a)
        kernels.sample_wind_many(field.textures, mean, field.shift, field.texel, t, pts, b)
        assert np.array_equal(a, b)
        assert np.array_equal(field.sample(pts, t), a)


def test_the_atmospheric_lookup_is_the_dynamics_kernels_copy():
    """The atmospheric model's lookup: wind.py's copy is the kernels' text."""
    from treesway import wind
    from treesway.dynamics import kernels

    for name in ("_trilinear3", "atmos_time", "sample_atmos_at", "sample_atmos", "sample_atmos_many"):
        assert inspect.getsource(getattr(wind, name).py_func) == inspect.getsource(getattr(kernels, name).py_func), name


def test_the_atmospheric_lookups_give_the_same_bits():
    from treesway import wind
    from treesway.dynamics import kernels

    field = wind.WindField(wind.WindParams(model="atmospheric", canopy_height_m=8.0, box_cells=(64, 16, 8),
                                           gust=0.3, gust_direction_deg=10.0, step_gust_mps=2.0,
                                           step_gust_time_s=1.0, seed=4))
    rng = np.random.default_rng(0)
    pts = rng.uniform(-300, 300, (2000, 3))
    for t in (0.0, 1.7, 123.4, 5000.0):
        a = np.empty_like(pts)
        b = np.empty_like(pts)
        wind.sample_atmos_many(field.box_lookup, field.offsets, field.gust_table, field.atm, t, pts, a)
        kernels.sample_atmos_many(field.box_lookup, field.offsets, field.gust_table, field.atm, t, pts, b)
        assert np.array_equal(a, b)
        assert np.array_equal(field.sample(pts, t), a)


def test_the_exporters_quaternion_kernels_are_quat_copies():
    """The export kernels that turn quaternions into matrices and slerp keep
    copies of ``export/quat.py``'s, compiled with the same flags: the same
    text, and the same bits on random input."""
    from treesway.export import motion, quantize, quat

    for copy_of, name in ((motion, "_to_matrix"), (quantize, "_slerp")):
        assert inspect.getsource(getattr(copy_of, name).py_func) == inspect.getsource(getattr(quat, name).py_func), name
        assert copy_of._FAST == quat._FAST
    rng = np.random.default_rng(3)
    q = rng.normal(size=(500, 4))
    a, b = np.empty((500, 3, 3)), np.empty((500, 3, 3))
    quat._to_matrix(q, a)
    motion._to_matrix(q, b)
    assert np.array_equal(a, b)
    p, r, t = rng.normal(size=(500, 4)), rng.normal(size=(500, 4)), rng.uniform(0, 1, 500)
    a, b = np.empty((500, 4)), np.empty((500, 4))
    quat._slerp(p, r, t, a)
    quantize._slerp(p, r, t, b)
    assert np.array_equal(a, b)
