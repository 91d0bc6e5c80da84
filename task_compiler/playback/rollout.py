"""A policy's episode in the bundle's own simulation (the floating wrist), recorded for playback:
each control step's servo targets, the hand root's commanded and reached poses, the object."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from task_compiler.playback.scene import HandRoot, hand_root, root_pose_from_wrist


@dataclass
class Rollout:
    dt: float  # control period [s]
    ctrl: np.ndarray  # (T, nu) servo targets of every bundle actuator, step k applied over [k dt, (k+1) dt]
    commanded: np.ndarray  # (T, 4, 4) the root body's pose at the wrist targets of step k
    reached: np.ndarray  # (T + 1, 4, 4) the root body's pose at the start and after each step
    start_qpos: np.ndarray  # the bundle model's qpos and qvel at the start
    start_qvel: np.ndarray
    start_ctrl: np.ndarray  # the servo targets at the start (the env's reset leaves the fingers' at 0)
    hold_ctrl: np.ndarray  # the servo targets that hold the fingers where they start (``holding_targets``)
    object_com: np.ndarray  # (T + 1, 3)
    success: float  # TCDM's obj_success of the episode
    error: float  # TCDM's obj_err [m]
    hand: HandRoot
    approach_steps: int  # the leading steps that are the bundle's planned approach (from rest)
    pregrasp: str
    policy: str  # the zip, or "hold"
    randomization: dict | None = None
    task_draw: dict | None = None  # the task's own per-reset draw (dmanus-sim2real's box) and its geom's name
    task_draws: object = None  # the env's ``TaskDraws`` that made it (runtime/randomize.py)
    ref_com: np.ndarray | None = None  # the reference's centre-of-mass track (the env's)
    qpos: np.ndarray | None = None  # (T + 1, nq) the bundle model's qpos at the start and after each step


def _pose(data: mujoco.MjData, body: int) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = data.xmat[body].reshape(3, 3)
    T[:3, 3] = data.xpos[body]
    return T


def holding_targets(model: mujoco.MjModel, qpos: np.ndarray, ctrl: np.ndarray) -> np.ndarray:
    """``ctrl`` with each position servo's target at its length in the state ``qpos`` (its force
    kp (target - length) zero there: the servo holds its joint where it is), within its control
    range; every other actuator keeps its ``ctrl``. What a robot's hand is sent while its arm
    leaves rest, before the episode (``replay.lead_points``): the env's reset leaves the fingers'
    targets at 0, which opens the pre-grasp."""
    d = mujoco.MjData(model)
    d.qpos[:] = qpos
    mujoco.mj_forward(model, d)
    kp, bias = model.actuator_gainprm[:, 0], model.actuator_biasprm[:, :3]
    servo = (model.actuator_gaintype == mujoco.mjtGain.mjGAIN_FIXED) & (model.actuator_biastype == mujoco.mjtBias.mjBIAS_AFFINE) & (kp > 0) & np.isclose(bias[:, 1], -kp) & (bias[:, 0] == 0)
    out = np.array(ctrl, dtype=float)
    out[servo] = d.actuator_length[servo]
    lim = model.actuator_ctrllimited.astype(bool) & servo
    out[lim] = np.clip(out[lim], model.actuator_ctrlrange[lim, 0], model.actuator_ctrlrange[lim, 1])
    return out


def roll_out(bundle, policy: str | Path | None, pregrasp: str = "auto", seed: int = 0, randomization=None) -> Rollout:
    """One deterministic episode (``policy`` None: hold the start, the zero action) from the
    start the policy was trained from (``pregrasp`` auto). Where that start is the bundle's
    planned approach (compiler-profile bundles), the approach is recorded too, from rest: a robot
    plays it before the episode. A TCDM-profile start is TCDM's stored state, the hand already
    moving (``start_qvel``)."""
    from task_compiler.runtime.env import TaskEnv
    from task_compiler.train.evaluate import load_policy, start_mode

    mode = start_mode(bundle.path, policy, pregrasp)
    env = TaskEnv(bundle, pregrasp=mode, randomization=randomization)
    model = env.model
    hr = hand_root(model, bundle.manifest, bundle.path)
    root = model.body(hr.body).id
    wrist_adr = np.array([model.jnt_qposadr[model.joint(j).id] for j in hr.wrist_joints])
    scratch = mujoco.MjData(model)
    pol = load_policy(policy, env)
    arrays = bundle.arrays
    ctrl, commanded, reached, com, qpos = [], [], [], [], []

    def record() -> None:  # the state the env is in: the root's pose, the object, the whole qpos
        reached.append(_pose(env.data, root))
        com.append(env.data.xipos[env.obj_body].copy())
        qpos.append(env.data.qpos.copy())

    approach = mode == "motion_planned" and "planned_qpos" not in arrays and "approach_actions" in arrays
    if approach:  # the approach from rest, as the env's reset plays it, recorded step by step
        env.reset(seed=seed)
        env._set_state(np.asarray(arrays["approach_start_qpos"], dtype=float))
        start_qpos, start_qvel, start_ctrl = env.data.qpos.copy(), env.data.qvel.copy(), env.data.ctrl.copy()
        record()
        for a in np.asarray(arrays["approach_actions"], dtype=float):
            env.data.ctrl[:] = a
            mujoco.mj_step(model, env.data, nstep=env.substeps)
            mujoco.mj_kinematics(model, env.data)  # mj_step leaves the poses of the state before its last step
            ctrl.append(a.copy())
            commanded.append(root_pose_from_wrist(model, scratch, root, wrist_adr, a[list(hr.wrist_actuators)]))
            record()
        after = env.data.qpos.copy()
    obs, info = env.reset(seed=seed)
    if approach:
        if not np.allclose(after, env.data.qpos, atol=1e-9):
            raise RuntimeError("the recorded approach does not end in the env's start state")
    else:
        start_qpos, start_qvel, start_ctrl = env.data.qpos.copy(), env.data.qvel.copy(), env.data.ctrl.copy()
        record()
    n_approach = len(ctrl)
    done = False
    while not done:
        a = env.zero_action() if pol is None else pol.predict(obs, deterministic=True)[0]
        obs, _, term, trunc, step_info = env.step(a)
        done = term or trunc
        c = env.data.ctrl.copy()
        ctrl.append(c)
        commanded.append(root_pose_from_wrist(model, scratch, root, wrist_adr, c[list(hr.wrist_actuators)]))
        record()  # env.step leaves the poses of the state it ends in
    err, succ = env.tracker.stats()
    return Rollout(
        dt=float(bundle.manifest["control"]["control_dt"]) if "control_dt" in bundle.manifest["control"] else model.opt.timestep * env.substeps,
        ctrl=np.array(ctrl),
        commanded=np.array(commanded),
        reached=np.array(reached),
        start_qpos=start_qpos,
        start_qvel=start_qvel,
        start_ctrl=start_ctrl,
        hold_ctrl=holding_targets(model, start_qpos, start_ctrl),
        object_com=np.array(com),
        success=float(succ),
        error=float(err),
        hand=hr,
        approach_steps=n_approach,
        pregrasp=mode,
        policy=str(policy) if policy is not None else "hold",
        randomization=info.get("randomization"),
        task_draw={**info["task_randomization"], "geom": model.geom(env.task_rand.geom).name} if "task_randomization" in info else None,
        task_draws=env.task_rand,
        ref_com=env.ref_com,
        qpos=np.array(qpos),
    )
