"""The arm trajectory and the hand's targets replayed in the composed scene, and measured."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from task_compiler.bundle.index import SceneIndex
from task_compiler.mjutil import is_under
from task_compiler.playback.rollout import Rollout
from task_compiler.playback.scene import Composed


@dataclass
class ReplayReport:
    success: float  # TCDM's obj_success of the replay
    error: float  # TCDM's obj_err [m]
    wrist_pos_mm: float  # the hand root's largest distance from its target over the replay
    wrist_rot_deg: float
    wrist_pos_mean_mm: float
    wrist_rot_mean_deg: float
    vs_floating_pos_mm: float  # the largest distance from the floating-wrist rollout's root
    peak_velocity: np.ndarray  # (n,) rad/s, measured in the replay
    peak_torque: np.ndarray  # (n,) N m, the joint torque: the servo's and the compensation's
    torque_over_s: float  # seconds of the replay's episode with some joint's torque past its limit
    palm_table_penetration_mm: float
    object_com: np.ndarray
    arm_qpos: np.ndarray  # (1 + L + T + S, n) measured
    qpos: np.ndarray  # (1 + L + T + S, nq) the composed scene's state at the start and after each step
    stop_peak_velocity: np.ndarray | None = None  # (n,) rad/s over the stop after the episode (``stop_points``)
    stop_peak_torque: np.ndarray | None = None  # (n,) N m, the same
    stop_torque_over_s: float = 0.0

    def as_dict(self, arm) -> dict:
        v = self.peak_velocity / np.array(arm.velocity)
        t = self.peak_torque / np.array(arm.effort)
        return {
            "success": self.success,
            "error_mm": 1000 * self.error,
            "wrist_error": {"max_mm": self.wrist_pos_mm, "max_deg": self.wrist_rot_deg, "mean_mm": self.wrist_pos_mean_mm, "mean_deg": self.wrist_rot_mean_deg},
            "vs_floating_max_mm": self.vs_floating_pos_mm,
            "peak_velocity_rad_s": self.peak_velocity.round(4).tolist(),
            "peak_velocity_of_limit": v.round(4).tolist(),
            "peak_torque_nm": self.peak_torque.round(3).tolist(),
            "peak_torque_of_limit": t.round(4).tolist(),
            "torque_over_limit_s": self.torque_over_s,
            **({"stop": self._stop(arm)} if self.stop_peak_torque is not None else {}),
            "palm_table_penetration_mm": self.palm_table_penetration_mm,
        }

    def _stop(self, arm) -> dict:
        """The stop's figures: its peak velocities and torques and their share of the limits."""
        return {
            "peak_velocity_rad_s": self.stop_peak_velocity.round(4).tolist(),
            "peak_velocity_of_limit": (self.stop_peak_velocity / np.array(arm.velocity)).round(4).tolist(),
            "peak_torque_nm": self.stop_peak_torque.round(3).tolist(),
            "peak_torque_of_limit": (self.stop_peak_torque / np.array(arm.effort)).round(4).tolist(),
            "torque_over_limit_s": self.stop_torque_over_s,
        }


def knot_velocities(q: np.ndarray, dt: float) -> np.ndarray:
    """(T, n) joint velocities at the trajectory's knots, its points ``q`` (T, n) ``dt`` apart as
    control points (``knots``): central differences, zero at the first and last point (the arm
    starts and ends at rest)."""
    v = np.zeros_like(q)
    if len(q) > 2:
        v[1:-1] = (q[2:] - q[:-2]) / (2 * dt)
    return v


def knots(q: np.ndarray) -> np.ndarray:
    """(T, n) where the arm's trajectory passes at each control step: the uniform cubic B-spline
    whose control points are ``q`` (the IK's solutions), at its knots (q- + 4q + q+) / 6, the first
    and last point as they are. With ``knot_velocities`` a cubic Hermite between the knots (what a
    robot's joint trajectory controller runs) is that B-spline: its acceleration at each knot is
    the points' second difference over dt^2, linear between, where a spline through the points
    themselves reaches (2 d2_k - d2_k+1) / dt^2 there, 3x a zigzag's (on the UR5 arm-stiff
    dmanus-crackerbox policy, schema 13 at 1M steps, the same base and IK: peak torque 1.16x
    against 2.25x, replay 70.4 % against 45.7 %, docs/playback.md); it passes within |d2| / 6 of
    each point."""
    p = np.array(q, dtype=float, copy=True)
    if len(q) > 2:
        p[1:-1] = (q[:-2] + 4 * q[1:-1] + q[2:]) / 6
    return p


