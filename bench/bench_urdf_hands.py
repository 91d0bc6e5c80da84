"""The URDF hands end to end: compile, gate, plan, check_env, a PPO smoke run, a picture.

    HANDS_ROOT=DIR MUJOCO_GL=egl \\
        python bench/bench_urdf_hands.py [--hands leap,allegro,inspire] [--ppo-steps 4096] [--img docs/img]

Tasks: banana_pass1 and dmanus_crackerbox (TCDM files: an Adroit and a D'Manus label) and
crackerbox-lift (embedded, an Adroit label). Per task x hand it prints whether the gate passed
(else its first failure), whether the planned approach verified, check_env, the PPO smoke run's
env steps/s, and writes the pre-grasp picture ``<img>/<task>-<hand>-pregrasp.png``.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
import warnings
from pathlib import Path

from _common import REPO, Results, tcdm_tree

TASKS = ("banana_pass1", "dmanus_crackerbox", "crackerbox-lift")


def task_file(name: str, tcdm: Path) -> Path:
    return REPO / "raw_data" / "tasks" / f"{name}.toml" if "-" in name else tcdm / "trajectories" / f"{name}.npz"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--hands", default="leap,allegro,inspire")
    ap.add_argument("--tasks", default=",".join(TASKS))
    ap.add_argument("--ppo-steps", type=int, default=4096)
    ap.add_argument("--img", default=str(REPO / "docs" / "img"))
    args = ap.parse_args()
    os.environ.setdefault("TASK_COMPILER_PROGRESS", "0")
    from gymnasium.utils.env_checker import check_env

    from task_compiler.bundle.reader import read_bundle
    from task_compiler.errors import TaskCompilerError
    from task_compiler.paths import cache_dir
    from task_compiler.pipeline import Cache, compile_task
    from task_compiler.plan.run import plan_bundle
    from task_compiler.runtime.env import TaskEnv
    from task_compiler.runtime.render import render_pregrasp
    from task_compiler.train.ppo import PPOConfig, TrainConfig, train

    tcdm = tcdm_tree()
    out = Results("urdf-hands", "Retargeting and planning", f"URDF hands end to end ({args.hands}): compile, gate, planned approach, check_env, a {args.ppo_steps}-step PPO run")
    cache = Cache(cache_dir())
    print(f"{'task':20s} {'hand':8s} {'gate':50s} {'approach':9s} {'check_env':9s} {'PPO steps/s':>11s} {'s':>6s}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        for task in args.tasks.split(","):
            for hand in args.hands.split(","):
                t0 = time.perf_counter()
                gate, approach, checked, rate = "", "-", "-", float("nan")
                try:
                    res = compile_task(task_file(task, tcdm), hand, Path(tmp) / "out", cache, allow_warnings=True, tcdm_root=tcdm)
                    b = read_bundle(res.bundle)
                    gate = "passes" + (f" ({len(res.warnings)} warnings)" if res.warnings else "")  # a failed gate raises
                    render_pregrasp(b, Path(args.img) / f"{task.replace('_', '-')}-{hand}-pregrasp.png")
                    plan = plan_bundle(res.bundle)
                    approach = "verified" if plan.verification.ok else f"fails ({plan.verification.phase_failed})"
                    if plan.bundle is not None:
                        with warnings.catch_warnings():
                            warnings.simplefilter("error")
                            check_env(TaskEnv(plan.bundle, pregrasp="motion_planned"), skip_render_check=True)
                        checked = "passes"
                        t1 = time.perf_counter()
                        ppo = PPOConfig(steps_per_iteration=2048)
                        run = str(Path(tmp) / f"run-{task}-{hand}")
                        train(TrainConfig(bundle=str(plan.bundle), steps=args.ppo_steps, seed=0, out=run, n_envs=2, eval_every=10**9, checkpoint_every=10**9, progress=False, ppo=ppo))
                        rate = args.ppo_steps / (time.perf_counter() - t1)
                except TaskCompilerError as e:
                    gate = gate or f"fails: {e}"
                print(f"{task:20s} {hand:8s} {gate[:50]:50s} {approach:9s} {checked:9s} {rate:11.0f} {time.perf_counter() - t0:6.0f}", flush=True)
                out.add(f"{task} onto {hand}: gate / approach / check_env", f"{gate.split(':')[0]} / {approach} / {checked}", "", gate if len(gate) > 50 else "")
                if len(gate) > 50:
                    print(f"    {gate}", flush=True)
    out.write()


if __name__ == "__main__":
    main()
