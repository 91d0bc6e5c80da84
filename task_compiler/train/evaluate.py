"""Evaluate a trained policy on a bundle: TCDM's success and error over episodes, optional video."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from task_compiler.constants import PREGRASP_MODES
from task_compiler.errors import TaskCompilerError


@dataclass
class EvalResult:
    episodes: int
    success_mean: float
    success_std: float
    err_mean: float
    return_mean: float
    length_mean: float

    def line(self) -> str:
        return f"{self.episodes} episodes: obj_success {self.success_mean:.3f} +- {self.success_std:.3f}, obj_err {self.err_mean:.4f}, return {self.return_mean:.1f}, length {self.length_mean:.1f}"


def start_mode(bundle, policy: str | Path | None, pregrasp: str = "auto") -> str:
    """The episode start to evaluate from. ``auto``: the one the policy was trained from (its
    ``.json`` beside the zip: policy.json or a checkpoint's), else PGDM's default for the bundle
    (motion_planned where it has an approach)."""
    if pregrasp != "auto":
        return pregrasp
    if policy is not None:
        try:
            mode = json.loads(Path(policy).with_suffix(".json").read_text())["config"]["pregrasp"]
            if mode in PREGRASP_MODES:
                return mode
        except (OSError, ValueError, KeyError, TypeError):
            pass
    from task_compiler.bundle.reader import read_bundle
    from task_compiler.train.ppo import default_pregrasp

    return default_pregrasp(read_bundle(bundle))


def load_policy(policy: str | Path | None, env):
    """A PPO zip checked against the env's observations; None stays None (hold the pre-grasp)."""
    if policy is None:
        return None
    p = Path(policy)
    if not p.is_file():
        raise TaskCompilerError("policy file not found", where=p, fix="pass the policy.zip (or a checkpoint zip) written by task-compiler train")
    from task_compiler.train import policy_file

    _check_task(p, env)
    return policy_file.load(p, env)


def _check_task(policy: Path, env) -> None:
    """A policy evaluated on another task than it was trained on (its JSON says which) is said."""
    import sys

    try:
        trained = json.loads(policy.with_suffix(".json").read_text())["bundle"]
    except (OSError, ValueError, KeyError, TypeError):
        return
    here = env.bundle.manifest
    if trained.get("task_id") != here.get("task_id") or trained.get("robot") != here["robot"]["name"]:
        print(
            f"warning: {policy} was trained on {trained.get('task_id')} / {trained.get('robot')}, evaluated here on {here.get('task_id')} / {here['robot']['name']}",
            file=sys.stderr,
        )


def evaluate(
    bundle, policy: str | Path | None, episodes: int = 10, seed: int = 0, deterministic: bool = True, video: str | Path | None = None, pregrasp: str = "auto", box: tuple[float, float] | None = None
) -> EvalResult:
    """policy: a stable-baselines3 PPO zip, or None for the hold-the-pre-grasp policy (zero action).
    pregrasp: the episode start (``start_mode``; auto: the policy's own). box: for a task that
    draws its box at every reset (dmanus-sim2real), one box held instead: (half-width [m],
    sliding friction), ``TaskDraws.fixed``."""
    from task_compiler.runtime.env import TaskEnv
    from task_compiler.runtime.randomize import task_draws

    env = TaskEnv(bundle, pregrasp=start_mode(bundle, policy, pregrasp), render_mode="rgb_array" if video else None, task_randomization=box is None)
    if box is not None:
        draws = task_draws(env.model, env.bundle.manifest, env.bundle.path)
        if draws is None:
            raise TaskCompilerError("--box is for a task that draws its box at every reset (dmanus-sim2real)", where=env.bundle.path, fix="drop --box")
        draws.apply(env.model, draws.fixed(*box))
    model = load_policy(policy, env)
    succ, errs, rets, lens, frames = [], [], [], [], []
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        ret, done, info = 0.0, False, {}
        while not done:
            if model is None:
                action = env.zero_action()
            else:
                action, _ = model.predict(obs, deterministic=deterministic)
            obs, r, term, trunc, info = env.step(action)
            ret += r
            done = term or trunc
            if video and ep == 0:
                frames.append(env.render())
        succ.append(info["obj_success"])
        errs.append(info["obj_err"])
        rets.append(ret)
        lens.append(env.t)
    env.close()
    if video:
        from task_compiler.runtime.render import write_video

        write_video(frames, Path(video), fps=round(1.0 / env.bundle.manifest["control"]["control_dt"]))
    return EvalResult(episodes, float(np.mean(succ)), float(np.std(succ)), float(np.mean(errs)), float(np.mean(rets)), float(np.mean(lens)))