#: how far into its margin the stop after the episode may run a joint [rad] (``stop_points``)
STOP_SLACK = 1e-3


def stop_points(model: mujoco.MjModel, effort: np.ndarray, q: np.ndarray, dt: float, share: float, margin: float = 0.0, accel: np.ndarray | None = None) -> np.ndarray:
    """(S, n) points after the trajectory ``q``'s last, ``dt`` apart, that bring the arm from the
    track's last velocity (its last step over dt) to rest at a constant deceleration, the point
    of rest twice, so that the spline with them (``sampled``) ends at rest with no more than
    ``share`` of each joint's torque spent on it: the stop's torques M a (``model`` the arm with the hand, ``arm_ik_model``, at the last
    point) within ``share`` of each joint's ``effort`` less the torque that holds it up there,
    and its deceleration within ``share`` of the joint's acceleration limit ``accel`` where the arm
    has one (the Panda's; the spline reaches 1.5x it at the stop's first point). Shorter, and
    harder, where a joint would run within ``margin`` of its range: the stop's travel v T / 2
    stays outside it (``STOP_SLACK`` past it at most). Empty where the track ends at rest (the arm's IK leaves it
    there, or it held still); never longer than the track."""
    n = q.shape[1]
    if len(q) < 2:
        return np.zeros((0, n))
    v = (q[-1] - q[-2]) / dt
    d = mujoco.MjData(model)
    d.qpos[:n] = q[-1]
    mujoco.mj_forward(model, d)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, d, M)
    room = share * (effort - np.abs(d.qfrc_bias[:n]))
    held = room > 0  # a joint that cannot hold the arm there is past its limit whatever the stop (the report says so)
    # the stop's length [s] at the deceleration v / span (the B-spline through the points decelerates at it, ``sampled``)
    span = float(np.max(np.abs(M[:n, :n] @ v)[held] / room[held], initial=0.0))
    if accel is not None:
        span = max(span, float(np.max(np.abs(v) / (share * np.asarray(accel, dtype=float)))))
    steps = min(int(np.ceil(span / dt - 1e-9)), len(q))  # never longer than the track itself
    if steps == 0:
        return np.zeros((0, n))
    lo, hi = np.where(model.jnt_limited[:n].astype(bool), model.jnt_range[:n].T, [[-np.inf] * n, [np.inf] * n])
    # how far each joint may run on: to its margin, or STOP_SLACK where the track left it at the
    # margin's edge (the IK's position limit is approached, not met: a still joint there would
    # otherwise cut the stop to one step)
    room = np.maximum(np.where(v > 0, hi - margin - q[-1], q[-1] - lo - margin), STOP_SLACK)
    moving = np.abs(v) > 1e-12
    if moving.any():  # the travel v T / 2 within it
        steps = max(1, min(steps, int(np.floor(np.min(2 * room[moving] / np.abs(v[moving])) / dt + 1e-9))))
    T = steps * dt
    t = dt * np.arange(1, steps + 1)[:, None]
    stop = q[-1] + v * (t - t**2 / (2 * T))
    return np.vstack([stop, stop[-1:]])  # the rest point once more: the B-spline eases out over it (``knots``: its last knot is that point)


#: control periods the arm spends leaving rest before the episode (``lead_points``)
LEAD_STEPS = 1


def lead_points(q: np.ndarray) -> np.ndarray:
    """(L, n) points before the trajectory ``q``'s first: that point again, ``LEAD_STEPS`` times,
    the lead-in over which the arm leaves rest while the hand holds its pre-grasp
    (``Rollout.hold_ctrl``). The
    B-spline through them (``knots``, ``sampled``) starts at rest at zero acceleration and reaches
    the first step's d / dt^2 (d = q1 - q0) where, from rest straight into the episode, the
    spline's first segment starts at 4 d / dt^2: the one step past the torque limits on the UR5
    arm-stiff dmanus-crackerbox and dmanus-sim2real policies (1.16x and 1.22x, docs/playback.md).
    The episode starts ``LEAD_STEPS`` control periods later."""
    return np.repeat(q[:1], LEAD_STEPS, axis=0)


