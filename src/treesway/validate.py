"""Checks at the boundary: every public parameter enters through one of these.

Each error names the parameter, the value given and what is allowed; the CLI
prints it as one line and exits non-zero. The library raises the same
:class:`ParameterError` lines: a number must be a number (``speed="3"`` is
refused; only the command line, which reads text, passes ``text=True``).

The limits below are documented in ``docs/guarantees.md``; they keep every
product of inputs (masses, stiffnesses, frame counts) finite and every
allocation sized by what was asked.
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Iterable

MAX_SECONDS = 1.0e5
"""Longest simulated duration of any option (``--seconds``, ``--warmup``, ``--loop-fade``), s (about 28 h)."""
MAX_STEP_S = 1.0
"""Longest frame step of :meth:`treesway.scene.Scene.advance`, s (it sub-steps inside)."""
MAX_COORDINATE_M = 1.0e5
"""Largest absolute world coordinate of a branch base, m (100 km)."""
LENGTH_RANGE_M = (1.0e-4, 1.0e3)
"""Allowed branch length, m (0.1 mm to 1 km)."""
RADIUS_RANGE_M = (1.0e-5, 1.0e2)
"""Allowed branch radius, m (10 um to 100 m)."""
MAX_LEAF_SIZE_M = 10.0
"""Largest leaf length or width, m; leaf offsets from their branch are at most ``LENGTH_RANGE_M[1]``."""
MAX_PLANE_AREA_M2 = 1.0e4
"""Largest leaf-cluster plane area, m^2."""
MAX_BRANCHES = 1_000_000
"""Most branches in a tree."""
MAX_LEAVES = 5_000_000
"""Most leaves (and most leaf-cluster planes) in a tree."""


_INTEGER_TEXT = re.compile(r"[+-]?[0-9]{1,30}", re.ASCII)
MAX_SEED = 2**63 - 1
"""The largest seed (of a wind, a tree, a scene), as a scene file and every command take it: a signed 64-bit
integer, which every JSON reader that keeps 64-bit integers holds."""
"""An integer as a command line may spell it."""


class ParameterError(ValueError):
    """A parameter or input file had a value outside what is allowed."""


def _scalar(name: str, value: object, what: str, unit: str, text: bool) -> object:
    """``value`` if it is a real number (or, with ``text``, a string); bool,
    arrays, lists and other objects are refused."""
    if isinstance(value, str):
        if text:
            return value
        raise ParameterError(f"{name}: got the text {value!r}, expected {what}{_unit(unit)}")
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterError(f"{name}: got {_show(value)}, expected {what}{_unit(unit)}")
    return value


def _show(value: object) -> str:
    r = repr(value)
    return r if len(r) <= 60 else f"{r[:57]}..."


def boolean(name: str, value: object, spelling: str = "True or False") -> bool:
    """Return ``value`` as a Python bool if it is one (a numpy bool too: a
    sweep over a numpy array hands those), or raise ParameterError naming
    ``name``; 0, 1, "yes" and None are not booleans. ``spelling``: how
    the message writes the two (``true or false`` for a file's keys)."""
    import numpy as np

    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise ParameterError(f"{name}: got {_show(value)}, expected {spelling}")


class SimulationError(RuntimeError):
    """A simulation state went non-finite (or beyond any physical size) and
    cannot be stepped further; the message names the tree and the time."""


def number(name: str, value: object, *, min: float | None = None, max: float | None = None,
           min_inclusive: bool = True, unit: str = "", text: bool = False) -> float:
    """Return ``value`` as a finite float within bounds, or raise ParameterError.
    ``text``: a string that reads as a number is accepted (command lines)."""
    value = _scalar(name, value, "a number", unit, text)
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError, OverflowError):
        raise ParameterError(f"{name}: got {_show(value)}, expected a number{_unit(unit)}") from None
    if not math.isfinite(v):
        raise ParameterError(f"{name}: got {value!r}, expected a finite number{_unit(unit)}")
    if min is not None and (v < min or (not min_inclusive and v == min)):
        op = ">=" if min_inclusive else ">"
        raise ParameterError(f"{name}: got {value!r}, expected a number {op} {min:g}{_unit(unit)}")
    if max is not None and v > max:
        raise ParameterError(f"{name}: got {value!r}, expected a number <= {max:g}{_unit(unit)}")
    return v


