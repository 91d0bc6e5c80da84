"""How a control step drives the physics, as the runtime steps it and the compiler's gate checks
it: the step itself (gravity compensation, dm_control's split stepping, the wrist's ramped
set-points) and the wrist targets' rate limit, read from a bundle's manifest. Below both the
bundle stage and the runtime, so that each steps the same way."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np


def control_step(m: mujoco.MjModel, d: mujoco.MjData, substeps: int, bias_dofs: int = 0, dm_control: bool = False, ramp: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> None:
    """One control step of physics: TCDM's gravity compensation (``qfrc_applied = qfrc_bias`` on the
    first ``bias_dofs`` dofs, once) and dm_control's stepping (``mj_step2``, ``mj_step`` x (n - 1),
    ``mj_step1``) where the bundle asks for them, else ``mj_step`` x substeps (gravity compensated
    in the model) and the poses and velocities brought to the state it ends in (``mj_step``
    leaves those of the state before its last physics step; what the observation and the reward
    read: body and site poses, centres of mass, ``cvel``).

    ``ramp`` = (actuator indices, their targets of the step before, their lead [s]): those set-points
    move in a straight line from there to ``d.ctrl``'s over the step's physics steps, reaching it at
    the last, with their velocity v fed forward (each target ahead by lead x v, lead = the servo's
    kv over its kp, so it pushes kp (p - q) + kv (v - qd), damping the error and not the motion),
    as an arm's joint controller tracks the set-points it is streamed (``wrist_ramp``,
    ``robots/wrist.py``); None: every target held for the whole step."""
    if bias_dofs:
        d.qfrc_applied[:bias_dofs] = d.qfrc_bias[:bias_dofs]
    split = dm_control and m.opt.integrator != mujoco.mjtIntegrator.mjINT_RK4  # dm_control's mj_step2 first
    if ramp is not None:
        _ramped_physics(m, d, substeps, split, *ramp)
    elif split:
        mujoco.mj_step2(m, d)
        if substeps > 1:
            mujoco.mj_step(m, d, nstep=substeps - 1)
    else:
        mujoco.mj_step(m, d, nstep=substeps)
    if dm_control:
        mujoco.mj_step1(m, d)
    else:
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_comVel(m, d)


def _ramped_physics(m: mujoco.MjModel, d: mujoco.MjData, substeps: int, split: bool, idx: np.ndarray, start: np.ndarray, lead: np.ndarray) -> None:
    """``control_step``'s physics steps with the set-points ``idx`` ramped from ``start`` to ``d.ctrl``'s."""
    goal = d.ctrl[idx].copy()
    span = goal - start
    ahead = lead * span / (substeps * m.opt.timestep)  # lead x the ramp's velocity
    for k in range(1, substeps + 1):
        d.ctrl[idx] = start + span * (k / substeps) + ahead
        if split and k == 1:
            mujoco.mj_step2(m, d)
        else:
            mujoco.mj_step(m, d)
    d.ctrl[idx] = goal


def wrist_actuators(model: mujoco.MjModel, manifest: dict) -> list[int]:
    """The actuators of the manifest's six wrist joints (``robot.wrist_joints``), in actuator order."""
    wrist = {model.joint(j).id for j in manifest["robot"].get("wrist_joints", [])}
    return [a for a in range(model.nu) if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT and model.actuator_trnid[a, 0] in wrist]


def targets_at_joints(model: mujoco.MjModel, data: mujoco.MjData, acts: np.ndarray) -> None:
    """In place: the targets of the joint actuators ``acts`` at their joints' positions (within
    their control range): where a rate-limited or ramped wrist starts (a stored state holds ctrl 0)."""
    lo, hi = model.actuator_ctrlrange[acts].T
    data.ctrl[acts] = np.clip(data.qpos[model.jnt_qposadr[model.actuator_trnid[acts, 0]]], lo, hi)


@dataclass(frozen=True, eq=False)
class WristRate:
    """The wrist targets' rate limit: groups of actuators, each with its largest step per control
    step (its length over the group), and whether the groups share one budget (the sum of each
    group's step over its largest stays within 1; schema 12) or are bounded apart (schema 8-11);
    ``accel``: each group's largest change of step from the step before (its length over the
    group), the groups sharing one budget as well (schema 13; empty: no acceleration limit)."""

    groups: tuple[tuple[np.ndarray, float], ...] = ()
    shared: bool = False
    accel: tuple[float, ...] = ()
    bounds: tuple[tuple[np.ndarray, np.ndarray], ...] = ()  # each group's control range (lo, hi), where ``accel`` is set

    def __bool__(self) -> bool:
        return bool(self.groups)

    def __iter__(self):
        return iter(self.groups)

    def scaled(self, k: float) -> WristRate:
        """Every group's step and change of step times ``k`` (a curriculum's looser limits)."""
        return WristRate(tuple((idx, step * k) for idx, step in self.groups), self.shared, tuple(a * k for a in self.accel), self.bounds)


