"""Trained policies and learning, side by side with the original TCDM env, in one run.

    python bench/bench_tcdm_learning.py eval [--tasks duck-lift,...]
    nohup python bench/bench_tcdm_learning.py train [--task hammer-use1] [--steps 300000] > out.txt &

``eval``: each kept checkpoint of ``bench_learn`` (``bench/results/learn/<task>``) runs one
deterministic episode from TCDM's motion_planned start in TaskEnv (the bundle compiled here that it
was trained on) and in TCDM's own env (dm_control, its ``state`` observation): TCDM's success, the
error, the return and the length side by side, and the largest difference between the two
episodes' observations. A policy trained here scores the same in the original env exactly when the
task compiled here is the original's, to the precision that the closed loop keeps.

``train``: the default trainer's PPO (PGDM's settings, the warm-started mean, seed 0, 32 envs) from
scratch for ``--steps`` on 32 copies of TCDM's env in subprocesses (TCDM's own set-up; its warm
start from its own ``zero_ac``), then on the batched env of the bundle compiled here. Every
``--every`` steps, as each run goes and side by side at the end: the training policy's mean
episode return and success over its last 100 episodes, and the minutes each run took. The two runs
start from the same weights and draw the same noise, so they agree until the last-digit
differences of the observations (float32) compound.

Both need TCDM's code and dm_control (``pip install -e '.[parity]'``; TCDM_ROOT or
TASK_COMPILER_REFERENCE). Tasks: the TCDM task files of ``bench_learn``'s six (door-open is compiled
from the DAPG demos in the compiler profile, so it has no original env to run in).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import tcdm_reference
from _common import REPO, Results, tcdm_bundle

TASKS = ("banana-pass1", "duck-lift", "toothpaste-lift", "dmanus-crackerbox", "hammer-use1")
KEPT = REPO / "bench" / "results" / "learn"
INFO_KEYS = ("obj_err", "obj_success")


class OriginalEnv(gym.Env):
    """TCDM's env as TCDM's trainer sees it (its GymWrapper and state extractor), in gymnasium's
    API: the ``state`` observation, the task's ``step_info`` as info, and every episode end a
    termination (TCDM's SB3 1.1 had no truncation: the discount is 0 at the reference's end, as in
    the TCDM profile here)."""

    def __init__(self, stem: str, pregrasp: str = "motion_planned"):
        self.env = tcdm_reference.load(stem, pregrasp)
        n = self.env.observation_spec()["state"].shape
        a = self.env.action_spec()
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, n, np.float32)
        lo, hi = (np.broadcast_to(v, a.shape).astype(np.float32) for v in (a.minimum, a.maximum))
        self.action_space = gym.spaces.Box(lo, hi, dtype=np.float32)
        self.zero_ac = None

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        ts = self.env.reset()
        self.zero_ac = np.asarray(ts.observation["zero_ac"], dtype=np.float32)
        return np.asarray(ts.observation["state"], dtype=np.float32), {}

    def step(self, action):
        ts = self.env.step(np.asarray(action, dtype=np.float32))
        info = {k: float(v) for k, v in self.env.task.step_info.items()}
        return np.asarray(ts.observation["state"], dtype=np.float32), float(ts.reward), bool(ts.last()), False, info


def _stem(task: str) -> str:
    return task.replace("-", "_")


def _episode(env, model) -> tuple[dict, np.ndarray]:
    """One deterministic episode: its last info, return, length, and the observations it saw."""
    obs, _ = env.reset(seed=0)
    seen, ret, done, info, n = [obs], 0.0, False, {}, 0
    while not done:
        action, _ = model.predict(obs, deterministic=True)
        obs, r, term, trunc, info = env.step(action)
        seen.append(obs)
        ret, n, done = ret + r, n + 1, term or trunc
    return {"success": info["obj_success"], "err": info["obj_err"], "return": ret, "length": n}, np.asarray(seen)


def eval_kept(tasks: list[str], work: Path) -> None:
    from task_compiler.runtime.env import TaskEnv
    from task_compiler.train import policy_file
    from task_compiler.train.ppo import checkpoint_steps

    print("kept checkpoint, one deterministic episode from TCDM's motion_planned start: TaskEnv (compiled here) | TCDM's env")
    res = Results(
        "tcdm-learning-eval", "The TCDM profile against TCDM's own env", "The kept policies in TaskEnv and in TCDM's env: one deterministic episode each from TCDM's motion_planned start (here / TCDM)"
    )
    rows = {}
    for task in tasks:
        zips = sorted((KEPT / task / "checkpoints").glob("ppo_*_steps.zip"), key=checkpoint_steps)
        if not zips:
            print(f"  {task}: no kept checkpoint in {KEPT / task}")
            continue
        env = TaskEnv(tcdm_bundle(task, work), pregrasp="motion_planned")
        model = policy_file.load(zips[-1], env)
        ours, o_obs = _episode(env, model)
        theirs, t_obs = _episode(OriginalEnv(_stem(task)), model)
        n = min(len(o_obs), len(t_obs))
        d = np.abs(o_obs[:n] - t_obs[:n]).max(axis=1)
        first = int(np.argmax(d > 1e-3)) if (d > 1e-3).any() else None
        print(
            f"  {task} at {checkpoint_steps(zips[-1]) / 1e6:.1f}M: "
            f"success {100 * ours['success']:.1f} % | {100 * theirs['success']:.1f} %, "
            f"error {1000 * ours['err']:.2f} | {1000 * theirs['err']:.2f} mm, "
            f"return {ours['return']:.2f} | {theirs['return']:.2f}, length {ours['length']} | {theirs['length']}; "
            f"observations differ by at most {d[:2].max():.1e} over the first 2 steps, {d.max():.1e} over all "
            f"({'first above 1e-3 at step ' + str(first) if first is not None else 'never above 1e-3'})",
            flush=True,
        )
        at = f"{checkpoint_steps(zips[-1]) / 1e6:.1f}M"
        same = "the same" if all(f"{ours[k]:.4g}" == f"{theirs[k]:.4g}" for k in ours) else "different"
        res.add(
            f"{task} at {at}: success",
            f"{100 * ours['success']:.1f} / {100 * theirs['success']:.1f}",
            "%",
            f"error {1000 * ours['err']:.2f} / {1000 * theirs['err']:.2f} mm; {same} episode figures; observations within {d.max():.1e}",
        )
        rows[task] = {"checkpoint": str(zips[-1].relative_to(REPO)), "here": ours, "tcdm": theirs, "obs_max_diff": float(d.max())}
    if rows:
        res.write(rows=rows)


class _Curve:
    """The training policy's mean return and success over its last 100 episodes, per rollout."""

    def __init__(self, label: str, every: int):
        from stable_baselines3.common.callbacks import BaseCallback

        self.rows: list[tuple[int, float, float, float]] = []
        outer, t0 = self, time.perf_counter()

        class _CB(BaseCallback):
            def _on_rollout_end(self) -> None:
                eps, n = self.model.ep_info_buffer, self.model.num_timesteps
                if eps:
                    outer.rows.append((n, time.perf_counter() - t0, float(np.mean([e["r"] for e in eps])), float(np.mean([e["obj_success"] for e in eps]))))
                    if n // every > (n - self.model.n_steps * self.model.n_envs) // every:  # as it goes: a stopped run keeps what it printed
                        print(f"    {label} {n:>8}: return {outer.rows[-1][2]:7.2f}, training success {100 * outer.rows[-1][3]:5.1f} %, {outer.rows[-1][1] / 60:5.1f} min", flush=True)

            def _on_step(self) -> bool:
                return True

        self.callback = _CB()