def positive(name: str, value: object, unit: str = "", max: float | None = None) -> float:
    return number(name, value, min=0.0, min_inclusive=False, unit=unit, max=max)


def non_negative(name: str, value: object, unit: str = "", max: float | None = None) -> float:
    return number(name, value, min=0.0, unit=unit, max=max)


def duration(name: str, value: object, *, positive: bool = True, text: bool = False) -> float:
    """A simulated duration, s: > 0 (or >= 0 with ``positive=False``) and at most :data:`MAX_SECONDS`."""
    return number(name, value, min=0.0, min_inclusive=not positive, max=MAX_SECONDS, unit="s", text=text)


def integer(name: str, value: object, *, min: int | None = None, max: int | None = None,
            text: bool = False) -> int:
    """Return ``value`` as an int within bounds (a float with an integer value
    is accepted), or raise ParameterError. ``text``: digits in a string are
    accepted (command lines): ASCII only, an optional sign and at most 30
    digits (``int()`` would also take other scripts' digits, such as '\u0663')."""
    value = _scalar(name, value, "an integer", "", text)
    if isinstance(value, str):
        t = value.strip()
        if not _INTEGER_TEXT.fullmatch(t):
            long = re.fullmatch(r"[+-]?[0-9]+", t, re.ASCII) is not None
            raise ParameterError(f"{name}: got {_show(value)}, expected an integer "
                                 f"{'of at most 30 digits' if long else '(digits 0-9)'}")
        value = int(t)
    if isinstance(value, numbers.Integral):
        v = int(value)
    else:
        f = float(value)  # type: ignore[arg-type]
        if not (math.isfinite(f) and f.is_integer()):
            raise ParameterError(f"{name}: got {_show(value)}, expected an integer")
        v = int(f)
    if min is not None and v < min:
        raise ParameterError(f"{name}: got {v}, expected an integer >= {min}")
    if max is not None and v > max:
        raise ParameterError(f"{name}: got {v}, expected an integer <= {max}")
    return v


def name_key(name: object) -> str:
    """A name as names are compared: lower case, hyphens, underscores and
    runs of white space as one space (``Fresh_Breeze`` -> ``fresh breeze``)."""
    return " ".join(str(name).lower().replace("-", " ").replace("_", " ").split())


def close_hint(value: object, allowed: Iterable[str]) -> str:
    """`` (did you mean 'birch'?)`` for a misspelt ``value`` (``'brich'``):
    the closest of ``allowed`` (difflib's ratio 0.6 or more, case and the
    spelling of spaces aside), or ``""``."""
    import difflib

    if not isinstance(value, str):
        return ""
    keys = {name_key(n): n for n in allowed}
    close = difflib.get_close_matches(name_key(value), list(keys), n=1)
    return f" (did you mean {keys[close[0]]!r}?)" if close else ""


def choice(name: str, value: object, allowed: Iterable[str]) -> str:
    allowed = list(allowed)
    if not isinstance(value, str) or value not in allowed:
        raise ParameterError(f"{name}: got {value!r}{close_hint(value, allowed)}, expected one of {', '.join(allowed)}")
    return str(value)


_CONTROL = re.compile("[\x00-\x1f\x7f-\x9f]")


def printable(text: object) -> str:
    """``text`` with every control character (C0, DEL, C1) written as its
    escape (``\\x1b``, ``\\n``), the way ``repr`` writes it: a name from a file
    or the command line printed with it cannot move the cursor, retitle or
    clear the terminal, or add a line."""
    return _CONTROL.sub(lambda m: repr(m.group())[1:-1], str(text))


