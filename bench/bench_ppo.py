"""A 200k-step PPO run (the paper's hyper-parameters) on an embedded task, with its learning curve.

    python bench/bench_ppo.py [--task sphere-pass] [--steps 200000] [--n-envs 2]

Compiles the task if needed, trains, evaluates the final policy (deterministic) against the
hold-the-pre-grasp policy, prints the figures and writes docs/img/ppo-<task>-<steps>.png.
"""

from __future__ import annotations

import argparse
import os
import time

from _common import REPO, Results

from task_compiler.paths import cache_dir
from task_compiler.pipeline import Cache, compile_task
from task_compiler.taskspec import find_task
from task_compiler.train.evaluate import evaluate
from task_compiler.train.plot import plot_learning_curves
from task_compiler.train.ppo import TrainConfig, train


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--task", default="sphere-pass")
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--n-envs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    os.environ.setdefault("TASK_COMPILER_PROGRESS", "0")
    res = compile_task(find_task(args.task, REPO / "raw_data"), None, REPO / "compiled_tasks", Cache(cache_dir()))
    out = REPO / "bench" / "out" / f"ppo-{args.task}-{args.steps}"
    t0 = time.perf_counter()
    policy = train(TrainConfig(bundle=str(res.bundle), steps=args.steps, seed=args.seed, out=str(out), n_envs=args.n_envs, eval_every=20_480, checkpoint_every=51_200, progress=False))
    wall = time.perf_counter() - t0
    trained = evaluate(res.bundle, policy, episodes=10)
    hold = evaluate(res.bundle, None, episodes=10)
    png = plot_learning_curves(out, REPO / "docs" / "img" / f"ppo-{args.task}-{args.steps // 1000}k.png", title=f"PPO on {args.task} (adroit), seed {args.seed}")
    print(f"task {args.task}, {args.steps} env steps, {args.n_envs} envs, {wall:.0f} s wall ({args.steps / wall:.0f} env steps/s incl. updates)")
    print(f"  trained policy : {trained.line()}")
    print(f"  hold pre-grasp : {hold.line()}")
    print(f"  curves         : {png}")
    out = Results(f"ppo-{args.task}", "Learning", f"PPO (PGDM's settings) on the embedded {args.task}, {args.steps} steps, {args.n_envs} envs, seed {args.seed}")
    out.add("throughput, updates included", args.steps / wall, "env steps/s", f"{wall:.0f} s wall")
    out.add("trained policy, deterministic, 10 episodes", trained.line())
    out.add("holding the pre-grasp, 10 episodes", hold.line())
    out.write(curves=str(png.relative_to(REPO)) if png.is_relative_to(REPO) else str(png))


if __name__ == "__main__":
    main()
