"""compile-all on the local process pool and on a local Ray, side by side on the same cores, and
what a cluster would take.

    python bench/bench_scale.py [--tasks 10] [--robots adroit,dhand,dmanus] [-j 2]

Ray is started before the clock runs (its start is printed apart: once per run, not per compile).
Each launcher compiles the same TCDM tasks (the first --tasks files of the TCDM-50 catalog that
have one, in catalog order) onto each robot from a cold cache of its own, with -j workers (Ray:
``num_cpus=-j``, one CPU per compile). Prints each launcher's wall time and Ray's overhead over the
local pool (goal <= 10 %), then, from the measured per-compile times, the makespan of the whole
TCDM-50 x 3 robots on N nodes of C cores (on paper: the longest compile bounds it; Ray's measured
per-task overhead added per task).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from _common import Results


def run(launcher, tasks, robots, root: Path, jobs: int, data):
    from task_compiler.compile_all import compile_suite

    t0 = time.perf_counter()
    rows = []
    for robot in robots:
        rows += compile_suite("tcdm50", robot, root / "out", root / "cache", jobs=jobs, data=data, progress=False, launcher=launcher, tasks=tasks)
    return time.perf_counter() - t0, rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--tasks", type=int, default=10)
    ap.add_argument("--robots", default="adroit,dhand,dmanus")
    ap.add_argument("-j", "--jobs", type=int, default=2)
    ap.add_argument("--ray-first", action="store_true", help="run Ray before the local pool (the second run finds the files in the OS page cache)")
    args = ap.parse_args()
    os.environ.setdefault("TASK_COMPILER_PROGRESS", "0")
    from task_compiler import catalog
    from task_compiler.launch import Local, Ray
    from task_compiler.resolve import DataPaths
    from task_compiler.sources import tcdm_data

    root = tcdm_data.find().path
    data = DataPaths(tcdm_root=str(root))
    tasks = [str(t.id) for t in catalog.suite("tcdm50") if t.tcdm_file and (root / "trajectories" / t.tcdm_file).is_file() and t.id != "hammer-strike"][: args.tasks]
    robots = args.robots.split(",")
    print(f"{len(tasks)} tasks x {len(robots)} robots, {args.jobs} workers each, cold caches: {', '.join(tasks)}", flush=True)
    res = {}
    import ray

    t0 = time.perf_counter()
    os.environ.setdefault("RAY_worker_niceness", "0")  # as launch.Ray does for a local Ray
    ray.init(num_cpus=args.jobs, log_to_driver=False, include_dashboard=False)
    start = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        # the local pool is one Local launcher for every robot, as Ray's workers live through all
        order = [("local pool", Local(args.jobs)), ("ray (local)", Ray(num_cpus=1, local_cpus=args.jobs))]
        for name, launcher in order[::-1] if args.ray_first else order:
            wall, rows = run(launcher, tasks, robots, Path(tmp) / name.split()[0], args.jobs, data)
            res[name] = (wall, rows)
            if isinstance(launcher, Local):
                launcher.close()
            fails = [f"{r.task}/{r.robot}" for r in rows if r.status == "FAIL"]
            print(f"{name:12s} {wall:8.1f} s wall, {len(rows)} compiles, {sum(r.seconds for r in rows):8.1f} s of compiling; FAIL: {', '.join(fails) or 'none'}", flush=True)
    (lw, lrows), (rw, rrows) = res["local pool"], res["ray (local)"]
    print(f"Ray's overhead over the local pool: {100 * (rw / lw - 1):+.1f} % (goal <= 10 %); starting the local Ray took {start:.1f} s more ({100 * ((rw + start) / lw - 1):+.1f} % with it)")
    # on paper: the whole TCDM-50 x 3 robots from these per-compile times
    per = sorted((r.seconds for r in lrows), reverse=True)
    mean, longest = sum(per) / len(per), per[0]
    over = max(0.0, (rw - lw) / len(rrows) * args.jobs)  # Ray's measured overhead per compile, per worker
    n_all = 49 * 3
    print(f"per compile (local): mean {mean:.1f} s, longest {longest:.1f} s; Ray adds {over:.2f} s per compile")
    out = Results("scale", "Compiling", f"Scale-out: {len(tasks)} TCDM task files x {len(robots)} robots, {args.jobs} workers, cold caches")
    out.add("local process pool", lw, "s", f"{len(lrows)} compiles")
    out.add("Ray, local", rw, "s", f"{100 * (rw / lw - 1):+.1f} % over the pool; starting Ray {start:.1f} s more")
    out.add("per compile (local pool): mean / longest", f"{mean:.1f} / {longest:.1f}", "s")
    print(f"{'nodes x cores':>14s} {'TCDM-50 x 3 robots (147 compiles)':>36s}")
    for nodes, cores in ((1, 2), (1, 32), (10, 32), (100, 32)):
        workers = nodes * cores
        span = max(longest, n_all * (mean + over) / workers)
        print(f"{nodes:>6d} x {cores:<6d} {span / 60:30.1f} min" + ("  (the longest compile bounds it)" if span == longest else ""))
    out.write(tasks=tasks, robots=robots, fails={k: [f"{r.task}/{r.robot}" for r in v[1] if r.status == "FAIL"] for k, v in res.items()})


if __name__ == "__main__":
    main()
