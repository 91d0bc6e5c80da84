"""ADROIT tele-op source on the 25 real DAPG door demonstrations (../shared/data/dapg).

    python bench/bench_adroit.py [--data door-v0_demos.pickle]   (default: ADROIT_DATA, else the reference data's dapg/)

Prints per demo: steps, final hinge angle, success (>= 1.35 rad), how far the stored
observations are from the replay (hand joints); the replay time; that the three containers
(DAPG pickle, D4RL, Minari built from two demos) give identical episodes; and door-open
compiled cold onto Adroit, D'Hand and D'Manus with the validation gate's verdict.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import Results, reference

from task_compiler.pipeline import Cache, compile_task
from task_compiler.sources import adroit
from task_compiler.synthetic.adroit import to_d4rl, to_minari


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path)
    args = ap.parse_args()
    os.environ.setdefault("TASK_COMPILER_PROGRESS", "0")
    args.data = args.data or reference("dapg/door-v0_demos.pickle", adroit.ENV_ADROIT_DATA)
    res = Results("adroit", "Compiling", f"ADROIT tele-op source: the {args.data.name} demonstrations replayed, and door-open compiled onto three hands")
    t0 = time.perf_counter()
    eps = adroit.read_episodes(args.data)
    t_read = time.perf_counter() - t0
    t0 = time.perf_counter()
    reps = [adroit.replay(e) for e in eps]
    t_rep = time.perf_counter() - t0
    print(f"{len(eps)} {eps[0].env} demos read in {t_read:.2f} s, replayed in {t_rep:.2f} s ({sum(len(e) for e in eps) / t_rep:.0f} steps/s)")
    res.add(f"replay of the {len(eps)} demos", t_rep, "s", f"{sum(len(e) for e in eps) / t_rep:.0f} steps/s")
    print(f"{'demo':>4} {'steps':>5} {'hinge':>6} {'ok':>3} {'pre-grasp':>9} {'obs err med':>11} {'max':>6}")
    for r in reps:
        w = adroit.manipulation_window(r)
        print(f"{r.episode.index:4d} {len(r.episode):5d} {r.final_measure:6.3f} {'yes' if r.success else 'no':>3} {w.pregrasp:9d} {r.obs_error[0]:11.4f} {r.obs_error[1]:6.3f}")
    meds = np.array([r.obs_error[0] for r in reps])
    maxs = np.array([r.obs_error[1] for r in reps])
    best = adroit.choose(reps, None, args.data)
    print(f"successful: {sum(r.success for r in reps)}/{len(reps)}; chosen: demo {best.episode.index} ({best.final_measure:.3f} rad)")
    print(f"stored observations vs replay (hand joints): median over demos {np.median(meds):.4f} rad, worst median {meds.max():.4f}, worst max {maxs.max():.3f}")
    res.add("demos that end past DAPG's 1.35 rad", f"{sum(r.success for r in reps)}/{len(reps)}")
    res.add("stored observations against the replay, hand joints: median over demos", float(np.median(meds)), "rad", f"worst median {meds.max():.4f}, worst max {maxs.max():.3f}")
    again = adroit.replay(eps[best.episode.index])
    print(f"replay determinism: identical = {np.array_equal(again.qpos, best.qpos)}")
    res.add("a demo replayed twice gives identical states", bool(np.array_equal(again.qpos, best.qpos)))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        two = eps[:2]
        d4 = adroit.read_episodes(to_d4rl(two, tmp / "door.hdf5"))
        mi = adroit.read_episodes(to_minari(two, tmp / "minari"))
        same = all(
            np.allclose(a.actions, b.actions, atol=1e-6)
            and np.array_equal(a.actions, c.actions)
            and all(np.array_equal(a.init_state[k], b.init_state[k]) and np.array_equal(a.init_state[k], c.init_state[k]) for k in a.init_state)
            for a, b, c in zip(two, d4, mi)
        )
        print(f"DAPG / D4RL / Minari (2 demos): identical episodes = {same}")
        res.add("DAPG pickle, D4RL and Minari copies of 2 demos give identical episodes", bool(same))
        cache = Cache(tmp / "cache")
        for robot in ("adroit", "dhand", "dmanus"):
            t0 = time.perf_counter()
            out = compile_task(adroit.task_spec("door-open", args.data), robot, tmp / "out", cache)
            dt = time.perf_counter() - t0
            print(f"door-open -> {robot:7s} {dt:5.1f} s  gate passed, {len(out.warnings)} warning(s)  ({out.bundle.relative_to(tmp)})")
            res.add(f"door-open onto {robot}, cold compile through the gate", dt, "s", f"{len(out.warnings)} warning(s)")
    res.write(demos=[{"index": r.episode.index, "steps": len(r.episode), "hinge": r.final_measure, "success": bool(r.success)} for r in reps])


if __name__ == "__main__":
    main()