def wrist_rate_groups(model: mujoco.MjModel, manifest: dict, control_dt: float) -> WristRate:
    """The wrist's rate limit from the manifest's ``robot.wrist_limits`` (v8: ``speed_m_s``,
    ``turn_rad_s``; v12: ``velocity_share`` of them, ``twist`` "shared"; v13: ``accel_share`` of
    ``accel_m_s2`` and ``angular_accel_rad_s2``): the slide actuators and their largest step [m],
    the hinge actuators and theirs [rad], per control step, and each one's largest change of step
    (the acceleration times dt^2); empty where the bundle sets none (TCDM's profile, an unlimited
    wrist, bundles of schema 7 and older)."""
    lim = manifest["robot"].get("wrist_limits") or {}
    wrist = wrist_actuators(model, manifest)
    share = float(lim.get("velocity_share", 1.0))
    a_share = float(lim.get("accel_share", 1.0))
    groups, accel, bounds = [], [], []
    for key, a_key, kind in (("speed_m_s", "accel_m_s2", mujoco.mjtJoint.mjJNT_SLIDE), ("turn_rad_s", "angular_accel_rad_s2", mujoco.mjtJoint.mjJNT_HINGE)):
        if lim.get(key) is None:
            continue
        acts = [a for a in wrist if model.jnt_type[model.actuator_trnid[a, 0]] == kind]
        if acts:
            groups.append((np.array(acts, dtype=int), share * float(lim[key]) * control_dt))
            if lim.get(a_key) is not None:
                accel.append(a_share * float(lim[a_key]) * control_dt**2)
                bounds.append(tuple(model.actuator_ctrlrange[acts].T.copy()))
    whole = len(accel) == len(groups)
    return WristRate(tuple(groups), lim.get("twist") == "shared", tuple(accel) if whole else (), tuple(bounds) if whole else ())


def wrist_ramp(model: mujoco.MjModel, manifest: dict) -> tuple[np.ndarray, np.ndarray] | None:
    """The wrist actuators whose set-points ramp over each control step, and each one's lead [s]
    (its kv over its kp; ``control_step``'s ``ramp``): those of a bundle whose
    ``robot.wrist_servo`` says ``"targets": "ramp"`` (v10, the arm-stiff wrist of ``compile
    --wrist-servo arm``); None: targets held (a model's own servos, v9 and older)."""
    servo = manifest["robot"].get("wrist_servo") or {}
    if servo.get("targets", "step") != "ramp":
        return None
    idx = np.array(wrist_actuators(model, manifest), dtype=int)
    return idx, -model.actuator_biasprm[idx, 2] / model.actuator_gainprm[idx, 0]


def rate_limit(ctrl: np.ndarray, prev: np.ndarray, rate: WristRate, step: np.ndarray | None = None) -> None:
    """In place: the targets in ``ctrl`` ((nu,) or (N, nu)) move from ``prev`` within ``rate``:
    each group at most its step (the step's length over the group), or, where the groups share
    one budget, all of them scaled by one factor so that the sum of each group's step over its
    largest is at most 1; targets within it are left as they are. Where ``rate`` bounds the
    acceleration and ``step`` gives the step before (``ctrl`` - ``prev`` of the last control step,
    like ``ctrl``'s shape; zero from rest), the new step then moves from ``step`` toward the one
    found, as far as the change's budget allows (the sum of each group's change over its largest
    at most 1): a mix of two steps within the speed limit, so within it too, held within each
    group's control range (the step before carried on may leave it)."""
    groups = rate.groups
    if not rate.shared:
        for idx, size in groups:
            d = ctrl[..., idx] - prev[..., idx]
            n = np.sqrt(np.sum(d * d, axis=-1, keepdims=True))
            over = n > size
            if np.any(over):
                ctrl[..., idx] = np.where(over, prev[..., idx] + d * (size / np.where(over, n, 1.0)), ctrl[..., idx])
    else:
        diffs = [(idx, ctrl[..., idx] - prev[..., idx]) for idx, _ in groups]
        used = sum(np.sqrt(np.sum(d * d, axis=-1, keepdims=True)) / size for (_, d), (_, size) in zip(diffs, groups, strict=True))
        over = used > 1.0
        if np.any(over):
            k = 1.0 / np.where(over, used, 1.0)
            for idx, d in diffs:
                ctrl[..., idx] = np.where(over, prev[..., idx] + d * k, ctrl[..., idx])
    if not rate.accel or step is None:
        return
    changes = [(idx, ctrl[..., idx] - prev[..., idx] - step[..., idx]) for idx, _ in groups]
    used = sum(np.sqrt(np.sum(c * c, axis=-1, keepdims=True)) / a for (_, c), a in zip(changes, rate.accel, strict=True))
    over = used > 1.0
    if np.any(over):
        t = 1.0 / np.where(over, used, 1.0)
        for (idx, c), (lo, hi) in zip(changes, rate.bounds, strict=True):
            ctrl[..., idx] = np.clip(np.where(over, prev[..., idx] + step[..., idx] + c * t, ctrl[..., idx]), lo, hi)
