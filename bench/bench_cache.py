"""Cold vs warm compile of an embedded task: the pipeline cache's speed-up, measured side by side.

    python bench/bench_cache.py [TASK] [--repeat 5]

Cold: empty cache and output folder (every stage runs, coacd included).
Warm: the same compile again (every stage a cache hit, the bundle found up to date).
Both are timed in-process (compile_task) and as whole CLI processes (python start-up included).
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import REPO, Results

from task_compiler.pipeline import Cache, compile_task
from task_compiler.taskspec import find_task


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("task", nargs="?", default="crackerbox-lift")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    task = find_task(args.task, REPO / "raw_data")
    cold, warm, cli_cold, cli_warm = [], [], [], []
    for _ in range(args.repeat):
        with tempfile.TemporaryDirectory() as tmp:
            cache, out = Cache(Path(tmp) / "cache"), Path(tmp) / "out"
            r1 = compile_task(task, None, out, cache)
            r2 = compile_task(task, None, out, cache)
            assert r1.status == "written" and not any(r1.hits.values())
            assert r2.status == "up to date" and all(r2.hits.values())
            cold.append(r1.seconds)
            warm.append(r2.seconds)
        with tempfile.TemporaryDirectory() as tmp:
            env = {**os.environ, "TASK_COMPILER_CACHE": f"{tmp}/cache", "TASK_COMPILER_OUTPUT": f"{tmp}/out", "TASK_COMPILER_PROGRESS": "0"}
            cmd = [sys.executable, "-m", "task_compiler.cli", "compile", str(task)]
            for sink in (cli_cold, cli_warm):
                t0 = time.perf_counter()
                subprocess.run(cmd, env=env, check=True, capture_output=True, cwd=REPO)
                sink.append(time.perf_counter() - t0)
    med = statistics.median
    print(f"task {args.task}, {args.repeat} repeats, medians")
    print(f"  compile_task  cold {med(cold):.3f} s   warm {med(warm):.4f} s   speed-up {med(cold) / med(warm):.1f}x")
    print(f"  CLI process   cold {med(cli_cold):.3f} s   warm {med(cli_warm):.3f} s   speed-up {med(cli_cold) / med(cli_warm):.1f}x")
    shutil.rmtree(REPO / "bench" / "out", ignore_errors=True)
    res = Results("cache", "Compiling", f"The pipeline cache: cold and warm compiles of {args.task}")
    res.add("cold compile, in process (median)", med(cold), "s", f"{args.repeat} repeats, every stage run, coacd included")
    res.add("warm compile, in process (median)", med(warm), "s", "every stage a cache hit")
    res.add("speed-up, in process", med(cold) / med(warm), "x")
    res.add("cold compile, whole CLI process", med(cli_cold), "s", "Python start-up included")
    res.add("warm compile, whole CLI process", med(cli_warm), "s")
    res.add("speed-up, CLI process", med(cli_cold) / med(cli_warm), "x")
    res.write(task=args.task, repeat=args.repeat, cold_s=cold, warm_s=warm, cli_cold_s=cli_cold, cli_warm_s=cli_warm)


if __name__ == "__main__":
    main()
