"""PPO on a bundle, with PGDM's Table 3 hyper-parameters and TCDM's warm-started policy mean.

Needs the ``train`` extra (torch CPU 2.13.0, stable-baselines3, tensorboard).
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import platform
import sys
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from task_compiler.constants import PREGRASP_MODES
from task_compiler.errors import PolicyFileError, TaskCompilerError

CHECKPOINTS = "checkpoints"
FINAL = "policy.zip"
INFO = "policy.json"


@dataclass(frozen=True)
class PPOConfig:
    """PPO's settings; the defaults are PGDM's Table 3 (and TCDM's experiments/agent/ppo.yaml).
    ``normalize_obs`` and ``state_dependent_std`` are off in PGDM (train/policies.py)."""

    gamma: float = 0.95
    gae_lambda: float = 0.95
    learning_rate: float = 1e-5
    vf_coef: float = 0.5
    ent_coef: float = 0.001
    clip_range: float = 0.2
    steps_per_iteration: int = 4096  # across all envs
    batch_size: int = 256
    n_epochs: int = 5
    net_arch: tuple[int, ...] = (256, 128)
    log_std_init: float = -1.6
    warm_start: bool = True
    normalize_obs: bool = False  # running mean / variance inside the policy (policies.RunningObsNorm)
    state_dependent_std: bool = False  # the action layer outputs the log std too (policies.StateStdPolicy)
    normalize_reward: bool = False  # rewards scaled by the running std of the discounted return, its statistics in the policy (policies.ReturnScale)
    n_envs: int = 32  # envs the iteration's steps are spread over (TCDM's 32); a run's --n-envs overrides it
    target_kl: float = 0.0  # > 0: an update's epochs stop once the approximate KL passes 1.5x this (SB3); 0: off (PGDM)
    adaptive_kl: float = 0.0  # > 0: the learning rate adapts per update to hold its mean approximate KL near this (AdaptiveKLPPO); 0: fixed (PGDM)


#: Named settings. ``pgdm`` is the paper's, the reference every other preset is held against.
#: ``fast``: the jamesheald/TCDM fork's trainer (a state-dependent std, [400, 300] networks,
#: 20 envs x 204 steps, minibatch 255; docs/learning.md) with observations normalised inside the
#: policy and a learning rate from SB3's default 3e-4 that adapts to hold each update's KL near
#: 0.5 (at a fixed 3e-4, updates of KL 7 and 22 collapsed dmanus-crackerbox at 0.95M), the same
#: for every task (Table 3's rule).
PRESETS = {
    "pgdm": PPOConfig(),
    "fast": PPOConfig(
        learning_rate=3e-4,
        steps_per_iteration=4080,
        batch_size=255,
        net_arch=(400, 300),
        normalize_obs=True,
        state_dependent_std=True,
        n_envs=20,
        adaptive_kl=0.5,
    ),
}


def ppo_config(preset: str = "pgdm", overrides: dict[str, str] | None = None) -> PPOConfig:
    """A preset with ``KEY=VALUE`` overrides (each value parsed as its field's type), or a
    one-line error naming the unknown preset, key or value."""
    from dataclasses import fields, replace

    if preset not in PRESETS:
        raise TaskCompilerError(f"preset '{preset}' unknown", fix=f"known: {', '.join(PRESETS)}")
    base = PRESETS[preset]
    types = {f.name: type(getattr(base, f.name)) for f in fields(base)}
    changes: dict[str, Any] = {}
    for key, value in (overrides or {}).items():
        if key not in types:
            raise TaskCompilerError(f"PPO setting '{key}' unknown", fix=f"known: {', '.join(types)}")
        t = types[key]
        try:
            if t is bool:
                if value.lower() not in ("true", "false", "1", "0"):
                    raise ValueError(value)
                changes[key] = value.lower() in ("true", "1")
            elif t is tuple:
                changes[key] = tuple(int(x) for x in value.split(","))
            else:
                changes[key] = t(value)
        except ValueError:
            raise TaskCompilerError(f"PPO setting {key}={value!r} is not a {t.__name__}", fix=f"give {key} as a {t.__name__} (net_arch: 256,128)") from None
    return replace(base, **changes)


@dataclass
class TrainConfig:
    bundle: str
    steps: int
    seed: int = 0
    out: str = "runs/ppo"
    n_envs: int | None = None  # None: the PPO settings' (the preset's)
    baseline: str = "pgdm"
    pregrasp: str = "auto"  # motion_planned where the bundle has an approach (PGDM), else initialized
    vec_env: str = "batched"
    eval_every: int = 20_480
    eval_episodes: int = 5
    checkpoint_every: int = 20_480
    resume: bool = False
    overwrite: bool = False  # start anew in a folder that holds a run (its policy, checkpoints and logs go)
    # a new run starts from this policy's weights, observation statistics and optimiser state (a
    # policy.zip or checkpoint trained on a bundle with the same observation and action sizes:
    # fine-tuning, e.g. a policy trained on the unlimited wrist continued within an arm's limits)
    init_policy: str | None = None
    # a curriculum on the wrist's arm limits: (k0, span): the limits times k0 at step 0, shrinking
    # geometrically to the arm's own (1x) at step ``span`` and kept there (``wrist_scale``)
    wrist_curriculum: tuple[float, int] | None = None
    progress: bool = True
    ppo: PPOConfig = field(default_factory=PPOConfig)

    def __post_init__(self):
        if self.n_envs is None:
            self.n_envs = self.ppo.n_envs


def wrist_scale(curriculum: tuple[float, int] | None, steps: int) -> float:
    """The wrist-limit scale at ``steps`` under ``curriculum`` (k0, span): k0 ** (1 - steps / span)
    before ``span``, 1 from there on (and with no curriculum)."""
    if curriculum is None:
        return 1.0
    k0, span = curriculum
    return float(k0 ** max(0.0, 1.0 - steps / span)) if span > 0 else 1.0


def _require():
    try:
        import stable_baselines3  # noqa: F401
        import torch  # noqa: F401
    except ImportError:
        raise TaskCompilerError("training needs torch and stable-baselines3", fix="pip install -e '.[train]' (pins the CPU build torch==2.13.0)") from None


def warm_start_action(env) -> np.ndarray:
    """TCDM's warm start: the action holding the reset pose, +0.2 on the second wrist coordinate
    and on every finger joint (action index 1 and 6..), clipped to [-1, 1]."""
    env.reset(seed=0)
    a = env.zero_action().astype(np.float32)
    a[1] += 0.2
    a[6:] += 0.2
    return np.clip(a, -1.0, 1.0)


def _env_factory(bundle: str, rank: int, seed: int, n_envs: int, baseline: str, pregrasp: str):
    def make():
        from stable_baselines3.common.monitor import Monitor

        from task_compiler.runtime.env import TaskEnv

        env = TaskEnv(bundle, pregrasp=pregrasp, baseline=baseline, n_envs=n_envs)
        env = Monitor(env, info_keywords=("obj_err", "obj_success"))
        env.reset(seed=seed + rank)
        return env

    return make


VEC_ENVS = ("batched", "subproc")


def _draws_under_replayed_approach(bundle: str, pregrasp: str) -> bool:
    """The task draws its object at every reset and its episodes start from a replayed approach
    (whose end depends on the draw): the batched env cannot share that start (runtime/vector.py)."""
    from task_compiler.bundle.reader import read_bundle, resolve_bundle

    b = read_bundle(resolve_bundle(bundle))
    return (b.manifest.get("episode") or {}).get("randomization") is not None and pregrasp == "motion_planned" and "planned_qpos" not in b.arrays


def make_vec_env(bundle: str, n_envs: int, seed: int, baseline: str = "pgdm", pregrasp: str = "initialized", vec_env: str = "batched"):
    """The training envs: the batched env (all envs in this process, physics on all cores; the pgdm
    baseline) or, for the other baselines and randomisation, TaskEnvs in subprocesses."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    if vec_env not in VEC_ENVS:
        raise TaskCompilerError(f"vec env '{vec_env}' unknown", fix=f"known: {', '.join(VEC_ENVS)}")
    if vec_env == "batched" and baseline == "pgdm" and _draws_under_replayed_approach(bundle, pregrasp):
        print(f"note: {bundle}: the task draws its object anew at every reset and starts from a replayed approach: its envs run as TaskEnvs in subprocesses", file=sys.stderr)
        vec_env = "subproc"
    if vec_env == "batched" and baseline == "pgdm":
        from task_compiler.runtime.vector import BatchedTaskEnv
        from task_compiler.train.vecenv import BatchedVecEnv

        venv = BatchedVecEnv(BatchedTaskEnv(bundle, n_envs, pregrasp=pregrasp))
        venv.seed(seed)
        return VecMonitor(venv, info_keywords=("obj_err", "obj_success"))
    fns = [_env_factory(bundle, i, seed, n_envs, baseline, pregrasp) for i in range(n_envs)]
    return SubprocVecEnv(fns, start_method="spawn") if n_envs > 1 else DummyVecEnv(fns)


def _torch_threads() -> None:
    """One torch thread: the physics threads have the cores while rollouts are collected; each PPO
    update takes every core for its span alone (``update_threads``)."""
    import torch

    torch.set_num_threads(1)


#: the process whose torch OpenMP pool grew past one thread (``update_threads``); a process forked
#: from it inherits the number and keeps to one thread
_POOL_GROWN_IN: int | None = None


@contextlib.contextmanager
def update_threads(n: int | None = None):
    """Torch on ``n`` threads (None: every core) inside the block, one again after it.

    GNU OpenMP is not fork-safe: a process forked while torch's pool is set to more than one
    thread hangs on its first parallel kernel, and one forked after the pool grew that then grows
    it again dies (the local launcher's sweep workers, the planner's pool). So the pool grows only
    for the update (no fork happens within one), is set back to one thread after it, and a process
    forked from one whose pool grew stays on one thread (tests/test_train.py forks both). The
    update then takes the cores the physics threads leave idle: one update of `fast` 0.55 s at 1
    thread, 0.33 s at 2 (bench/bench_train.py --preset fast)."""
    global _POOL_GROWN_IN
    import torch

    want = max(1, n or os.cpu_count() or 1)
    if _POOL_GROWN_IN is not None and _POOL_GROWN_IN != os.getpid():
        want = 1  # forked from a process whose pool grew: its threads are not here
    if want > 1:
        _POOL_GROWN_IN = os.getpid()
    torch.set_num_threads(want)
    try:
        yield
    finally:
        torch.set_num_threads(1)


@functools.lru_cache(maxsize=1)
def threaded_ppo():
    """SB3's PPO whose update runs on every core (``update_threads``; ``update_threads`` on the
    model: how many, None for all), the rollouts on the physics threads."""
    from stable_baselines3 import PPO

    class ThreadedUpdatePPO(PPO):
        update_threads: int | None = None

        def train(self) -> None:
            with update_threads(self.update_threads):
                super().train()

    return ThreadedUpdatePPO


def default_pregrasp(bundle) -> str:
    """PGDM's set-up: motion_planned where the bundle has an approach (planned, or TCDM's s_0)."""
    arrays = bundle.arrays
    return "motion_planned" if "planned_qpos" in arrays or "approach_actions" in arrays else "initialized"


def versions() -> dict[str, str]:
    from task_compiler.tools import tool_versions

    v = tool_versions("task-compiler", "stable-baselines3", "torch", "gymnasium", "mujoco", "numpy")
    v["python"] = platform.python_version()
    return v


def _callbacks(cfg: TrainConfig, out: Path, bundle_info: dict[str, Any]):
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList, EvalCallback
    from tqdm import tqdm

    class InfoCallback(BaseCallback):
        """Episode means of obj_err / obj_success to TensorBoard (as TCDM's InfoCallback); the
        reward's terms over each rollout's steps (``env/step_obj_err``: the object's distance from
        the reference, ``env/step_rot_err``, ``env/lift_frac``: the steps paid the lift bonus,
        ``env/step_reward``); and the episodes ended by a MuJoCo warning (``env/physics_errors``,
        cumulative; total printed at the end)."""

        physics_errors = 0

        def _on_rollout_start(self) -> None:
            self._terms = {"step_obj_err": [], "step_rot_err": [], "lift_frac": [], "step_reward": []}

        def _on_rollout_end(self) -> None:
            buf = list(self.model.ep_info_buffer)
            for key in ("obj_err", "obj_success"):
                vals = [e[key] for e in buf if key in e]
                if vals:
                    self.model.logger.record(f"env/{key}", float(np.mean(vals)))
            for key, vals in getattr(self, "_terms", {}).items():
                if vals:
                    self.model.logger.record(f"env/{key}", float(np.mean(vals)))
            self.model.logger.record("env/physics_errors", InfoCallback.physics_errors)

        def _on_step(self) -> bool:
            # a loop over the step's infos, as SB3's own: 31 us per step of 32 envs, 0.1 % of the step's
            # ~25 ms (measured beside a learning run on the 2-core machine)
            infos = self.locals.get("infos", ())
            terms = getattr(self, "_terms", None)
            for info in infos:
                if "physics_error" in info:
                    InfoCallback.physics_errors += 1
                elif terms is not None and "step_obj_err" in info:
                    terms["step_obj_err"].append(info["step_obj_err"])
                    terms["step_rot_err"].append(info.get("step_rot_err", 0.0))
                    terms["lift_frac"].append(float(info.get("lifted", False)))
            if terms is not None and infos and "raw_reward" in infos[0]:  # the env's reward, under ReturnScale
                terms["step_reward"].append(float(np.mean([i["raw_reward"] for i in infos])))
            elif terms is not None and "rewards" in self.locals:
                terms["step_reward"].append(float(np.mean(self.locals["rewards"])))
            return True

        def _on_training_end(self) -> None:
            print(f"physics errors (episodes ended by a MuJoCo warning): {InfoCallback.physics_errors}", file=sys.stderr)

    class Progress(BaseCallback):
        def _on_training_start(self) -> None:
            from task_compiler.progress import _enabled

            show = cfg.progress and _enabled()
            self.bar = tqdm(total=cfg.steps, initial=self.model.num_timesteps, desc="PPO", unit="step", disable=not show, file=sys.stderr)

        def _on_step(self) -> bool:
            self.bar.n = self.model.num_timesteps
            if self.n_calls % 64 == 0:
                self.bar.refresh()
            return True

        def _on_training_end(self) -> None:
            self.bar.n = self.model.num_timesteps
            self.bar.close()

    class VersionedCheckpoint(BaseCallback):
        """A checkpoint once the first PPO update after every ``checkpoint_every`` steps is done
        (at the next rollout's start, so the checkpoint holds every rollout it counts), and at the
        end of training: the policy zip and its versions JSON each written to a temporary file and
        renamed into place, then ``latest.json`` (also atomically)."""

        def _on_training_start(self) -> None:
            self.last = self.model.num_timesteps

        def _on_rollout_start(self) -> None:
            if self.model.num_timesteps - self.last >= cfg.checkpoint_every:
                self.save()

        def _on_training_end(self) -> None:
            if self.model.num_timesteps != self.last:
                self.save()

        def _on_step(self) -> bool:
            return True

        def save(self) -> None:
            self.last = n = self.model.num_timesteps
            save_checkpoint(self.model, out / CHECKPOINTS, cfg, bundle_info, n)

    class WristCurriculum(BaseCallback):
        """At each rollout's start, the training envs' wrist limits at ``wrist_scale``'s (the
        evaluation env keeps the arm's own); logged as ``train/wrist_limit_scale``."""

        def _on_rollout_start(self) -> None:
            k = wrist_scale(cfg.wrist_curriculum, self.model.num_timesteps)
            self.model.get_env().env_method("scale_wrist_limits", k)
            self.model.logger.record("train/wrist_limit_scale", k)

        def _on_step(self) -> bool:
            return True

    per_env = lambda n: max(1, n // cfg.n_envs)  # noqa: E731
    # evaluation batched too: one env per evaluation episode (at most 8)
    eval_env = make_vec_env(cfg.bundle, max(1, min(cfg.eval_episodes, 8)), cfg.seed + 10_000, cfg.baseline, cfg.pregrasp, cfg.vec_env)
    from task_compiler.train.policies import ObsNormUpdate

    cbs = [
        ObsNormUpdate(),
        InfoCallback(),
        Progress(),
        VersionedCheckpoint(),
        *([WristCurriculum()] if cfg.wrist_curriculum else []),
        EvalCallback(eval_env, n_eval_episodes=cfg.eval_episodes, eval_freq=per_env(cfg.eval_every), deterministic=True, log_path=str(out / "eval"), verbose=0),
    ]
    return CallbackList(cbs), eval_env


def _write_info(path: Path, cfg: TrainConfig, bundle_info: dict[str, Any], steps: int, **extra) -> None:
    info = {"bundle": bundle_info, "steps": int(steps), "config": asdict(cfg), "versions": versions(), **extra}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(info, indent=2, default=str))
    os.replace(tmp, path)


def _save_atomically(model, path: Path) -> None:
    """The policy zip written to a temporary file and renamed over ``path``: a failed write (a full
    disk) leaves the previous file in place and no temporary file behind."""
    import errno

    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp.zip")
    try:
        model.save(tmp)
        os.replace(tmp, path)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        if e.errno in (errno.ENOSPC, errno.EDQUOT):
            raise TaskCompilerError("the disk is full: the policy was not written (the previous one is kept)", where=path, fix="free some space, then train ... --resume") from None
        raise


def save_checkpoint(model, folder: Path, cfg: TrainConfig, bundle_info: dict[str, Any], steps: int) -> Path:
    """``ppo_<steps>_steps.zip`` + its JSON, each atomically, then ``latest.json`` pointing at it."""
    folder.mkdir(parents=True, exist_ok=True)
    name = f"ppo_{steps}_steps.zip"
    _save_atomically(model, folder / name)
    _write_info((folder / name).with_suffix(".json"), cfg, bundle_info, steps)
    _write_info(folder / "latest.json", cfg, bundle_info, steps, checkpoint=name)
    return folder / name


def checkpoint_steps(path: Path) -> int:
    """The env steps in a checkpoint's name (``ppo_<steps>_steps.zip``); -1 for another name."""
    n = path.name.split("_")[1] if path.name.count("_") >= 2 else ""
    return int(n) if n.isdigit() else -1


def _checkpoints_newest_first(folder: Path, warn: bool = False) -> list[Path]:
    """The run's checkpoint zips, ``latest.json``'s first, then the others by step count, newest
    first (``warn``: say so in a line when latest.json is damaged)."""
    cands: list[Path] = []
    try:
        cands.append(folder / json.loads((folder / "latest.json").read_text())["checkpoint"])
    except (OSError, ValueError, KeyError, TypeError):
        if warn and (folder / "latest.json").exists():
            print(f"warning: {folder / 'latest.json'} is damaged; looking for the newest checkpoint that loads", file=sys.stderr)
    return cands + sorted((p for p in folder.glob("ppo_*_steps.zip") if p not in cands), key=checkpoint_steps, reverse=True)


def _checkpoint_start_mode(folder: Path) -> str | None:
    """The start mode the run's newest checkpoint was trained from (its JSON), None if unknown."""
    for ck in _checkpoints_newest_first(folder):
        try:
            mode = json.loads(ck.with_suffix(".json").read_text())["config"]["pregrasp"]
        except (OSError, ValueError, KeyError, TypeError):
            continue
        if mode in PREGRASP_MODES:
            return mode
    return None


def load_checkpoint(folder: Path, env, bundle_info: dict[str, Any], cfg: TrainConfig | None = None):
    """The newest loadable checkpoint: ``latest.json``'s, else (damaged) the previous ones by step
    count, each failure said in one line. None when the folder holds no checkpoint. Read without
    running code from the zip (``policy_file``); the run's settings come from ``cfg``, its
    TensorBoard logs go to the run folder's ``tb``."""
    from task_compiler.train import policy_file

    for ck in _checkpoints_newest_first(folder, warn=True):
        meta = ck.with_suffix(".json")
        try:
            info = json.loads(meta.read_text())
            if info["bundle"]["build_key"] != bundle_info["build_key"]:
                raise TaskCompilerError("checkpoint was trained on another bundle", where=meta, fix="use a new --out folder or the same bundle")
            return policy_file.load(ck, env, ppo=cfg.ppo if cfg else None, n_envs=cfg.n_envs if cfg else None, tb_dir=(folder.parent / "tb").resolve())
        except PolicyFileError as e:  # a truncated or damaged zip: try the previous checkpoint
            print(f"warning: checkpoint {ck.name} does not load ({e.what}); trying the previous one", file=sys.stderr)
        except TaskCompilerError:
            raise
        except (OSError, ValueError, KeyError, TypeError) as e:  # its JSON truncated or damaged
            print(f"warning: checkpoint {ck.name} does not load ({type(e).__name__}); trying the previous one", file=sys.stderr)
    return None


#: The adaptive schedule's step and bounds: the rate is divided by ADAPT_STEP after an update whose
#: mean approximate KL passed twice the target, multiplied by it after one below half the target
#: (rl_games' and legged_gym's "adaptive" schedule, applied once per update), within ADAPT_BOUNDS.
ADAPT_STEP = 1.5
ADAPT_BOUNDS = (1e-6, 1e-3)


@functools.lru_cache(maxsize=1)
def adaptive_kl_ppo():
    """SB3's PPO with ``adaptive_kl``'s learning rate: after each update the rate moves by
    ADAPT_STEP towards keeping the update's mean approximate KL within [target / 2, 2 target],
    and, as a guard within an update, its epochs stop once a minibatch's KL passes 3x the target
    (SB3's ``target_kl`` set to 2x). The rate lives in the optimiser's state, so a resumed run
    continues at the rate it had reached."""

    class AdaptiveKLPPO(threaded_ppo()):
        def __init__(self, *args, adaptive_kl: float, **kwargs):
            super().__init__(*args, **kwargs)
            self.adaptive_kl = adaptive_kl

        def _update_learning_rate(self, optimizers) -> None:
            opts = optimizers if isinstance(optimizers, list) else [optimizers]
            lr = opts[0].param_groups[0]["lr"]  # the rate reached so far (a fresh model: learning_rate)
            self.logger.record("train/learning_rate", lr)
            for opt in opts:
                for group in opt.param_groups:
                    group["lr"] = lr

        def train(self) -> None:
            super().train()
            kl = self.logger.name_to_value.get("train/approx_kl")
            if kl is None or not np.isfinite(kl):
                return
            lr = self.policy.optimizer.param_groups[0]["lr"]
            if kl > 2.0 * self.adaptive_kl:
                lr /= ADAPT_STEP
            elif kl < 0.5 * self.adaptive_kl:
                lr *= ADAPT_STEP
            lr = float(np.clip(lr, *ADAPT_BOUNDS))
            for group in self.policy.optimizer.param_groups:
                group["lr"] = lr

    return AdaptiveKLPPO


def build_model(cfg: TrainConfig, env, tb_dir: Path | None):
    import torch

    from task_compiler.train.policies import RunningObsNorm, StateStdPolicy

    p = cfg.ppo
    if p.steps_per_iteration % cfg.n_envs:
        raise TaskCompilerError(f"steps per iteration {p.steps_per_iteration} not divisible by n_envs {cfg.n_envs}", fix=f"use an n_envs that divides {p.steps_per_iteration} (32, 16, 8, ...)")
    extra = dict(features_extractor_class=RunningObsNorm) if p.normalize_obs else {}
    algo, adaptive = (adaptive_kl_ppo(), dict(adaptive_kl=p.adaptive_kl)) if p.adaptive_kl > 0 else (threaded_ppo(), {})
    target_kl = p.target_kl if p.target_kl > 0 else (2.0 * p.adaptive_kl if p.adaptive_kl > 0 else None)
    model = algo(
        StateStdPolicy if p.state_dependent_std else "MlpPolicy",
        env,
        n_steps=p.steps_per_iteration // cfg.n_envs,
        batch_size=p.batch_size,
        n_epochs=p.n_epochs,
        gamma=p.gamma,
        gae_lambda=p.gae_lambda,
        learning_rate=p.learning_rate,
        ent_coef=p.ent_coef,
        vf_coef=p.vf_coef,
        clip_range=p.clip_range,
        target_kl=target_kl,
        policy_kwargs=dict(
            net_arch=dict(pi=list(p.net_arch), vf=list(p.net_arch)),
            activation_fn=torch.nn.Tanh,
            ortho_init=True,
            log_std_init=p.log_std_init,
            # SB3's Adam (its eps), with torch's fused kernel: the same update in one pass over
            # the parameters instead of one per tensor (README, training throughput)
            optimizer_kwargs=dict(eps=1e-5, fused=True),
            **extra,
        ),
        tensorboard_log=str(tb_dir) if tb_dir else None,
        seed=cfg.seed,
        device="cpu",
        verbose=0,
        **adaptive,
    )
    if p.normalize_reward:
        from task_compiler.train.policies import add_return_scale

        add_return_scale(model.policy)
    if tb_dir is None:  # SB3 would otherwise make an empty /tmp/SB3-<date> folder at each learn()
        from stable_baselines3.common.logger import Logger

        model.set_logger(Logger(folder=None, output_formats=[]))
    return model


def apply_warm_start(model, action: np.ndarray) -> None:
    """Policy mean at the pre-grasp: the action layer's bias = the warm-start action."""
    import torch

    from task_compiler.train.policies import action_mean_bias

    with torch.no_grad():
        action_mean_bias(model.policy).copy_(torch.as_tensor(action, dtype=torch.float32))


def _check_folder(out: Path, cfg: TrainConfig) -> None:
    """A folder that holds a run is continued (``resume``) or replaced (``overwrite``), never
    trained over silently; ``steps`` must be positive."""
    import shutil

    if cfg.steps < 1:
        raise TaskCompilerError(f"--steps {cfg.steps}: a run needs at least 1 environment step", fix="give --steps a positive count")
    for name, v in (("eval_every", cfg.eval_every), ("checkpoint_every", cfg.checkpoint_every), ("n_envs", cfg.n_envs), ("eval_episodes", cfg.eval_episodes)):
        if v < 1:
            raise TaskCompilerError(f"{name} = {v} must be at least 1", fix=f"give --{name.replace('_', '-')} a positive count")
    held = [p for p in (out / FINAL, out / INFO, out / CHECKPOINTS) if p.exists()]
    if not held or cfg.resume:
        return
    if not cfg.overwrite:
        raise TaskCompilerError(
            f"the run folder holds a run ({held[0].name})",
            where=out,
            fix="pass --resume to continue it, --overwrite to start anew there, or another --out",
        )
    for p in (out / FINAL, out / INFO):
        p.unlink(missing_ok=True)
    for d in (CHECKPOINTS, "tb", "eval"):
        shutil.rmtree(out / d, ignore_errors=True)


def train(cfg: TrainConfig) -> Path:
    """Train and return the final policy path (out/policy.zip, with policy.json beside it)."""
    _require()
    from task_compiler.bundle.reader import read_bundle, resolve_bundle
    from task_compiler.runtime.env import TaskEnv

    bundle_path = resolve_bundle(cfg.bundle)
    cfg.bundle = str(bundle_path)
    b = read_bundle(bundle_path)
    from task_compiler.bundle.schema import fidelity

    # the observation layout the policy reads (TaskEnv's default: TCDM's state for TCDM-profile bundles)
    bundle_info = {
        "path": str(bundle_path),
        "task_id": b.task_id,
        "robot": b.robot,
        "version": b.version,
        "build_key": b.manifest["build_key"],
        "fidelity": fidelity(b.manifest),
        "obs_layout": "tcdm" if fidelity(b.manifest) == "tcdm" else "compiler",
    }
    trained_from = _checkpoint_start_mode(Path(cfg.out) / CHECKPOINTS) if cfg.resume else None
    if trained_from is not None and cfg.pregrasp not in ("auto", trained_from):
        raise TaskCompilerError(
            f"--resume: the run was trained from {trained_from} starts, --pregrasp says {cfg.pregrasp}",
            where=Path(cfg.out) / CHECKPOINTS,
            fix=f"drop --pregrasp (a resume keeps {trained_from}), or start a new run in another --out",
        )
    if cfg.pregrasp == "auto":
        cfg.pregrasp = trained_from or default_pregrasp(b)
    TaskEnv(b, pregrasp=cfg.pregrasp, baseline=cfg.baseline)  # fail fast on a missing array
    if cfg.wrist_curriculum is not None:
        k0, span = cfg.wrist_curriculum
        if not b.manifest["robot"].get("wrist_limits"):
            raise TaskCompilerError("--wrist-curriculum: the bundle's wrist is unlimited", where=bundle_path, fix="compile the task within an arm's limits (compile --wrist-arm franka|ur5)")
        if not (k0 >= 1.0 and np.isfinite(k0)) or span < 1:
            raise TaskCompilerError(f"--wrist-curriculum {k0:g},{span}: the start scale must be at least 1 and the span at least 1 step", fix="e.g. --wrist-curriculum 20,1000000")
    _torch_threads()
    out = Path(cfg.out)
    if out.exists() and not out.is_dir():
        raise TaskCompilerError("the run folder is a file", where=out, fix="pass --out a folder (it is created)")
    out.mkdir(parents=True, exist_ok=True)
    held = _lock_run(out)  # one train (or sweep run) per folder at a time
    try:
        _check_folder(out, cfg)
        return _train_in(cfg, b, out, bundle_info)
    finally:
        held.close()


def init_from(cfg: TrainConfig, env, tb_dir: Path | None):
    """A new run's model from ``cfg.init_policy``: its weights, observation statistics and
    optimiser state (the rate an adaptive schedule reached), at step 0 of the new run. The network
    is the policy's; the run's other settings are ``cfg.ppo``'s. No warm start: the policy's mean
    is where its training left it."""
    from task_compiler.train import policy_file

    model = policy_file.load(cfg.init_policy, env, ppo=cfg.ppo, n_envs=cfg.n_envs, tb_dir=tb_dir)
    model.num_timesteps, model._n_updates, model._episode_num = 0, 0, 0
    return model


def _lock_run(out: Path):
    """An exclusive lock on the run folder (``.lock``, released when the process ends), or a
    one-line error naming the folder when another train or sweep holds it."""
    import fcntl

    fh = open(out / ".lock", "a+")  # noqa: SIM115 - held open for the run's length
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        fh.close()
        raise TaskCompilerError("the run folder is in use by another train or sweep", where=out, fix="wait for it to finish, or pass another --out") from None
    return fh


def _train_in(cfg: TrainConfig, b, out: Path, bundle_info: dict[str, Any]) -> Path:
    """train()'s work, under the run folder's lock."""
    from task_compiler.runtime.env import TaskEnv

    env = make_vec_env(cfg.bundle, cfg.n_envs, cfg.seed, cfg.baseline, cfg.pregrasp, cfg.vec_env)
    if cfg.ppo.normalize_reward:
        from task_compiler.train.policies import ReturnScale

        env = ReturnScale(env, cfg.ppo.gamma)
    try:
        model = load_checkpoint(out / CHECKPOINTS, env, bundle_info, cfg) if cfg.resume else None
        if cfg.resume and model is None:
            raise TaskCompilerError("--resume: no checkpoint to continue from", where=out / CHECKPOINTS, fix="drop --resume to start a new run in this folder")
        if model is not None:
            reset = False
        elif cfg.init_policy:
            model = init_from(cfg, env, (out / "tb").resolve())
            reset = True
        else:
            model = build_model(cfg, env, (out / "tb").resolve())
            if cfg.ppo.warm_start:
                apply_warm_start(model, warm_start_action(TaskEnv(b, pregrasp=cfg.pregrasp)))
            reset = True
        if cfg.ppo.normalize_reward:  # the wrapper updates the statistics the policy saves
            from task_compiler.train.policies import add_return_scale

            env.bind(add_return_scale(model.policy))
        callbacks, eval_env = _callbacks(cfg, out, bundle_info)
        remaining = cfg.steps - (0 if reset else model.num_timesteps)
        if remaining > 0:
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", message="Training and eval env are not of the same type")
                model.learn(total_timesteps=remaining, callback=callbacks, reset_num_timesteps=reset, tb_log_name="ppo")
        eval_env.close()
        _save_atomically(model, out / FINAL)
        _write_info(out / INFO, cfg, bundle_info, model.num_timesteps)
    finally:
        env.close()
    return out / FINAL
