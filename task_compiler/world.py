"""The fixed facts of every task's world, below every stage that needs them: the names the scene
gives its object, table and pre-grasp keyframe, the table's size, and the box a hand's fingertips
reach from its wrist. The retargeter, the scene builder and the validation gate read them here."""

from __future__ import annotations

import itertools
from typing import Any

import mujoco
import numpy as np

OBJECT_BODY = "object"
OBJECT_JOINT = "object_root"
TABLE_GEOM = "table_top"
PREGRASP_KEY = "pregrasp"
#: Table top half-extents [m]; top surface at z = 0 (TCDM's table).
TABLE_HALF = (0.45, 0.45, 0.025)


def reachable_box(model: mujoco.MjModel, data: mujoco.MjData, rc: dict[str, Any], key: int | None, joints_at: dict[str, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned box [m] the fingertips reach over the wrist joints' ranges (slides at both
    ends, hinges at both ends and the middle), fingers at the pre-grasp (key), at ``joints_at``,
    or at qpos0.
    rc: the manifest's robot table (wrist_joints, fingertips)."""
    if key is None:
        mujoco.mj_resetData(model, data)
    else:
        mujoco.mj_resetDataKeyframe(model, data, key)
    for n, v in (joints_at or {}).items():  # e.g. the fingers of a pre-grasp
        data.qpos[model.joint(n).qposadr[0]] = v
    joints = [model.joint(n) for n in rc["wrist_joints"]]
    values = []
    for j in joints:
        lo, hi = model.jnt_range[j.id]
        values.append((lo, hi) if model.jnt_type[j.id] == mujoco.mjtJoint.mjJNT_SLIDE else (lo, (lo + hi) / 2, hi))
    sites = [model.site(s).id for s, _ in rc["fingertips"].values()]
    pts = []
    for combo in itertools.product(*values):
        for j, v in zip(joints, combo):
            data.qpos[j.qposadr[0]] = v
        mujoco.mj_kinematics(model, data)
        pts.append(data.site_xpos[sites].copy())
    pts = np.concatenate(pts)
    return pts.min(axis=0), pts.max(axis=0)