def _learn(env, model, warm: np.ndarray, steps: int, every: int, label: str) -> list[tuple[int, float, float, float]]:
    from task_compiler.train.ppo import apply_warm_start

    apply_warm_start(model, warm)
    curve = _Curve(label, every)
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps, callback=curve.callback)
    env.close()
    print(f"  {label}: {steps} steps in {(time.perf_counter() - t0) / 60:.1f} min ({steps / (time.perf_counter() - t0):.0f} env steps/s)", flush=True)
    return curve.rows


def train_side_by_side(task: str, steps: int, every: int, work: Path) -> None:
    from stable_baselines3.common.vec_env import SubprocVecEnv, VecMonitor

    from task_compiler.runtime.env import TaskEnv
    from task_compiler.train.ppo import PPOConfig, TrainConfig, _torch_threads, build_model, make_vec_env, warm_start_action

    bundle = str(tcdm_bundle(task, work))
    n = 32
    cfg = TrainConfig(bundle=bundle, steps=steps, out=str(work), n_envs=n, vec_env="batched", pregrasp="motion_planned", ppo=PPOConfig())
    _torch_threads()
    ours_warm = warm_start_action(TaskEnv(bundle, pregrasp="motion_planned"))
    probe = OriginalEnv(_stem(task))
    probe.reset()
    theirs_warm = probe.zero_ac.copy()  # TCDM's get_warm_start: zero_ac, +0.2 on index 1 and 6.., clipped
    theirs_warm[1] += 0.2
    theirs_warm[6:] += 0.2
    theirs_warm = np.clip(theirs_warm, -1, 1)
    print(f"{task}: {steps} steps each, {n} envs, seed 0; warm starts differ by {np.abs(ours_warm - theirs_warm).max():.1e}", flush=True)
    stem = _stem(task)  # the original env first: the slower of the two
    env = VecMonitor(SubprocVecEnv([lambda: OriginalEnv(stem) for _ in range(n)], start_method="spawn"), info_keywords=INFO_KEYS)
    theirs = _learn(env, build_model(cfg, env, None), theirs_warm, steps, every, "TCDM's env, 32 subprocesses")
    env = make_vec_env(bundle, n, 0, "pgdm", "motion_planned", "batched")
    ours = _learn(env, build_model(cfg, env, None), ours_warm, steps, every, "compiled here, batched env")
    print("steps | return: here, TCDM | training success: here, TCDM | minutes: here, TCDM")
    res = Results(
        f"tcdm-learning-train-{task}",
        "The TCDM profile against TCDM's own env",
        f"PPO from scratch on TCDM's env and on TaskEnv, {task}, {steps} steps, {n} envs, seed 0: mean training return (here / TCDM)",
    )
    for mark in range(every, steps + 1, every):
        a = next((r for r in ours if r[0] >= mark), ours[-1])
        b = next((r for r in theirs if r[0] >= mark), theirs[-1])
        print(f"  {a[0]:>8} | {a[2]:7.2f} {b[2]:7.2f} | {100 * a[3]:5.1f} % {100 * b[3]:5.1f} % | {a[1] / 60:5.1f} {b[1] / 60:5.1f}", flush=True)
        res.add(f"return at {a[0]} / {b[0]} steps", f"{a[2]:.2f} / {b[2]:.2f}", "", f"training success {100 * a[3]:.1f} / {100 * b[3]:.1f} %")
    res.write(here=ours, tcdm=theirs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("part", choices=("eval", "train"))
    ap.add_argument("--tasks", default=",".join(TASKS), help="eval: comma-separated")
    ap.add_argument("--task", default="hammer-use1", help="train")
    ap.add_argument("--steps", type=int, default=300_000)
    ap.add_argument("--every", type=int, default=30_000)
    ap.add_argument("--work", type=Path, default=None, help="where the bundles are compiled (default: a temporary folder)")
    args = ap.parse_args()
    why = tcdm_reference.why_unavailable()
    if why:
        sys.exit(f"bench_tcdm_learning: {why}")
    with tempfile.TemporaryDirectory() as tmp:
        work = args.work or Path(tmp)
        if args.part == "eval":
            eval_kept([t for t in args.tasks.split(",") if t], work)
        else:
            train_side_by_side(args.task, args.steps, args.every, work)


if __name__ == "__main__":
    main()
