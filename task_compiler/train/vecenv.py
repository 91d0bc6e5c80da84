"""SB3's VecEnv over the batched env, so stable-baselines3's PPO (the paper's and TCDM's trainer)
runs on ``runtime.vector.BatchedTaskEnv`` unchanged.

The batched env resets an ended episode in the same step (gymnasium's SAME_STEP mode); SB3 wants
exactly that: ``dones[i]``, the reset observation, and ``infos[i]["terminal_observation"]`` with
the episode's last one; a truncation (the reference's end in the compiler profile) sets
``infos[i]["TimeLimit.truncated"]`` so PPO bootstraps from it, a termination does not.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from task_compiler.runtime.vector import BatchedTaskEnv

INFO_KEYS = ("obj_err", "obj_success", "step_obj_err", "step_rot_err", "lifted", "time_frac")


class BatchedVecEnv(VecEnv):
    def __init__(self, env: BatchedTaskEnv):
        self.env = env
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)
        self._seed: int | None = None
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        obs, _ = self.env.reset(seed=self._seed)
        self._seed = None
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        obs, rew, term, trunc, info = self.env.step(self._actions)
        dones = term | trunc
        infos: list[dict[str, Any]] = []
        final = info.get("_final_obs")
        for i in range(self.num_envs):
            if final is not None and final[i]:
                d = dict(info["final_info"][i])
                d["terminal_observation"] = info["final_obs"][i]
                d["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
            else:
                d = {k: float(info[k][i]) for k in INFO_KEYS if k in info}
            if "_physics_error" in info and info["_physics_error"][i]:
                d["physics_error"] = info["physics_error"][i]
            infos.append(d)
        return obs, rew.astype(np.float32), dones, infos

    def close(self) -> None:
        self.env.close()

    def seed(self, seed: int | None = None):
        self._seed = seed
        return [seed] * self.num_envs

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.env.ref, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        raise AttributeError("the batched env's simulations share one task: set attributes on the BatchedTaskEnv itself")

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list[Any]:
        """A public method the batched env defines acts on every env at once (``scale_wrist_limits``),
        so it runs once, there, for all the indices; any other is the shared TaskEnv's, run once
        per index."""
        own = None if method_name.startswith("_") else getattr(type(self.env), method_name, None)
        if callable(own):
            return [getattr(self.env, method_name)(*args, **kwargs)] * len(self._indices(indices))
        return [getattr(self.env.ref, method_name)(*args, **kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def _indices(self, indices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [indices] if isinstance(indices, int) else list(indices)
