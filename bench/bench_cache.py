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

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from task_compiler.pipeline import Cache, compile_task  # noqa: E402
from task_compiler.taskspec import find_task  # noqa: E402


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


if __name__ == "__main__":
    main()
