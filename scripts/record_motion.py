"""Record the motion the bit-identity test (tests/test_motion_recorded.py) compares against.

Run once before a change that must not change the motion, commit the file it
writes (tests/data/motion_recorded.json), then make the change: the test fails
on any bit that moved. Each case is a scene stepped 5 s at 1/30 s; the record
holds a SHA-256 of the final state's arrays (bit for bit) and 16 branches'
tips every 0.5 s (to say where a difference starts).

    .venv/bin/python scripts/record_motion.py            # rewrite the record
    .venv/bin/python scripts/record_motion.py --check    # compare, print the first difference
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

RECORD = Path(__file__).resolve().parent.parent / "tests" / "data" / "motion_recorded.json"
SECONDS, FPS = 5.0, 30

# The paper's wind, and the named moderate breeze spelled out field by field
# (named winds may change their model; these stay the wind the record was made in).
PAPER_WIND = dict(speed=3.8, direction_deg=0.0, turbulence=2.2, beta=3.0)
BREEZE_WIND = dict(speed=6.7, direction_deg=0.0, turbulence=2.2, beta=5.0 / 3.0, gust=0.2, gust_direction_deg=10.0)


def _forest_model():
    import treesway

    names = ["conifer", "broadleaf", "birch", "sapling", "beech"]
    models = [treesway.preset(names[i % len(names)], seed=i) for i in range(20)]
    xy = np.array([[8.0 * (i % 5) - 16.0, 0.0, 8.0 * (i // 5) - 12.0] for i in range(20)])
    return treesway.forest(models, xy, yaw=np.radians(37.0 * np.arange(20)))


def cases():
    """(name, scene factory) for each recorded case."""
    import treesway
    from treesway.scene import Scene

    def paper(method):
        return lambda: Scene(treesway.preset("paper"), treesway.WindParams(**_wind_kw(PAPER_WIND)),
                             treesway.DynamicsParams(method=method, **_paper_model()), seed=0)

    def woods():
        return Scene(_forest_model(), treesway.WindParams(**_wind_kw(BREEZE_WIND)),
                     treesway.DynamicsParams(method="aero", **_paper_model()), seed=3)

    return [("paper-aero", paper("aero")), ("paper-spring", paper("spring")), ("forest-20-aero", woods)]


def _paper_model() -> dict:
    """The dynamics model that reproduces the recorded motion (the paper's), where the model can be chosen."""
    from dataclasses import fields

    import treesway

    return {"model": "paper"} if "model" in {f.name for f in fields(treesway.DynamicsParams)} else {}


def _wind_kw(kw: dict) -> dict:
    from dataclasses import fields

    import treesway

    return {**kw, "model": "paper"} if "model" in {f.name for f in fields(treesway.WindParams)} else kw


def run_case(factory) -> dict:
    scene = factory()
    n = scene.model.n_branch
    probe = np.linspace(0, n - 1, 16).astype(int)
    tips = []
    frames = int(round(SECONDS * FPS))
    for f in range(1, frames + 1):
        scene.advance(1.0 / FPS)
        if f % (FPS // 2) == 0:
            tips.append(scene.state.tip[probe].tolist())
    st = scene.state
    h = hashlib.sha256()
    for a in (st.u, st.v, st.rot, st.pos, st.tip):
        h.update(np.ascontiguousarray(a, np.float64).tobytes())
    return {"n_branch": int(n), "sha256": h.hexdigest(), "tips": tips}


def record() -> dict:
    return {name: run_case(f) for name, f in cases()}


if __name__ == "__main__":
    got = record()
    if "--check" in sys.argv:
        want = json.loads(RECORD.read_text())
        bad = 0
        for name, w in want.items():
            g = got[name]
            same = g["sha256"] == w["sha256"]
            print(f"{name}: {'same' if same else 'DIFFERENT'}")
            if not same:
                bad += 1
                d = np.abs(np.array(g["tips"]) - np.array(w["tips"])).max(axis=(1, 2))
                print("  largest tip difference every 0.5 s (m):", " ".join(f"{x:.2e}" for x in d))
        sys.exit(1 if bad else 0)
    RECORD.write_text(json.dumps(got, indent=1) + "\n")
    print(f"wrote {RECORD}")
