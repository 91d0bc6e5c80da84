"""BatchedTaskEnv: N simulations of one bundle in one process, stepped on all cores.

``TaskEnv`` (env.py) is the readable reference: one simulation, one Python step. This is the
same task for N simulations at once, equal to N ``TaskEnv`` s with the same seeds and actions
to 1e-9 (tests/test_vector.py):

- one ``MjModel`` shared by N ``MjData``; a task that draws its object anew at every reset
  (TCDM's dmanus_sim2real, ``randomize.TaskDraws``) gives each env a copy of the model, its draw
  written into that copy at the env's reset from the env's own RandomState (seeded ``seed + i``,
  as N TaskEnvs reset with ``seed + i`` draw);
- the physics of each control step (the bundle's gravity compensation and stepping, as
  ``TaskEnv._physics``) runs in a thread pool: MuJoCo's stepping releases the GIL, so the
  threads step the envs in parallel, each taking the next as it finishes one (measured against
  ``mujoco.rollout``, which cannot run TCDM's split step: ``bench/bench_train.py``); each thread
  also copies the few state arrays the task reads (object centre of mass and orientation, qpos,
  qvel, keypoints, warnings);
- reward, lift bonus, termination, truncation, TCDM's success metric and the observation
  are computed for all envs at once in numpy from those arrays (no Python loop over envs);
- a reset restores a stored start state (``mj_setState``, the integration state), so
  ``motion_planned`` replays the approach once at construction (the physics is deterministic).

Gymnasium 1.x ``VectorEnv`` semantics with **same-step autoreset**
(``AutoresetMode.SAME_STEP``): when an env's episode ends, ``step`` returns that step's
reward, terminated and truncated, the observation of the env already reset, and
``info["final_obs"]`` / ``info["final_info"]`` (masked by ``info["_final_obs"]``) with the last
observation and info of the finished episode, as SB3 expects (``runtime/sb3.py``).

Supported: the pgdm baseline, both pre-grasp modes, both observation layouts, the task's own
per-reset draws where its start is a stored state (a draw then changes no start). The compiler's
domain randomisation (``randomize.Randomization``), draws under a replayed approach, and the
DeepMimic / GRAFF* / curriculum baselines run on ``TaskEnv``.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from task_compiler.bundle.reader import Bundle, read_bundle
from task_compiler.bundle.validate import PHYSICS_WARNINGS
from task_compiler.errors import EnvStateError, TaskCompilerError
from task_compiler.runtime.env import TaskEnv
from task_compiler.runtime.kernels import control_step, point_velocity, rate_limit
from task_compiler.runtime.reward import BatchedErrorTracker, mimic_reward_batch

STATE = mujoco.mjtState.mjSTATE_INTEGRATION
_WARN_IDX = np.array(list(PHYSICS_WARNINGS.values()), dtype=int)
_WARN_NAMES = list(PHYSICS_WARNINGS)


class BatchedTaskEnv(gym.vector.VectorEnv):
    """N copies of ``TaskEnv(bundle, pregrasp, obs_layout)`` stepped together. See the module doc."""

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}

    def __init__(self, bundle: str | Path | Bundle, num_envs: int, pregrasp: str = "initialized", obs_layout: str | None = None, nthread: int | None = None, baseline: str = "pgdm"):
        if baseline != "pgdm":
            raise TaskCompilerError(f"the batched env runs the pgdm baseline, not '{baseline}'", fix="use TaskEnv (train --baseline runs it in subprocesses)")
        if num_envs < 1:
            raise TaskCompilerError(f"num_envs = {num_envs}", fix="use 1 or more")
        b = bundle if isinstance(bundle, Bundle) else read_bundle(bundle)
        self.ref = TaskEnv(b, pregrasp=pregrasp, obs_layout=obs_layout)  # the constants, index tables and start state
        r = self.ref
        if r.task_rand is not None and r.pregrasp_mode == "motion_planned" and "planned_qpos" not in b.arrays:
            raise TaskCompilerError(
                "this task draws its object anew at every reset and starts from a replayed approach, whose end depends on the draw", where=b.path, fix="run it on TaskEnv (train --vec-env subproc)"
            )
        self.bundle, self.num_envs, self.model = b, int(num_envs), r.model
        #: each env's model: one shared, or a copy per env where the task draws its object at every reset
        self.models = [copy.copy(r.model) for _ in range(self.num_envs)] if r.task_rand is not None else [r.model] * self.num_envs
        self._task_rs: list[np.random.RandomState] | None = None
        self.task_samples: list[dict | None] = [None] * self.num_envs  # each env's draw (TaskEnv's info["task_randomization"])
        self.single_observation_space, self.single_action_space = r.observation_space, r.action_space
        self.observation_space = gym.vector.utils.batch_space(r.observation_space, self.num_envs)
        self.action_space = gym.vector.utils.batch_space(r.action_space, self.num_envs)
        self.datas = [mujoco.MjData(self.model) for _ in range(self.num_envs)]
        # the start state: TaskEnv's reset, taken once (deterministic: no randomisation here)
        r.reset(seed=0)
        self._start = np.zeros(mujoco.mj_stateSize(self.model, STATE))
        mujoco.mj_getState(self.model, r.data, self._start, STATE)
        self._start_z = r.start_z
        self._start_obs = r._observation()
        self._start_ctrl = r.data.ctrl.copy()  # the servo targets the start holds (the wrist's rate limit starts there)
        n, m = self.num_envs, self.model
        self.nthread = max(1, min(nthread or os.cpu_count() or 1, n))
        self._pool = ThreadPoolExecutor(self.nthread) if self.nthread > 1 else None
        # gathered state (N, ...)
        self.xipos, self.xquat = np.zeros((n, 3)), np.zeros((n, 4))
        self.qpos, self.qvel = np.zeros((n, m.nq)), np.zeros((n, m.nv))
        self.warn = np.zeros((n, len(_WARN_IDX)), dtype=np.int64)
        tcdm = r.obs_kind == "tcdm"
        if tcdm:
            k = len(r._tcdm_geoms)
            self.gpos, self.bquat = np.zeros((n, k, 3)), np.zeros((n, k, 4))
            self.cvel, self.scom, self.pts = np.zeros((n, k + 1, 6)), np.zeros((n, k + 1, 3)), np.zeros((n, k + 1, 3))
        else:
            self.kp = np.zeros((n, len(r.keypoint_names), 3))
            self.xmat = np.zeros((n, 9))
            self.bvel = np.zeros((n, 6))
        self._ctrl = np.zeros((n, m.nu))
        self._prev = np.zeros((n, m.nu))
        self._step_before = np.zeros((n, m.nu))  # the targets' last step (the acceleration limit's)
        self.t = np.zeros(n, dtype=np.int64)
        self._was_reset = False
        self.start_z = np.full(n, self._start_z)
        self.tracker = BatchedErrorTracker(r.ref_com[1:], n)
        self._obs = np.zeros((n,) + r.observation_space.shape, dtype=r.observation_space.dtype)
        self.physics_errors = 0
        self._warn0 = np.zeros_like(self.warn)

    # ------------------------------------------------------------------ physics, in threads

    def _physics_chunk(self, idx: Iterable[int]) -> None:
        r = self.ref
        for i in idx:
            d = self.datas[i]
            d.ctrl[:] = self._ctrl[i]
            ramp = (r.wrist_ramp[0], self._prev[i, r.wrist_ramp[0]], r.wrist_ramp[1]) if r.wrist_ramp is not None else None
            control_step(self.models[i], d, r.substeps, r._bias_dofs, r._dmc_stepping, ramp)
            self._gather(i)

    def _gather(self, i: int) -> None:
        r, d = self.ref, self.datas[i]
        self.xipos[i] = d.xipos[r.obj_body]
        self.xquat[i] = d.xquat[r.obj_body]
        self.qpos[i] = d.qpos
        self.qvel[i] = d.qvel
        self.warn[i] = d.warning.number[_WARN_IDX]
        if r.obs_kind == "tcdm":
            self.gpos[i] = d.geom_xpos[r._tcdm_geoms]
            self.bquat[i] = d.xquat[r._tcdm_bodies]
            self.cvel[i] = d.cvel[r._vel_bodies]
            self.scom[i] = d.subtree_com[r._vel_roots]
        else:
            kp = self.kp[i]
            kp[r._kp_body_slot] = d.xpos[r._kp_body]
            kp[r._kp_site_slot] = d.site_xpos[r._kp_site]
            if r.obj_qvel_idx is None:
                self.xmat[i] = d.xmat[r.obj_body]
                mujoco.mj_objectVelocity(self.models[i], d, mujoco.mjtObj.mjOBJ_BODY, r.obj_body, self.bvel[i], 1)

    def _run(self, idx: list[int], fn: Callable[[Iterable[int]], None]) -> None:
        """``fn`` over the envs ``idx`` on the pool's threads, each taking the next env as it finishes
        the last (one shared iterator, whose ``next`` holds the GIL): an env whose hand makes more
        contacts costs more physics, and a fixed half each left one core waiting for the other
        (README, training throughput). The result does not depend on which thread steps an env:
        each has its own ``MjData``."""
        if self._pool is None or len(idx) < 2:
            fn(idx)
            return
        shared = iter(idx)
        list(self._pool.map(fn, [shared] * min(self.nthread, len(idx))))

    # ------------------------------------------------------------------ the task, vectorised

    def _reset_envs(self, idx: np.ndarray) -> None:
        draws = self.ref.task_rand
        if draws is not None:  # each env's next box, in its own model, from its own RandomState (as TaskEnv.reset)
            if self._task_rs is None:
                self._seed_draws(int(np.random.SeedSequence().generate_state(1)[0] >> 1))
            for i in idx:
                self.task_samples[int(i)] = draws.draw(self.models[int(i)], self._task_rs[int(i)])

        def restore(js: Iterable[int]) -> None:
            for i in js:
                d, m = self.datas[i], self.models[i]
                mujoco.mj_resetData(m, d)
                mujoco.mj_setState(m, d, self._start, STATE)
                mujoco.mj_forward(m, d)
                self._gather(i)

        self._run([int(i) for i in idx], restore)
        self._ctrl[idx] = self._start_ctrl
        self._step_before[idx] = 0.0  # from rest
        self.t[idx] = 0
        self.start_z[idx] = self._start_z
        self.tracker.reset(idx)
        self._warn0[idx] = self.warn[idx]

    def _observation(self, idx: np.ndarray) -> np.ndarray:
        r, L = self.ref, self.ref.obs_layout
        n = len(idx)
        o = np.zeros((n,) + r.observation_space.shape)
        if r.obs_kind == "tcdm":
            o[:, L["qpos"]] = self.qpos[idx]
            bp = np.concatenate([self.gpos[idx], self.xipos[idx][:, None]], axis=1)
            o[:, L["body_pos"]] = bp.reshape(n, -1)
            o[:, L["body_quat"]] = np.concatenate([self.bquat[idx], self.xquat[idx][:, None]], axis=1).reshape(n, -1)
            o[:, L["qvel"]] = self.qvel[idx]
            v = np.empty((n,) + self.cvel.shape[1:])
            point_velocity(self.cvel[idx], bp - self.scom[idx], v)
            o[:, L["body_vel"]] = v.reshape(n, -1)
        else:
            o[:, L["robot_qpos"]] = self.qpos[idx][:, r.robot_qpos_idx]
            o[:, L["robot_qvel"]] = self.qvel[idx][:, r.robot_qvel_idx]
            o[:, L["keypoints"]] = self.kp[idx].reshape(n, -1)
            o[:, L["object_pos"]] = self.xipos[idx]
            o[:, L["object_quat"]] = self.xquat[idx]
            if r.obj_qvel_idx is not None:
                o[:, L["object_vel"]] = self.qvel[idx][:, r.obj_qvel_idx]
            else:
                bv = self.bvel[idx]
                mat = self.xmat[idx].reshape(n, 3, 3)
                o[:, L["object_vel"].start : L["object_vel"].start + 3] = np.einsum("nij,nj->ni", mat, bv[:, 3:])
                o[:, L["object_vel"].start + 3 : L["object_vel"].stop] = bv[:, :3]
        o[:, r._goal_time_slice] = r._goal_time[np.minimum(self.t[idx], r.length - 1)]
        if r.obs_kind == "tcdm":  # TCDM's float64 state: all but the time phases rounded through float32
            k0 = L["time"].start
            o[:, :k0] = o[:, :k0].astype(np.float32)
            return o
        return o.astype(np.float32)

    def _evaluate(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(reward, terminated by the object's error, dx, rot, lifted) for all envs; the tracker updated."""
        r = self.ref
        out = mimic_reward_batch(self.xipos, self.xquat, r.ref_com[self.t], r.ref_quat[self.t], self.start_z, r.constants)
        self.tracker.append(self.xipos)
        return out

    # ------------------------------------------------------------------ gymnasium VectorEnv

    def _seed_draws(self, seed: int | list[int]) -> None:
        """Each env's RandomState for its draws: ``seed + i`` (or the i-th of a list of seeds)."""
        seeds = list(seed) if isinstance(seed, list | tuple) else [int(seed) + i for i in range(self.num_envs)]
        self._task_rs = [np.random.RandomState(s) for s in seeds]

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None and self.ref.task_rand is not None:
            self._seed_draws(seed)
        idx = np.arange(self.num_envs)
        self._reset_envs(idx)
        self._obs = self._observation(idx)
        self._was_reset = True
        return self._obs.copy(), {"time_frac": np.zeros(self.num_envs)}

    def scale_wrist_limits(self, k: float) -> None:
        """TaskEnv's ``scale_wrist_limits`` for every env (the shared model or each env's copy)."""
        self.ref.scale_wrist_limits(k, [mm for mm in self.models if mm is not self.ref.model])

    def step(self, actions):
        r = self.ref
        if not self._was_reset:
            raise EnvStateError("step() before reset()", fix="call reset() first (the Gymnasium API)")
        a = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, -1)
        if not np.isfinite(a).all():
            e, i = (int(x[0]) for x in np.nonzero(~np.isfinite(a)))
            raise EnvStateError(f"actions[{e}, {i}] is {a[e, i]}: not a finite number", fix="the policy produced NaN or Inf (check its weights and inputs); MuJoCo would zero every control")
        a = np.clip(a, -1.0, 1.0)
        if r._wrist_targets_matter:
            np.copyto(self._prev, self._ctrl)  # the step before's targets (the rate limit's and the ramp's start)
        np.multiply(a, r.ctrl_half, out=self._ctrl)
        self._ctrl += r.ctrl_mid
        if r.wrist_rate:  # the wrist's targets move and speed up no faster than its arm (as TaskEnv)
            rate_limit(self._ctrl, self._prev, r.wrist_rate, self._step_before)
            np.subtract(self._ctrl, self._prev, out=self._step_before)
        last_obs = self._obs
        self._run(list(range(self.num_envs)), self._physics_chunk)
        self.t += 1
        bad = np.any(self.warn > self._warn0, axis=1)
        kept = self.tracker.keep(bad) if bad.any() else None
        reward, dx, rot, lifted, terminated = self._evaluate()
        if kept is not None:  # as TaskEnv: a step that raised a warning is not tracked
            self.tracker.restore(bad, kept)
        end = self.t >= r.length - 1
        if r.end_terminates:
            terminated = terminated | end
        truncated = ~terminated & end
        all_idx = np.arange(self.num_envs)
        obs = self._observation(all_idx)
        err, succ = self.tracker.stats(all_idx)
        info: dict[str, Any] = {"time_frac": self.t / r.length, "obj_err": err, "obj_success": succ, "step_obj_err": dx, "step_rot_err": rot, "lifted": lifted}
        if bad.any():  # MuJoCo reset those states on its own: end them, reward 0, the last good observation
            reward = np.where(bad, 0.0, reward)
            terminated = terminated | bad
            truncated = truncated & ~bad
            obs[bad] = last_obs[bad]
            names = np.array([", ".join(n for n, w in zip(_WARN_NAMES, row) if w) for row in (self.warn > self._warn0)], dtype=object)
            info["physics_error"] = np.where(bad, names, "")
            info["_physics_error"] = bad
            self.physics_errors += int(bad.sum())
        done = terminated | truncated
        if done.any():  # same-step autoreset
            di = np.nonzero(done)[0]
            final_obs = np.empty(self.num_envs, dtype=object)
            final_info = np.empty(self.num_envs, dtype=object)
            for i in di:
                final_obs[i] = obs[i].copy()
                final_info[i] = {k: (v[i] if isinstance(v, np.ndarray) else v) for k, v in info.items() if not k.startswith("_")}
            self._reset_envs(di)
            obs[di] = self._observation(di)
            info["final_obs"], info["_final_obs"] = final_obs, done.copy()
            info["final_info"], info["_final_info"] = final_info, done.copy()
        self._obs = obs
        return obs.copy(), reward.astype(np.float64), terminated, truncated, info

    def close_extras(self, **kwargs) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None
