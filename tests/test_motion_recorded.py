"""The motion is bit-identical to a recorded run (scripts/record_motion.py).

A restructuring (moving modules, regrouping kernel arguments) must not move a
single bit of the motion: the paper tree under both methods and a 20-tree
mixed forest, 5 s each in the paper's model, are compared by a SHA-256 of the
final state. A change that is meant to change the motion re-records the file
and says why in its commit.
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


@pytest.mark.parametrize("name", [name for name, _ in record_motion.cases()])
def test_motion_matches_the_record(name):
    factory = dict(record_motion.cases())[name]
    got = record_motion.run_case(factory)
    want = RECORDED[name]
    assert got["n_branch"] == want["n_branch"]
    if got["sha256"] != want["sha256"]:
        d = np.abs(np.array(got["tips"]) - np.array(want["tips"])).max(axis=(1, 2))
        pytest.fail(f"{name}: the motion differs from the record; largest probe-tip difference every 0.5 s (m): "
                    + " ".join(f"{x:.1e}" for x in d))
