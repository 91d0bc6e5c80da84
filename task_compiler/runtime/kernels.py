"""The per-step pieces both envs (``TaskEnv``, ``BatchedTaskEnv``) share: one control step of
physics and the wrist targets' rate limit (``task_compiler.stepping``, re-exported), the goal/time
rows of the observation, and dm_control's point velocities."""

from __future__ import annotations

import numpy as np

from task_compiler.stepping import control_step, rate_limit, targets_at_joints, wrist_actuators, wrist_ramp, wrist_rate_groups  # noqa: F401 - the envs' API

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
