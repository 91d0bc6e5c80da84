"""What one control step costs the physics under a policy: why a learning run slows as it learns.

    python bench/bench_policy_cost.py BUNDLE CHECKPOINT.zip [CHECKPOINT.zip ...] [--episodes 10] [--rounds 2]

Each checkpoint (a PPO zip written by ``task-compiler train`` or ``bench/bench_learn.py``) drives
``TaskEnv`` with its stochastic actions, as training does, from the start the trainer uses
(``motion_planned`` where the bundle has an approach). Printed per checkpoint: CPU seconds per
control step spent inside ``env.step`` (the thread's own CPU time, so another process on the cores
inflates it less than wall time would), the mean number of contacts and the solver's iterations in
the last substep. The checkpoints run in turn, ``--rounds`` times, so a load that changes during
the run shows up as a difference between rounds rather than between checkpoints.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from _common import Results


def cost(env, model, episodes: int) -> tuple[int, float, float, float]:
    """(control steps, CPU s per step, mean contacts, mean solver iterations) over ``episodes``."""
    cpu, steps, contacts, iters = 0.0, 0, 0, 0
    for ep in range(episodes):
        obs, _ = env.reset(seed=ep)
        done = False
        while not done:
            action, _ = model.predict(obs, deterministic=False)
            t0 = time.thread_time()
            obs, _, term, trunc, _ = env.step(action)
            cpu += time.thread_time() - t0
            steps += 1
            contacts += env.data.ncon
            iters += int(env.data.solver_niter[0])
            done = term or trunc
    return steps, cpu / steps, contacts / steps, iters / steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bundle")
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()

    from task_compiler.runtime.env import TaskEnv
    from task_compiler.train.evaluate import load_policy, start_mode

    env = TaskEnv(args.bundle, pregrasp=start_mode(args.bundle, args.checkpoints[0], "auto"))
    models = [(Path(c).name, load_policy(c, env)) for c in args.checkpoints]
    print(f"{args.bundle}: start {env.pregrasp_mode}, {args.episodes} episodes per checkpoint, stochastic actions")
    task = f"{env.bundle.task_id}-{env.bundle.robot}"
    res = Results(f"policy-cost-{task}", "Runtime and training throughput", f"CPU per control step under a policy's stochastic actions, {task}, {args.episodes} episodes per checkpoint")
    rows = []
    for r in range(args.rounds):
        for name, model in models:
            n, per, con, it = cost(env, model, args.episodes)
            print(f"round {r} {name}: {n} control steps, {1e3 * per:.2f} ms CPU per step, contacts {con:.1f}, solver iterations {it:.1f}", flush=True)
            rows.append({"round": r, "checkpoint": name, "steps": n, "cpu_ms_per_step": 1e3 * per, "contacts": con, "solver_iterations": it})
            res.add(f"round {r}, {name}: CPU per control step", 1e3 * per, "ms", f"{con:.1f} contacts, {it:.1f} solver iterations")
    res.write(bundle=str(args.bundle), rows=rows)


if __name__ == "__main__":
    main()
