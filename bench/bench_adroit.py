"""ADROIT tele-op source on the 25 real DAPG door demonstrations (../shared/data/dapg).

    python bench/bench_adroit.py [--data door-v0_demos.pickle]

Prints per demo: steps, final hinge angle, success (>= 1.35 rad), how far the stored
observations are from the replay (hand joints); the replay time; that the three containers
(DAPG pickle, D4RL, Minari built from two demos) give identical episodes; and door-open
compiled cold onto Adroit, D'Hand and D'Manus with the validation gate's verdict.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
os.environ.setdefault("TASK_COMPILER_PROGRESS", "0")

import numpy as np  # noqa: E402

from task_compiler.pipeline import Cache, compile_task  # noqa: E402
from task_compiler.sources import adroit  # noqa: E402
from task_compiler.synthetic.adroit import to_d4rl, to_minari  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = Path(os.environ.get("TASK_COMPILER_REFERENCE", REPO.parent / "shared" / "data")) / "dapg" / "door-v0_demos.pickle"
    ap.add_argument("--data", type=Path, default=default)
    args = ap.parse_args()
    t0 = time.perf_counter()
    eps = adroit.read_episodes(args.data)
    t_read = time.perf_counter() - t0
    t0 = time.perf_counter()
    reps = [adroit.replay(e) for e in eps]
    t_rep = time.perf_counter() - t0
    print(f"{len(eps)} {eps[0].env} demos read in {t_read:.2f} s, replayed in {t_rep:.2f} s ({sum(len(e) for e in eps) / t_rep:.0f} steps/s)")
    print(f"{'demo':>4} {'steps':>5} {'hinge':>6} {'ok':>3} {'pre-grasp':>9} {'obs err med':>11} {'max':>6}")
    for r in reps:
        w = adroit.manipulation_window(r)
        print(f"{r.episode.index:4d} {len(r.episode):5d} {r.final_measure:6.3f} {'yes' if r.success else 'no':>3} {w.pregrasp:9d} {r.obs_error[0]:11.4f} {r.obs_error[1]:6.3f}")
    meds = np.array([r.obs_error[0] for r in reps])
    maxs = np.array([r.obs_error[1] for r in reps])
    best = adroit.choose(reps, None, args.data)
    print(f"successful: {sum(r.success for r in reps)}/{len(reps)}; chosen: demo {best.episode.index} ({best.final_measure:.3f} rad)")
    print(f"stored observations vs replay (hand joints): median over demos {np.median(meds):.4f} rad, worst median {meds.max():.4f}, worst max {maxs.max():.3f}")
    again = adroit.replay(eps[best.episode.index])
    print(f"replay determinism: identical = {np.array_equal(again.qpos, best.qpos)}")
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
        cache = Cache(tmp / "cache")
        for robot in ("adroit", "dhand", "dmanus"):
            t0 = time.perf_counter()
            res = compile_task(adroit.task_spec("door-open", args.data), robot, tmp / "out", cache)
            print(f"door-open -> {robot:7s} {time.perf_counter() - t0:5.1f} s  gate passed, {len(res.warnings)} warning(s)  ({res.bundle.relative_to(tmp)})")


if __name__ == "__main__":
    main()
