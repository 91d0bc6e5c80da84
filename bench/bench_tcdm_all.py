"""Compile every TCDM task file onto each robot and print a summary (long: not in CI).

    python bench/bench_tcdm_all.py [--tcdm-root ../shared/data/tcdm] [--robots adroit,dhand,dmanus] [--jobs 2]

Each task compiles into a temporary output folder with one shared pipeline cache (objects and
sources are shared across robots). Prints task, robot, status, seconds and the first gate failure.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))


def _one(args):
    f, robot, out, cache = args
    os.environ["TASK_COMPILER_PROGRESS"] = "0"
    from task_compiler.errors import TaskCompilerError
    from task_compiler.pipeline import Cache, compile_task

    t0 = time.perf_counter()
    try:
        res = compile_task(Path(f), robot, Path(out), Cache(Path(cache)))
        return (Path(f).stem, robot, "ok", time.perf_counter() - t0, ", ".join(res.warnings))
    except TaskCompilerError as e:
        return (Path(f).stem, robot, "FAIL", time.perf_counter() - t0, e.what[:90])
    except Exception as e:  # report, keep going
        return (Path(f).stem, robot, "ERROR", time.perf_counter() - t0, f"{type(e).__name__}: {e}"[:90])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--tcdm-root", default=str(REPO.parent / "shared" / "data" / "tcdm"))
    ap.add_argument("--robots", default="adroit,dhand,dmanus")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--only", default="", help="comma-separated task file stems")
    args = ap.parse_args()
    files = sorted((Path(args.tcdm_root) / "trajectories").glob("*.npz"))
    files = [f for f in files if f.stem != "dmanus_sim2real" and (not args.only or f.stem in args.only.split(","))]
    robots = args.robots.split(",")
    with tempfile.TemporaryDirectory() as tmp:
        jobs = [(str(f), r, f"{tmp}/out", f"{tmp}/cache") for r in robots for f in files]
        t0 = time.perf_counter()
        with ProcessPoolExecutor(args.jobs) as pool:
            rows = list(pool.map(_one, jobs))
        wall = time.perf_counter() - t0
    print(f"{'task':26s} {'robot':7s} {'status':6s} {'s':>6s}  note")
    for r in rows:
        print(f"{r[0]:26s} {r[1]:7s} {r[2]:6s} {r[3]:6.1f}  {r[4]}")
    for robot in robots:
        ok = sum(1 for r in rows if r[1] == robot and r[2] == "ok")
        print(f"{robot}: {ok}/{sum(1 for r in rows if r[1] == robot)} compiled and passed the gate")
    print(f"{len(rows)} compiles, {wall:.0f} s wall with {args.jobs} processes")


if __name__ == "__main__":
    main()
