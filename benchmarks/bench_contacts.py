"""Cost and robustness of branch-branch contact (a benchmark, not a test).

Prints, with the machine and library versions:

1. the paper tree in the paper's wind (aero, one core): the CPU time of a
   frame's aero step (every sub-step of the kernels) and of the contact pass
   that follows it, each timed separately over the same frames; and the whole
   frame with collisions on against off on the wall clock, interleaved, best
   of several runs.
   The share of the contact pass in the aero step is the number to track
   (the goal: <= 25 %);
2. the same split for forests of generated trees (10^4 and 10^5 branches;
   crowns 6 m apart, so neighbouring trees touch);
3. a storm (Beaufort 10) on the paper tree for ten simulated minutes with
   collisions: finite, the largest swing, contacts per second, the time;
4. ``treesway simulate --forest 100``'s forest (100 paper trees at the
   default spacing) in the paper's wind, the ``paper`` model against
   ``full`` with the trunk free (``--model full --sway-trunk``), both
   threads: CPU ms a frame of the kernels and of the contact pass (and of
   its queries between trees), contacts and queries a frame, and the ratio
   of the two models' frames (the wall clock of a shared machine is
   unreliable; the ratio of the same run is the number to track: the
   ``full`` forest should cost little more than the ``paper`` one).

The machine has few cores shared with other work: run it twice when a
number matters. Run: ``.venv/bin/python benchmarks/bench_contacts.py [--quick] [--only 4]``
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

ONLY_4 = sys.argv[sys.argv.index("--only") + 1:][:1] == ["4"] if "--only" in sys.argv else False
if not ONLY_4:  # section 4 runs on both threads (in a process of its own when the others run)
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from bench_core import load, machine  # noqa: E402
from treesway import DynamicsParams, Simulator, WindField, WindParams, forest, generate_tree, preset  # noqa: E402
from treesway.analysis.contacts import time_contact_split  # noqa: E402
from treesway.contacts import Contacts  # noqa: E402
from treesway.trees.generate import generated_params  # noqa: E402
from treesway.wind import named_wind  # noqa: E402


def split_timing(model, wind: WindField, frames: int, dt: float, warm: int, single_list: bool = False) -> dict:
    """Each frame: the kernels' aero step, then the contact pass, timed apart
    in CPU time of this process (together they are what ``Simulator.step``
    does with collisions on; analyze's own split). ``single_list``: a forest
    with one candidate list over all its trees (the previous pass)."""
    r = time_contact_split(Simulator(model, wind, DynamicsParams(model="paper", collisions=False)), dt, warm, frames,
                           single_list=single_list)
    return {"step_ms": r["aero_step_ms_per_frame"], "pass_ms": r["contact_pass_ms_per_frame"],
            "share": r["share_of_aero_step"], "contacts": r["contacts_per_frame"],
            "rebuilds": r["rebuilds_per_frame"], "candidates": r["candidate_pairs"]}


def whole_frames(model, wind: WindField, frames: int, dt: float, warm: int, reps: int) -> tuple[float, float]:
    """Best-of-``reps`` ms per frame of ``Simulator.step`` with collisions off
    and on, the two runs interleaved."""
    sims = {on: Simulator(model, wind, DynamicsParams(model="paper", collisions=on)) for on in (False, True)}
    for s in sims.values():
        for _ in range(warm):
            s.step(dt)
    best = {False: np.inf, True: np.inf}
    for _ in range(reps):
        for on, s in sims.items():
            t0 = time.perf_counter()
            for _ in range(frames):
                s.step(dt)
            best[on] = min(best[on], (time.perf_counter() - t0) / frames * 1e3)
    return best[False], best[True]


def forest_models(frames: int, warm: int, dt: float = 1 / 30) -> dict[str, dict]:
    """Section 4: the forest of ``simulate --forest 100`` in the paper's wind,
    ``paper`` and ``full`` with the trunk free; CPU ms a frame (both threads)
    of the kernels' step and of the contact pass that follows it, and of the
    pass's queries between trees (``ForestContacts._query``)."""
    from treesway.contacts import make_contacts
    from treesway.dynamics import set_threads
    from treesway.scene.file import build_forest, forest_spec

    set_threads(2)
    model = build_forest(forest_spec(100, "paper", seed=0))
    out = {}
    for name, params in (("paper", DynamicsParams(model="paper", fix_roots=True, collisions=False)),
                         ("full, trunk free", DynamicsParams(model="full", fix_roots=False, collisions=False))):
        sim = Simulator(model, WindField(WindParams()), params)
        contacts = make_contacts(model, params.contact, fix_roots=params.fix_roots,
                                 whole_chains=params.model == "full")
        query = contacts._query
        spent = [0.0, 0]

        def timed(*a, query=query, spent=spent):
            t0 = time.process_time()
            query(*a)
            spent[0] += time.process_time() - t0
            spent[1] += 1

        contacts._query = timed  # type: ignore[method-assign]
        t_step = t_pass = 0.0
        n_contacts = n_between = 0
        for k in range(warm + frames):
            if k == warm:
                t_step = t_pass = spent[0] = 0.0
                spent[1] = n_contacts = n_between = 0
            t0 = time.process_time()
            sim.step(dt)
            t1 = time.process_time()
            n_contacts += contacts.resolve(sim.state)
            t_pass += time.process_time() - t1
            t_step += t1 - t0
            n_between += contacts.n_contacts_between
        out[name] = {"step_ms": t_step / frames * 1e3, "pass_ms": t_pass / frames * 1e3,
                     "query_ms": spent[0] / frames * 1e3, "queries": spent[1] / frames,
                     "contacts": n_contacts / frames, "between": n_between / frames,
                     "candidates": contacts.n_candidates}
    set_threads(None)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer frames, a one-minute storm, no 10^5 forest")
    ap.add_argument("--only", type=int, choices=(4,), default=None, help="run section 4 alone")
    args = ap.parse_args()
    frames = 120 if args.quick else 480
    dt = 1 / 24
    if args.only == 4:
        section_4(args.quick)
        return
    print(f"machine: {machine()}")
    print("one core (NUMBA_NUM_THREADS=1); frame step 1/24 s")

    paper = preset("paper")
    wind = WindField(WindParams())
    r = split_timing(paper, wind, frames, dt, warm=8 * 24)
    off, on = whole_frames(paper, wind, frames // 4, dt, warm=48, reps=3 if args.quick else 6)
    print("\n[1] paper tree (1160 branches), paper wind, aero")
    print(f"  aero step     {r['step_ms']:7.3f} ms a frame")
    print(f"  contact pass  {r['pass_ms']:7.3f} ms a frame = {r['share'] * 100:5.1f} % of the aero step   "
          f"goal <= 25 %   ({r['contacts']:.1f} contacts, {r['rebuilds']:.2f} list rebuilds a frame, "
          f"<= {r['candidates']} candidate pairs)")
    print(f"  whole frame, best of interleaved runs: collisions off {off:.3f} ms, on {on:.3f} ms "
          f"(+{(on / off - 1) * 100:.1f} %)")

    print("\n[2] forests of generated trees (aero, no leaves), crowns 6 m apart; CPU ms a frame (both threads)")
    unit = generate_tree(generated_params(1000), seed=1)
    for k in ([10] if args.quick else [10, 100]):
        side = int(np.ceil(np.sqrt(k)))
        offs = np.array([[6.0 * (i % side), 0.0, 6.0 * (i // side)] for i in range(k)])
        model = forest([unit] * k, offs, yaw=np.linspace(0.0, 2 * np.pi, k, endpoint=False))
        n = max(8, frames * 1000 // model.n_branch)
        across = Contacts(model).rest_overlaps
        for single in (True, False):
            r = split_timing(model, wind, n, dt, warm=48, single_list=single)
            what = "one list over the forest (previous)" if single else "each tree's list + between trees"
            print(f"  {model.n_branch:>7,d} branches, {what}: aero step {r['step_ms']:8.2f} ms, contact pass "
                  f"{r['pass_ms']:7.2f} ms = {r['share'] * 100:5.1f} %  ({r['contacts']:.1f} contacts, "
                  f"{r['rebuilds']:.2f} rebuilds a frame; {len(across)} pairs overlapping at rest, left out)")

    minutes = 1.0 if args.quick else 10.0
    storm = named_wind("storm")
    sim = Simulator(paper, WindField(storm), DynamicsParams(model="paper"))
    worst = 0.0
    t0 = time.perf_counter()
    n_frames = int(minutes * 60 / dt)
    for _ in range(n_frames):
        sim.step(dt)
        worst = max(worst, float((np.linalg.norm(sim.state.u, axis=1) / paper.branch_length).max()))
    wall = time.perf_counter() - t0
    c = sim.contacts
    assert c is not None
    print(f"\n[3] storm ({storm.speed:g} m/s, turbulence {storm.turbulence:.3g} m/s), paper tree, collisions on, "
          f"{minutes:g} simulated minutes")
    print(f"  finite {bool(np.isfinite(sim.state.u).all() and np.isfinite(sim.state.v).all())}; largest swing "
          f"|u|/L {worst:.2f} ({np.degrees(np.arctan(worst)):.0f} deg); {c.total_contacts / (n_frames * dt):.0f} "
          f"contacts/s; {wall:.0f} s wall ({n_frames * dt / wall:.1f}x real time)")

    subprocess.run([sys.executable, __file__, "--only", "4"] + (["--quick"] if args.quick else []), check=True)


def section_4(quick: bool) -> None:
    print(f"\nmachine: {machine()}")
    print(f"[4] simulate --forest 100 (100 paper trees, default spacing), paper wind, 1/30 s, two threads; "
          f"{load()} before")
    r = forest_models(frames=90 if quick else 300, warm=150)
    for name, x in r.items():
        print(f"  {name:17s} kernels {x['step_ms']:7.1f} ms, contact pass {x['pass_ms']:7.1f} ms a frame "
              f"(queries between trees {x['query_ms']:6.1f} ms, {x['queries']:.2f} a frame); "
              f"{x['contacts']:.0f} contacts a frame, {x['between']:.0f} between trees; {x['candidates']} candidates")
    p, f = r["paper"], r["full, trunk free"]
    print(f"  full / paper: contact pass {f['pass_ms'] / p['pass_ms']:.2f}, whole frame "
          f"{(f['step_ms'] + f['pass_ms']) / (p['step_ms'] + p['pass_ms']):.2f}; {load()} after")


if __name__ == "__main__":
    main()