def control_points(model: mujoco.MjModel, effort: np.ndarray, q: np.ndarray, dt: float, share: float, margin: float = 0.0, accel: np.ndarray | None = None) -> tuple[np.ndarray, int, int]:
    """The arm's control points for the IK's ``q`` (T, n): the lead-in (``lead_points``), ``q``,
    then the stop after it (``stop_points``; ``model``, ``effort``, ``share``, ``margin`` and
    ``accel`` as there). Returns the (L + T + S, n) points, L and S."""
    lead, stop = lead_points(q), stop_points(model, effort, q, dt, share, margin, accel)
    return np.vstack([lead, q, stop]), len(lead), len(stop)


def hermite(q: np.ndarray, v: np.ndarray, dt: float, k: int, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity and acceleration at time (k + s) dt of the cubic Hermite spline through
    the points ``q`` with the velocities ``v`` (what a robot's joint trajectory controller
    interpolates: continuous in position and velocity, no corner at the points)."""
    p0, p1, m0, m1 = q[k], q[k + 1], v[k] * dt, v[k + 1] * dt
    pos = (2 * s**3 - 3 * s**2 + 1) * p0 + (s**3 - 2 * s**2 + s) * m0 + (-2 * s**3 + 3 * s**2) * p1 + (s**3 - s**2) * m1
    vel = ((6 * s**2 - 6 * s) * p0 + (3 * s**2 - 4 * s + 1) * m0 + (-6 * s**2 + 6 * s) * p1 + (3 * s**2 - 2 * s) * m1) / dt
    acc = ((12 * s - 6) * p0 + (6 * s - 4) * m0 + (-12 * s + 6) * p1 + (6 * s - 2) * m1) / dt**2
    return pos, vel, acc


def sampled(q: np.ndarray, dt: float, substeps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The arm's trajectory, the spline with the control points ``q`` (``knots``,
    ``knot_velocities``), at every physics step of each control period: (T - 1) * substeps
    positions, velocities and accelerations, each (.., n)."""
    p, v = knots(q), knot_velocities(q, dt)
    out = [hermite(p, v, dt, k, (i + 1) / substeps) for k in range(len(q) - 1) for i in range(substeps)]
    if not out:
        z = np.zeros((0, q.shape[1]))
        return z, z, z
    return tuple(np.array(x) for x in zip(*out))


def _rot_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    from task_compiler.quat import matrix_angle

    return float(np.degrees(matrix_angle(Ra, Rb)))


def replay(
    c: Composed, ro: Rollout, q: np.ndarray, q_start: np.ndarray, targets: np.ndarray, bundle_model: mujoco.MjModel, index: SceneIndex, substeps: int, ref_com: np.ndarray, lead_steps: int = 0
) -> ReplayReport:
    """Drive ``c`` with the arm's joint targets ``q`` (L + T + S, n: the ``lead_steps`` points of
    the lead-in, ``lead_points``, the episode's T, then its S stop points, ``stop_points``) from
    ``q_start`` and the hand's servo targets of the rollout (the fingers held where they start,
    ``Rollout.hold_ctrl``, through the lead-in, its last targets through the stop), from the rollout's start state (the arm at ``q_start``,
    at rest). The lead-in's torques and speeds count with the episode's.
    ``targets``: the root body's target poses (T, 4, 4), whose steps alone are tracked and scored
    (the stop's torques and speeds are measured too); ``index``: the bundle model's
    SceneIndex, whose object body and table geom the composed scene keeps by name. The arm's
    targets follow the spline through the points (``sampled``) at every physics step, its
    velocity fed forward through the servo's damping, as a joint impedance controller does
    (tau = kp (q_d - q) + kv (qd_d - qd): ctrl = q_d + kv/kp qd_d). Each joint's whole torque,
    its servo's and the gravity and velocity compensation's, stays within the arm's effort limit
    (the servo gets what the compensation leaves, as a robot's drive limits the sum); the peak
    torque reported is what the servo asked for plus the compensation."""
    from task_compiler.runtime.reward import ErrorTracker

    m = c.model
    d = mujoco.MjData(m)
    _copy_start(c, d, ro, bundle_model)
    d.qpos[c.arm_qpos] = q_start
    d.ctrl[c.arm_act] = q_start
    fingers = list(ro.hand.hand_actuators)
    d.ctrl[c.hand_act] = ro.hold_ctrl[fingers]
    mujoco.mj_forward(m, d)
    obj = m.body(bundle_model.body(index.object_body).name).id
    tracker = ErrorTracker(ref_com[1:])
    n = len(c.arm_act)
    peaks = np.zeros((2, 2, n))  # (episode, stop) x (velocity, torque)
    over = [0, 0]
    effort = np.array(c.arm.effort)
    gain, bias = m.actuator_gainprm[c.arm_act, 0], m.actuator_biasprm[c.arm_act, :3]
    pe, re, vs, qs, com, full = [], [], [], [d.qpos[c.arm_qpos].copy()], [d.xipos[obj].copy()], [d.qpos.copy()]
    table = m.geom(bundle_model.geom(index.table_geom).name).id
    hand_geoms = {g for g in range(m.ngeom) if is_under(m, int(m.geom_bodyid[g]), c.root_body)}
    pen = 0.0
    lead = -m.actuator_biasprm[c.arm_act, 2] / m.actuator_gainprm[c.arm_act, 0]  # kv / kp [s]
    qd, vd, _ = sampled(np.vstack([q_start[None], q]), substeps * m.opt.timestep, substeps)
    try:
        for k in range(len(q)):
            e = k - lead_steps  # the episode's step (negative: the lead-in)
            part = int(e >= len(targets))  # the lead-in and the episode, or the stop after it
            # the hand's targets held over the control step (the fingers held where they start
            # while the arm leaves rest, its last after the episode while the arm stops), the arm's along the spline
            d.ctrl[c.hand_act] = ro.hold_ctrl[fingers] if e < 0 else ro.ctrl[min(e, len(ro.ctrl) - 1), fingers]
            for i in range(substeps):
                j = k * substeps + i
                d.ctrl[c.arm_act] = qd[j] + lead * vd[j]
                # gravity (and the velocity terms) compensated where MuJoCo's own body gravcomp
                # (a compiler-profile hand's) does not already
                d.qfrc_applied[c.compensated] = d.qfrc_bias[c.compensated] - d.qfrc_gravcomp[c.compensated]
                comp = d.qfrc_applied[c.arm_dof] + d.qfrc_gravcomp[c.arm_dof]  # the compensation's share of each joint's torque
                m.actuator_forcerange[c.arm_act, 0] = -effort - comp
                m.actuator_forcerange[c.arm_act, 1] = effort - comp
                mujoco.mj_step(m, d)
                np.maximum(peaks[part, 0], np.abs(d.qvel[c.arm_dof]), out=peaks[part, 0])
                # the arm's joint torque asked for: its servo's, unclamped, and what compensates the load
                asked = gain * d.ctrl[c.arm_act] + bias[:, 0] + bias[:, 1] * d.actuator_length[c.arm_act] + bias[:, 2] * d.actuator_velocity[c.arm_act]
                tau = asked + comp
                np.maximum(peaks[part, 1], np.abs(tau), out=peaks[part, 1])
                over[part] += bool(np.any(np.abs(tau) > effort))
                pen = max(pen, _penetration(m, d, table, hand_geoms))
            mujoco.mj_kinematics(m, d)  # mj_step leaves the poses of the state before its last step
            qs.append(d.qpos[c.arm_qpos].copy())
            com.append(d.xipos[obj].copy())
            full.append(d.qpos.copy())
            if e < 0 or e >= len(targets):  # the lead-in, the stop: their torques and speeds count, not their tracking
                continue
            R, p = d.xmat[c.root_body].reshape(3, 3), d.xpos[c.root_body]
            pe.append(1000 * float(np.linalg.norm(p - targets[e, :3, 3])))
            re.append(_rot_deg(R, targets[e, :3, :3]))
            vs.append(1000 * float(np.linalg.norm(p - ro.reached[e + 1, :3, 3])))
            if e >= ro.approach_steps:  # TCDM's metric counts the episode, not the approach
                tracker.append(d.xipos[obj].copy())
    finally:
        m.actuator_forcerange[c.arm_act] = np.stack([-effort, effort], axis=1)  # the model as composed
    err, succ = tracker.stats()
    return ReplayReport(
        float(succ),
        float(err),
        max(pe, default=0.0),
        max(re, default=0.0),
        float(np.mean(pe)) if pe else 0.0,
        float(np.mean(re)) if re else 0.0,
        max(vs, default=0.0),
        peaks[0, 0],
        peaks[0, 1],
        over[0] * m.opt.timestep,
        1000 * pen,
        np.array(com),
        np.array(qs),
        np.array(full),
        *((peaks[1, 0], peaks[1, 1], over[1] * m.opt.timestep) if len(q) > lead_steps + len(targets) else ()),
    )


def state_map(c: Composed, bm: mujoco.MjModel, wrist: set[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every joint of the bundle model ``bm`` but the wrist's, by name in the composed scene:
    (composed qpos indices, bundle qpos indices, composed dof indices, bundle dof indices)."""
    from task_compiler.playback.scene import HAND_PREFIX

    m = c.model
    cq, bq, cv, bv = [], [], [], []
    for j in range(bm.njnt):
        name = bm.joint(j).name
        if name in wrist:
            continue
        cj = _find_joint(m, name, HAND_PREFIX)
        if cj is None:
            continue
        nq = {mujoco.mjtJoint.mjJNT_FREE: 7, mujoco.mjtJoint.mjJNT_BALL: 4}.get(bm.jnt_type[j], 1)
        nv = {7: 6, 4: 3}.get(nq, 1)
        cq += range(m.jnt_qposadr[cj], m.jnt_qposadr[cj] + nq)
        bq += range(bm.jnt_qposadr[j], bm.jnt_qposadr[j] + nq)
        cv += range(m.jnt_dofadr[cj], m.jnt_dofadr[cj] + nv)
        bv += range(bm.jnt_dofadr[j], bm.jnt_dofadr[j] + nv)
    return tuple(np.array(x, dtype=int) for x in (cq, bq, cv, bv))


def _copy_start(c: Composed, d: mujoco.MjData, ro: Rollout, bm: mujoco.MjModel) -> None:
    """The rollout's start state in the composed scene: every joint but the wrist's, by name."""
    cq, bq, cv, bv = state_map(c, bm, set(ro.hand.wrist_joints))
    d.qpos[cq] = ro.start_qpos[bq]
    d.qvel[cv] = ro.start_qvel[bv]


def composed_states(c: Composed, ro: Rollout, bm: mujoco.MjModel) -> np.ndarray:
    """(T + 1, nq) the rollout's states (its start and after each step: the fingers, the object)
    in the composed scene's qpos, the arm's part at zero; a rollout without its states holds its
    start throughout."""
    cq, bq, _, _ = state_map(c, bm, set(ro.hand.wrist_joints))
    track = ro.qpos if ro.qpos is not None else ro.start_qpos[None]
    out = np.tile(c.model.qpos0, (len(track), 1))
    out[:, cq] = track[:, bq]
    return out


def _find_joint(m: mujoco.MjModel, name: str, prefix: str) -> int | None:
    for n in (prefix + name, name):
        try:
            return m.joint(n).id
        except KeyError:
            continue
    return None


def _penetration(m: mujoco.MjModel, d: mujoco.MjData, table: int | None, hand: set[int]) -> float:
    """The deepest hand-table contact [m] (0: none)."""
    if table is None:
        return 0.0
    deepest = 0.0
    for i in range(d.ncon):
        con = d.contact[i]
        g1, g2 = int(con.geom1), int(con.geom2)
        if (g1 == table and g2 in hand) or (g2 == table and g1 in hand):
            deepest = max(deepest, -float(con.dist))
    return deepest