def _unit(unit: str) -> str:
    return f" ({unit})" if unit else ""


def within(name: str, values: object, lo: float, hi: float, unit: str = "") -> None:
    """Every entry of ``values`` (finite numbers, any shape) lies in ``lo..hi``;
    else ParameterError naming the first entry outside."""
    import numpy as np

    try:
        a = np.asarray(values, np.float64)
    except (TypeError, ValueError):
        return  # not numbers: the shape and type checks report it
    if a.size == 0:
        return
    flat = a.reshape(a.shape[0], -1) if a.ndim > 1 else a.reshape(-1, 1)
    bad = np.flatnonzero(((flat < lo) | (flat > hi)).any(axis=1))
    if bad.size:
        i = int(bad[0])
        got = flat[i, 0] if flat.shape[1] == 1 else flat[i].tolist()
        raise ParameterError(f"{name}: entry {i} is {got}, expected values from {lo:g} to {hi:g}{_unit(unit)}")


def tree_limits(base: object, length: object, radius: object, leaf_offset: object = None,
                leaf_length: object = None, leaf_width: object = None, plane_area: object = None) -> None:
    """The documented ranges of a tree's arrays (see the limits above), so
    masses, stiffnesses and frequencies stay finite: ParameterError otherwise."""
    within("branch base", base, -MAX_COORDINATE_M, MAX_COORDINATE_M, "m")
    within("branch length", length, *LENGTH_RANGE_M, unit="m")
    within("branch radius", radius, *RADIUS_RANGE_M, unit="m")
    if leaf_offset is not None:
        within("leaf offset", leaf_offset, -LENGTH_RANGE_M[1], LENGTH_RANGE_M[1], "m")
    for nm, v in (("leaf length", leaf_length), ("leaf width", leaf_width)):
        if v is not None:
            within(nm, v, 0.0, MAX_LEAF_SIZE_M, "m")
    if plane_area is not None:
        within("plane area", plane_area, 0.0, MAX_PLANE_AREA_M2, "m^2")


# ---------------------------------------------------------------------------
# the machine's memory
# ---------------------------------------------------------------------------


def _cgroup_limit() -> int | None:
    """The memory limit of this process's control group (a container), bytes, or None."""
    for f in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            with open(f, encoding="ascii") as fh:
                text = fh.read().strip()
        except (OSError, ValueError):
            continue
        if text.isdigit() and int(text) < 2**60:
            return int(text)
    return None


def physical_memory_bytes() -> int | None:
    """The memory this process may use at most, bytes: the machine's
    physical memory (``SC_PHYS_PAGES * SC_PAGE_SIZE``), or a container's
    limit where lower; None where the system does not say."""
    import os

    try:
        total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        total = -1
    limits = [n for n in (total if total > 0 else None, _cgroup_limit()) if n is not None]
    return min(limits) if limits else None


def available_memory_bytes() -> int | None:
    """Memory that can be had now without swapping, bytes: ``MemAvailable``
    of ``/proc/meminfo`` (Linux), else the physical memory; None where
    neither is known."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
                    phys = physical_memory_bytes()
                    return min(avail, phys) if phys else avail
    except (OSError, ValueError, IndexError):
        pass
    return physical_memory_bytes()


def memory_limit_gib(name: str, value: object, *, text: bool = False) -> float:
    """A memory limit in GiB: above 0 and at most the memory this process
    may use (:func:`physical_memory_bytes`) -- a larger one would let a run
    start that can only die of a MemoryError or the OOM killer."""
    gib = number(name, value, min=0.0, min_inclusive=False, unit="GiB", text=text)
    phys = physical_memory_bytes()
    if phys is not None and gib * 2**30 > phys:
        raise ParameterError(f"{name}: got {gib:g} GiB, more than the {phys / 2**30:.3g} GiB of memory this "
                             "machine has for the process; give at most that")
    return gib
