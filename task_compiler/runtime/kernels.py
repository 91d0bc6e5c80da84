"""The per-step pieces both envs (``TaskEnv``, ``BatchedTaskEnv``) share: one control step of
physics, the wrist targets' rate limit, the goal/time rows of the observation, and dm_control's
point velocities."""

from __future__ import annotations

import mujoco
import numpy as np

GOAL_OFFSETS = (1, 5, 10)
TIME_FREQS = np.array([1.0, 4.0, 6.0, 8.0])


def goal_time_table(ref_quat: np.ndarray, ref_com: np.ndarray, length: int) -> np.ndarray:
    """Row t: the observation's goal block (the reference's quaternion and centre of mass at
    t + 1, t + 5, t + 10, held at the last frame) followed by its time phases (sin, cos of
    ``TIME_FREQS * t / length``). Both envs index it by step instead of rebuilding it each step."""
    t = np.arange(length)
    cols = []
    for off in GOAL_OFFSETS:
        k = np.minimum(t + off, length - 1)
        cols += [ref_quat[k], ref_com[k]]
    ph = TIME_FREQS[None] * (t / length)[:, None]
    return np.concatenate(cols + [np.sin(ph), np.cos(ph)], axis=1)


_CROSS_A = np.array([1, 2, 0, 2, 0, 1])
_CROSS_B = np.array([2, 0, 1, 1, 2, 0])


def point_velocity(cvel: np.ndarray, off: np.ndarray, out: np.ndarray) -> None:
    """dm_control's ``object_velocity`` (linear, angular; world frame) from MuJoCo's ``cvel``
    (..., 6: angular, linear at the root's subtree COM) moved by ``off`` (..., 3: the point minus
    that COM), as ``mj_objectVelocity`` computes it: linear = lin - off x w, written into ``out``
    (..., 6). The cross product term by term as ``mju_cross`` (bit for bit)."""
    w = cvel[..., :3]
    p = np.take(off, _CROSS_A, axis=-1) * np.take(w, _CROSS_B, axis=-1)
    np.subtract(cvel[..., 3:], p[..., :3] - p[..., 3:], out=out[..., :3])
    out[..., 3:] = w


def control_step(m: mujoco.MjModel, d: mujoco.MjData, substeps: int, bias_dofs: int = 0, dm_control: bool = False) -> None:
    """One control step of physics: TCDM's gravity compensation (``qfrc_applied = qfrc_bias`` on the
    first ``bias_dofs`` dofs, once) and dm_control's stepping (``mj_step2``, ``mj_step`` x (n - 1),
    ``mj_step1``) where the bundle asks for them, else ``mj_step`` x substeps (gravity compensated
    in the model) and the poses and velocities brought to the state it ends in (``mj_step``
    leaves those of the state before its last physics step; what the observation and the reward
    read: body and site poses, centres of mass, ``cvel``)."""
    if bias_dofs:
        d.qfrc_applied[:bias_dofs] = d.qfrc_bias[:bias_dofs]
    if dm_control and m.opt.integrator != mujoco.mjtIntegrator.mjINT_RK4:
        mujoco.mj_step2(m, d)
        if substeps > 1:
            mujoco.mj_step(m, d, nstep=substeps - 1)
        mujoco.mj_step1(m, d)
    else:
        mujoco.mj_step(m, d, nstep=substeps)
        if dm_control:
            mujoco.mj_step1(m, d)
        else:
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            mujoco.mj_comVel(m, d)


def wrist_actuators(model: mujoco.MjModel, manifest: dict) -> list[int]:
    """The actuators of the manifest's six wrist joints (``robot.wrist_joints``), in actuator order."""
    wrist = {model.joint(j).id for j in manifest["robot"].get("wrist_joints", [])}
    return [a for a in range(model.nu) if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT and model.actuator_trnid[a, 0] in wrist]


def wrist_rate_groups(model: mujoco.MjModel, manifest: dict, control_dt: float) -> list[tuple[np.ndarray, float]]:
    """The wrist's rate limit from the manifest's ``robot.wrist_limits`` (v8: ``speed_m_s``,
    ``turn_rad_s``): (slide actuator indices, largest step [m]) and (hinge actuator indices,
    largest step [rad]) per control step; [] where the bundle sets none (TCDM's profile, an
    unlimited wrist, bundles of schema 7 and older)."""
    lim = manifest["robot"].get("wrist_limits") or {}
    wrist = wrist_actuators(model, manifest)
    groups = []
    for key, kind in (("speed_m_s", mujoco.mjtJoint.mjJNT_SLIDE), ("turn_rad_s", mujoco.mjtJoint.mjJNT_HINGE)):
        if lim.get(key) is None:
            continue
        acts = [a for a in wrist if model.jnt_type[model.actuator_trnid[a, 0]] == kind]
        if acts:
            groups.append((np.array(acts, dtype=int), float(lim[key]) * control_dt))
    return groups


def rate_limit(ctrl: np.ndarray, prev: np.ndarray, groups: list[tuple[np.ndarray, float]]) -> None:
    """In place: each group of targets in ``ctrl`` ((nu,) or (N, nu)) moves at most its step from
    ``prev`` (the step's length over the group); a target within it is left as it is."""
    for idx, step in groups:
        d = ctrl[..., idx] - prev[..., idx]
        n = np.sqrt(np.sum(d * d, axis=-1, keepdims=True))
        over = n > step
        if np.any(over):
            ctrl[..., idx] = np.where(over, prev[..., idx] + d * (step / np.where(over, n, 1.0)), ctrl[..., idx])
