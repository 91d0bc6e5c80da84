"""Approach planning on TCDM task files, beside TCDM's own planner (long: not in CI).

    python bench/bench_plan_tcdm.py [--tcdm-root DIR] [--tasks a,b,...] [--robots own|adroit,dhand,dmanus]

Each task file is compiled (onto its own robot, or the robots given) and planned (CEM, seed 0),
the plan verified by replay. TCDM stores both its labelled pre-grasp (s_0 'initialized') and
the state its planner reached (s_0 'motion_planned'): their max joint difference is TCDM's
reached-vs-target gap; ours is the verified plan's max joint error to our pre-grasp. Both are
printed per task with the median and max over tasks.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import Results

from task_compiler.pipeline import Cache, compile_task
from task_compiler.plan.run import plan_bundle
from task_compiler.sources import tcdm_data
from task_compiler.sources.tcdm import ROBOT_NQ, load_tcdm_task

DEFAULT = ",".join(
    (
        "banana_pass1",
        "duck_lift",
        "mug_drink3",
        "flute_pass1",
        "spheremedium_lift",
        "toothpaste_lift",
        "mouse_lift",
        "waterbottle_lift",
        "alarmclock_lift",
        "cup_pour1",
        "dhand_alarmclock",
        "dhand_binoculars",
        "dhand_cup",
        "dhand_elephant",
        "dhand_waterbottle",
        "dmanus_coffeecan",
        "dmanus_crackerbox",
        "dmanus_sim2real",
    )
)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--tcdm-root", help="a TCDM tree (default: TCDM_ROOT, else the shipped copy)")
    ap.add_argument("--tasks", default=DEFAULT)
    ap.add_argument("--robots", default="own")
    args = ap.parse_args()
    os.environ.setdefault("TASK_COMPILER_PROGRESS", "0")
    root = tcdm_data.find(args.tcdm_root).path
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        cache = Cache(Path(tmp) / "cache")
        for name in args.tasks.split(","):
            f = root / "trajectories" / f"{name}.npz"
            t = load_tcdm_task(f)
            nq = ROBOT_NQ[t.robot]
            tcdm_gap = float(np.max(np.abs(t.motion_planned_qpos[:nq] - t.initialized_qpos[:nq])))
            for robot in [t.robot] if args.robots == "own" else args.robots.split(","):
                try:
                    b = compile_task(f, robot, Path(tmp) / "out", cache, fidelity="compiler").bundle
                except Exception as e:  # report, keep going
                    rows.append((name, robot, False, np.nan, np.nan, np.nan, 0.0, f"compile: {e}"[:60], tcdm_gap))
                    continue
                copy = Path(tmp) / "plan" / name / robot
                shutil.copytree(b, copy / b.name)
                t0 = time.perf_counter()
                res = plan_bundle(copy / b.name)
                v = res.verification
                why = (v.phase_failed + (f": {v.note}" if v.note else "")) if v.phase_failed else "-"
                if v.object_own_rotation > 0.2 or v.object_own_shift > 5e-4:
                    why += f" (object on its own: {v.object_own_shift * 1000:.1f} mm / {v.object_own_rotation:.1f} deg)"
                rows.append((name, robot, v.ok, v.max_joint_error, v.max_tip_error, v.object_shift, time.perf_counter() - t0, why, tcdm_gap if robot == t.robot else np.nan))
    print(f"{'task':22s} {'robot':7s} {'ok':3s} {'joint':>6s} {'tip mm':>6s} {'obj mm':>6s} {'s':>5s} {'TCDM gap':>8s}  failed phase")
    for r in rows:
        print(f"{r[0]:22s} {r[1]:7s} {'yes' if r[2] else 'no':3s} {r[3]:6.3f} {r[4] * 1000:6.1f} {r[5] * 1000:6.1f} {r[6]:5.1f} {r[8]:8.3f}  {r[7][:160]}")
    ok = [r for r in rows if r[2]]
    print(
        f"{len(ok)}/{len(rows)} verified; worst object displacement {np.nanmax([r[5] for r in rows]) * 1000:.1f} mm; "
        f"median {np.median([r[6] for r in rows if r[6] > 0]):.1f} / max {max(r[6] for r in rows):.1f} s per plan ({sum(np.isnan(r[3]) for r in rows)} did not compile)"
    )
    which = "own" if args.robots == "own" else args.robots.replace(",", "-")
    onto = "their own robots" if args.robots == "own" else args.robots
    title = f"Approach planning on {len(args.tasks.split(','))} TCDM task files onto {onto} (compiler profile)"
    res = Results(f"plan-tcdm-{which}" if args.tasks == DEFAULT else f"plan-tcdm-{which}-{len(rows)}", "Retargeting and planning", title)
    res.add("plans verified", f"{len(ok)}/{len(rows)}", "", "; ".join(f"{r[0]} on {r[1]}: {r[7][:80]}" for r in rows if not r[2]))
    res.add("worst object displacement", float(np.nanmax([r[5] for r in rows]) * 1000), "mm")
    res.add("median time per plan", float(np.median([r[6] for r in rows if r[6] > 0])), "s")
    own = [r for r in rows if not np.isnan(r[8]) and not np.isnan(r[3])]  # compiled, on its own robot
    if own:
        ours = np.array([r[3] for r in own])
        theirs = np.array([r[8] for r in own])
        print(
            f"reached-vs-target joint error over {len(own)} tasks on their own robot: ours median {np.median(ours):.3f} / max {np.max(ours):.3f} rad; "
            f"TCDM's motion_planned vs initialized median {np.median(theirs):.3f} / max {np.max(theirs):.3f} rad"
        )
        res.add("reached-against-target joint error, median / max", f"{np.median(ours):.3f} / {np.max(ours):.3f}", "rad", f"TCDM's own planner: {np.median(theirs):.3f} / {np.max(theirs):.3f} rad")
    keys = ("task", "robot", "ok", "joint_error", "tip_error_m", "object_shift_m", "seconds", "failed", "tcdm_gap")
    res.write(rows=[dict(zip(keys, [x if not (isinstance(x, float) and np.isnan(x)) else None for x in r])) for r in rows])


if __name__ == "__main__":
    main()
