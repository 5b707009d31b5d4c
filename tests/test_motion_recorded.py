"""The motion stays the recorded run's (scripts/record_motion.py).

A restructuring (moving modules, regrouping kernel arguments) must not move the
motion: the paper tree under both methods and a 20-tree mixed forest, 5 s each
in the paper's model, are compared with a record made before the change (probe
tips every 0.5 s; the script's ``--check`` compares a SHA-256 of the final
state, bit for bit, on the machine the record was made on). A change that is
meant to change the motion re-records the file and says why in its commit.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
spec = importlib.util.spec_from_file_location("record_motion", ROOT / "scripts" / "record_motion.py")
assert spec is not None and spec.loader is not None
record_motion = importlib.util.module_from_spec(spec)
spec.loader.exec_module(record_motion)

RECORDED = json.loads(record_motion.RECORD.read_text())


# The record was made on one machine; the compiled kernels differ in the last
# bits between CPUs (FMA contraction, AVX-512 or AVX2 code) and between a
# kernel compiled in the process and the same one loaded from numba's cache
# (measured: up to 4e-15 m on the paper tree's tips). So the test compares the
# probe tips every 0.5 s at a tolerance a million times above that and far below
# any real change of the motion. The paper cases are compared over the whole
# 5 s; the forest's contacts are a threshold decision that turns a last-bit
# difference into millimetres after a second or two (measured: 1e-14 m at 1 s,
# 6e-9 m at 1.5 s, 1 cm at 4.5 s), so it is compared over its first second.
# `scripts/record_motion.py --check` compares the SHA-256 of the whole final
# state: bit for bit, for a change checked on one machine against a record made
# there.
TOLERANCE_M = 1e-9
COMPARED_S = {"forest-20-aero": 1.0}


@pytest.mark.parametrize("name", [name for name, _ in record_motion.cases()])
def test_motion_matches_the_record(name):
    factory = dict(record_motion.cases())[name]
    got = record_motion.run_case(factory)
    want = RECORDED[name]
    assert got["n_branch"] == want["n_branch"]
    n = int(round(COMPARED_S.get(name, record_motion.SECONDS) * 2))
    d = np.abs(np.array(got["tips"][:n]) - np.array(want["tips"][:n])).max(axis=(1, 2))
    assert len(d) == n >= 2
    if not (d <= TOLERANCE_M).all():
        pytest.fail(f"{name}: the motion differs from the record; largest probe-tip difference every 0.5 s (m): "
                    + " ".join(f"{x:.1e}" for x in d))
