"""TaskEnv throughput vs the raw physics ceiling on the same compiled scene, single-threaded.

    python bench/bench_env.py [BUNDLE] [--steps 3000]

Raw: mj_step x substeps with a fixed ctrl (no observation, reward or bookkeeping).
Env: TaskEnv.step with the hold-the-pre-grasp action, resetting at episode ends.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from task_compiler.runtime.env import TaskEnv  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("bundle", nargs="?", help="a bundle folder (default: compile the embedded sphere-pass)")
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    if args.bundle is None:
        from task_compiler.paths import cache_dir
        from task_compiler.pipeline import Cache, compile_task

        args.bundle = compile_task(REPO / "raw_data" / "tasks" / "sphere-pass.toml", None, REPO / "compiled_tasks", Cache(cache_dir())).bundle
    env = TaskEnv(args.bundle)
    model, substeps = env.model, env.substeps
    raw_rates, env_rates = [], []
    for _ in range(args.repeat):
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, model.key("pregrasp").id)
        t0 = time.perf_counter()
        for _ in range(args.steps):
            mujoco.mj_step(model, data, nstep=substeps)
        raw_rates.append(args.steps / (time.perf_counter() - t0))

        env.reset(seed=0)
        a = env.zero_action()
        t0 = time.perf_counter()
        for _ in range(args.steps):
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        env_rates.append(args.steps / (time.perf_counter() - t0))
    raw, envr = float(np.median(raw_rates)), float(np.median(env_rates))
    print(f"bundle {env.bundle.task_id}/{env.bundle.robot}, {substeps} substeps of {model.opt.timestep} s, nq {model.nq}")
    print(f"  raw mj_step x {substeps}: {raw:8.0f} control steps/s")
    print(f"  TaskEnv.step:        {envr:8.0f} env steps/s   ({100 * envr / raw:.1f} % of raw; resets included)")


if __name__ == "__main__":
    main()
