"""Policy zips read without running any code in them.

A stable-baselines3 zip holds ``data`` (JSON; the fields JSON cannot hold, such as the policy's
class, its keyword arguments and the spaces, are cloudpickled inside it, and unpickling them runs
whatever code the file's author put there), ``policy.pth`` and ``policy.optimizer.pth`` (torch
state dicts). ``load`` never unpickles ``data``'s pickled fields: it reads the plain JSON fields,
loads the state dicts with torch's ``weights_only`` loader (tensors and plain containers only),
infers the network from the weights' shapes (layer widths, a state-dependent std, observation
normalisation) and rebuilds the model from this package's own classes. A zip whose pickled fields
are not SB3's usual ones is loaded with them ignored, and says so.
"""

from __future__ import annotations

import io
import json
import sys
import zipfile
from dataclasses import replace
from pathlib import Path
from typing import Any

from task_compiler.errors import PolicyFileError, TaskCompilerError

#: The fields SB3's ``save`` pickles into ``data`` (none of them is read here).
SB3_PICKLED = {
    "policy_class",
    "policy_kwargs",
    "observation_space",
    "action_space",
    "lr_schedule",
    "learning_rate",
    "clip_range",
    "clip_range_vf",
    "ep_info_buffer",
    "ep_success_buffer",
    "_last_obs",
    "_last_episode_starts",
    "_last_original_obs",
    "rollout_buffer_class",
    "rollout_buffer_kwargs",
    "target_kl",
    "use_sde",
}


def _fix(path: Path) -> str:
    return "pass a policy.zip or checkpoint zip written by task-compiler train (a truncated file: train again or take the previous checkpoint)"


def read(path: str | Path) -> tuple[dict[str, Any], list[str], dict, dict | None]:
    """(the plain JSON fields of ``data``, the names of its pickled fields, the policy's state
    dict, the optimiser's state dict or None), read without unpickling anything."""
    import torch

    p = Path(path)
    if not p.is_file():
        raise PolicyFileError("policy file not found", where=p, fix=_fix(p))
    try:
        with zipfile.ZipFile(p) as z:
            names = set(z.namelist())
            if "data" not in names or "policy.pth" not in names:
                raise PolicyFileError("not a stable-baselines3 policy zip (no data or policy.pth in it)", where=p, fix=_fix(p))
            raw = json.loads(z.read("data"))
            state = torch.load(io.BytesIO(z.read("policy.pth")), map_location="cpu", weights_only=True)
            opt = torch.load(io.BytesIO(z.read("policy.optimizer.pth")), map_location="cpu", weights_only=True) if "policy.optimizer.pth" in names else None
    except (zipfile.BadZipFile, EOFError, OSError) as e:
        raise PolicyFileError(f"not a readable zip ({type(e).__name__}: truncated or damaged)", where=p, fix=_fix(p)) from None
    except (ValueError, UnicodeDecodeError) as e:
        raise PolicyFileError(f"its data entry is not JSON ({str(e).splitlines()[0][:80]})", where=p, fix=_fix(p)) from None
    except RuntimeError as e:  # torch refusing a weights_only load, or a damaged tensor file
        raise PolicyFileError(f"its weights do not load as plain tensors ({str(e).splitlines()[0][:100]})", where=p, fix=_fix(p)) from None
    if not isinstance(raw, dict) or not isinstance(state, dict):
        raise PolicyFileError("not a stable-baselines3 policy zip", where=p, fix=_fix(p))
    pickled = sorted(k for k, v in raw.items() if isinstance(v, dict) and ":serialized:" in v)
    plain = {k: v for k, v in raw.items() if k not in pickled}
    return plain, pickled, state, opt


def ppo_settings(state: dict, base=None):
    """A PPOConfig whose network matches the weights: widths of the policy MLP, a state-dependent
    std (its log std a scalar offset), observation normalisation and return statistics (their
    buffers)."""
    from task_compiler.train.ppo import PPOConfig

    base = base or PPOConfig()
    widths, i = [], 0
    while f"mlp_extractor.policy_net.{i}.weight" in state:
        widths.append(int(state[f"mlp_extractor.policy_net.{i}.weight"].shape[0]))
        i += 2  # Linear, activation, Linear, ...
    log_std = state.get("log_std")  # a vector for SB3's std; StateStdGaussian's fixed offset is a scalar
    return replace(
        base,
        net_arch=tuple(widths) or base.net_arch,
        state_dependent_std=log_std is not None and log_std.ndim == 0,
        normalize_obs="features_extractor.mean" in state,
        normalize_reward="return_scale.var" in state,
        log_std_init=float(log_std.mean()) if log_std is not None else base.log_std_init,
    )


def load(path: str | Path, env, ppo=None, n_envs: int | None = None, tb_dir: Path | None = None):
    """A PPO model with the zip's weights (and optimiser state, for a resume), built around ``env``
    (a VecEnv or a gymnasium env) from this package's classes. ``ppo``: the run's PPOConfig
    (training settings), if known; the network is always the weights'."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

    from task_compiler.train.ppo import TrainConfig, build_model

    p = Path(path)
    plain, pickled, state, opt = read(p)
    odd = [k for k in pickled if k not in SB3_PICKLED]
    if odd:
        print(f"warning: {p}: pickled fields {', '.join(odd)} ignored (never unpickled): the policy is rebuilt from its weights", file=sys.stderr)
    if not isinstance(env, VecEnv):
        env = DummyVecEnv([lambda e=env: e])
    n = n_envs or env.num_envs
    cfg_ppo = ppo_settings(state, ppo)
    if cfg_ppo.steps_per_iteration % n:
        cfg_ppo = replace(cfg_ppo, steps_per_iteration=n * max(1, cfg_ppo.steps_per_iteration // n))
    cfg_ppo = replace(cfg_ppo, batch_size=min(cfg_ppo.batch_size, cfg_ppo.steps_per_iteration))
    model = build_model(TrainConfig(bundle="", steps=1, n_envs=n, ppo=cfg_ppo), env, tb_dir)
    obs_in = state.get("mlp_extractor.policy_net.0.weight")
    want = int(obs_in.shape[1]) if obs_in is not None else None
    have = int(env.observation_space.shape[0])
    if want is not None and want != have:
        raise TaskCompilerError(f"policy expects observations of size {want}, the bundle gives {have}", where=p, fix="evaluate on the bundle it was trained on")
    acts = state.get("action_net.weight")
    n_act = int(env.action_space.shape[0])
    per = 2 if cfg_ppo.state_dependent_std else 1  # a state-dependent std: a mean and a log std per actuator
    if acts is not None and int(acts.shape[0]) != per * n_act:
        raise TaskCompilerError(f"policy drives {int(acts.shape[0]) // per} actuators, the bundle has {n_act}", where=p, fix="use a policy trained on a bundle of the same robot")
    try:
        model.policy.load_state_dict(state)
    except RuntimeError as e:
        raise PolicyFileError(f"its weights do not fit the network they describe ({str(e).splitlines()[0][:100]})", where=p, fix=_fix(p)) from None
    if opt is not None:
        try:
            model.policy.optimizer.load_state_dict(opt)
        except (ValueError, RuntimeError, KeyError):
            print(f"warning: {p}: its optimiser state does not fit; Adam starts afresh", file=sys.stderr)
    for key in ("num_timesteps", "_n_updates", "_episode_num"):
        if isinstance(plain.get(key), int):
            setattr(model, key, plain[key])
    return model
