"""Approach planning on the embedded tasks (and any bundles given): success, worst figures, time.

    python bench/bench_plan.py [BUNDLE ...] [--robots adroit,dhand,dmanus]

Each bundle is planned (CEM, seed 0) and verified by replaying the stored actions: the
pre-grasp reached within 0.05 rad and 5 mm, the object moved <= 5 mm and <= 2 degrees, no
hand-table contact. Nothing is written (plans go to a temporary copy).
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

from _common import REPO, Results

from task_compiler.paths import cache_dir
from task_compiler.pipeline import Cache, compile_task
from task_compiler.plan.run import plan_bundle
from task_compiler.taskspec import embedded_tasks


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("bundles", nargs="*")
    ap.add_argument("--robots", default="adroit,dhand,dmanus")
    args = ap.parse_args()
    os.environ.setdefault("TASK_COMPILER_PROGRESS", "0")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        bundles = [Path(b) for b in args.bundles]
        if not bundles:
            for task in embedded_tasks(REPO / "raw_data"):
                for robot in args.robots.split(","):
                    bundles.append(compile_task(task, robot, Path(tmp) / "compiled", Cache(cache_dir())).bundle)
        for i, b in enumerate(bundles):
            copy = Path(tmp) / "plan" / str(i) / b.parent.name
            shutil.copytree(b, copy / b.name)
            t0 = time.perf_counter()
            res = plan_bundle(copy / b.name)
            v = res.verification
            rows.append((f"{b.parent.parent.name}/{b.parent.name}", v.ok, v.phase_failed or "-", v.max_joint_error, v.max_tip_error, v.object_shift, v.object_rotation, time.perf_counter() - t0))
    print(f"{'bundle':28s} {'ok':3s} {'joint err':>9s} {'tip mm':>7s} {'obj mm':>7s} {'obj deg':>7s} {'s':>6s}  failed phase")
    for r in rows:
        print(f"{r[0]:28s} {'yes' if r[1] else 'no':3s} {r[3]:9.3f} {r[4] * 1000:7.1f} {r[5] * 1000:7.1f} {r[6]:7.2f} {r[7]:6.1f}  {r[2]}")
    ok = [r for r in rows if r[1]]
    print(
        f"{len(ok)}/{len(rows)} verified; worst object displacement {max(r[5] for r in rows) * 1000:.1f} mm, worst final joint error {max(r[3] for r in rows):.3f}; "
        f"median {sorted(r[7] for r in rows)[len(rows) // 2]:.1f} s, max {max(r[7] for r in rows):.1f} s per plan (its two CEM starts in two processes)"
    )
    title = "Approach planning (CEM, seed 0), verified by replaying the stored actions" + (", the embedded tasks on " + args.robots if not args.bundles else "")
    res = Results("plan" if not args.bundles else "plan-given", "Retargeting and planning", title)
    res.add("plans verified", f"{len(ok)}/{len(rows)}", "", ", ".join(f"{r[0]}: {r[2]}" for r in rows if not r[1]))
    res.add("worst final joint error", max(r[3] for r in rows), "rad")
    res.add("worst fingertip error", max(r[4] for r in rows) * 1000, "mm")
    res.add("worst object displacement", max(r[5] for r in rows) * 1000, "mm")
    res.add("median time per plan", sorted(r[7] for r in rows)[len(rows) // 2], "s", "two CEM starts in two processes")
    res.write(rows=[dict(zip(("bundle", "ok", "failed", "joint_error", "tip_error_m", "object_shift_m", "object_rotation_deg", "seconds"), r)) for r in rows])


if __name__ == "__main__":
    main()
