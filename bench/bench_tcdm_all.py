"""Compile every TCDM task file onto each robot and print a summary (long: not in CI).

    python bench/bench_tcdm_all.py [--tcdm-root DIR] [--robots adroit,dhand,dmanus] [--jobs 2]

Each task compiles into a temporary output folder with one shared pipeline cache (objects and
sources are shared across robots). Prints task, robot, status, seconds and the first gate failure.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from _common import Results

from task_compiler.sources import tcdm_data


def _one(args):
    f, robot, out, cache = args
    os.environ["TASK_COMPILER_PROGRESS"] = "0"
    from task_compiler.bundle.reader import read_bundle
    from task_compiler.errors import TaskCompilerError
    from task_compiler.pipeline import Cache, compile_task
    from task_compiler.sources.tcdm import trajectory_error

    t0 = time.perf_counter()
    try:
        res = compile_task(Path(f), robot, Path(out), Cache(Path(cache)))
        dt = time.perf_counter() - t0
        dpos, dq = trajectory_error(read_bundle(res.bundle), f)
        return (Path(f).stem, robot, "ok", dt, f"traj {dpos:.1e} m, quat {dq:.0e}" + (f"; {', '.join(res.warnings)}" if res.warnings else ""), dpos, dq)
    except TaskCompilerError as e:
        return (Path(f).stem, robot, "FAIL", time.perf_counter() - t0, e.what[:90], None, None)
    except Exception as e:  # report, keep going
        return (Path(f).stem, robot, "ERROR", time.perf_counter() - t0, f"{type(e).__name__}: {e}"[:90], None, None)


def _roundtrip(f):
    import numpy as np

    from task_compiler.retarget.run import pregrasp_roundtrip
    from task_compiler.sources.tcdm import load_tcdm_task

    if load_tcdm_task(f).robot != "adroit":
        return None
    return float(np.median(pregrasp_roundtrip(f)))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--tcdm-root", help="a TCDM tree (default: TCDM_ROOT, else the shipped copy)")
    ap.add_argument("--robots", default="adroit,dhand,dmanus")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--only", default="", help="comma-separated task file stems")
    args = ap.parse_args()
    files = sorted((tcdm_data.find(args.tcdm_root).path / "trajectories").glob("*.npz"))
    files = [f for f in files if f.stem != "dmanus_sim2real" and (not args.only or f.stem in args.only.split(","))]
    robots = args.robots.split(",")
    with tempfile.TemporaryDirectory() as tmp:
        jobs = [(str(f), r, f"{tmp}/out", f"{tmp}/cache") for r in robots for f in files]
        t0 = time.perf_counter()
        with ProcessPoolExecutor(args.jobs) as pool:
            rows = list(pool.map(_one, jobs))
            wall = time.perf_counter() - t0
            trips = [r for r in pool.map(_roundtrip, [str(f) for f in files]) if r is not None]
    res = Results("tcdm-all" if not args.only else "tcdm-some", "Compiling", f"{len(files)} TCDM task files onto {', '.join(robots)} (compiler profile), one shared cache, cold")
    print(f"{'task':26s} {'robot':7s} {'status':6s} {'s':>6s}  note")
    for r in rows:
        print(f"{r[0]:26s} {r[1]:7s} {r[2]:6s} {r[3]:6.1f}  {r[4]}")
    for robot in robots:
        ok = sum(1 for r in rows if r[1] == robot and r[2] == "ok")
        print(f"{robot}: {ok}/{sum(1 for r in rows if r[1] == robot)} compiled and passed the gate")
        res.add(f"onto {robot}: through the gate", f"{ok}/{sum(1 for r in rows if r[1] == robot)}", "", "; ".join(f"{r[0]}: {r[4]}" for r in rows if r[1] == robot and r[2] != "ok"))
    print(f"{len(rows)} compiles, {wall:.0f} s wall with {args.jobs} processes (cold cache)")
    res.add("wall time", wall, "s", f"{len(rows)} compiles, {args.jobs} processes")
    ok = [r for r in rows if r[2] == "ok"]
    if ok:
        print(f"trajectory vs the TCDM file over {len(ok)} bundles: max position error {max(r[5] for r in ok):.1e} m, max |1 - |q.q'|| {max(r[6] for r in ok):.1e}")
        res.add("trajectory against the TCDM file: max position error", max(r[5] for r in ok), "m", f"max |1 - |q.q'|| {max(r[6] for r in ok):.1e}, over {len(ok)} bundles")
    if trips:
        import numpy as np

        print(f"Adroit pre-grasp FK + IK round trip over {len(trips)} Adroit task files: median of medians {np.median(trips) * 1000:.3f} mm, worst median {max(trips) * 1000:.3f} mm")
        res.add("Adroit pre-grasp FK + IK round trip: median of medians", float(np.median(trips) * 1000), "mm", f"worst median {max(trips) * 1000:.3f} mm over {len(trips)} files")
    res.write(rows=[dict(zip(("task", "robot", "status", "seconds", "note"), r[:5])) for r in rows])


if __name__ == "__main__":
    main()
