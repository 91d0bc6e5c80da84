"""The hand root's pose track solved into arm joint trajectories, and the arm's base placed.

mink on the arm's MuJoCo model, not pink or placo on its URDF: the model is the one the replay
simulates (MuJoCo's import of the same URDF), so the IK's forward kinematics and the replay's
agree to the last digit, and mink's limits are the ones we need. Each control step is a
differential-IK solve from the previous step's solution (continuous by construction: no branch
can flip between frames) with the joints' position ranges (a margin kept) and ``VELOCITY_SHARE``
of their velocity limits over the control period as hard limits, and a small posture cost toward the start
posture that takes up the Panda's redundancy. The first frame is solved from a start posture (the
arm's ready one, or one on another branch of its IK, ``ArmSpec.branches``) without the velocity
limit: the robot moves there before the playback starts.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from task_compiler.constants import ACCEL_SHARE, VELOCITY_SHARE
from task_compiler.playback.arms import ArmSpec, start_postures
from task_compiler.playback.replay import control_points, sampled
from task_compiler.playback.scene import MOUNT_SITE, Base

#: the position margin kept from each joint's range [rad]
JOINT_MARGIN = 0.05
ITERS = 10  # solves per control step
#: the share of each joint's torque limit that holding the hand up may take at a chosen base
GRAVITY_SHARE = 0.6
START_ITERS = 400


@dataclass
class Solved:
    q: np.ndarray  # (T, n) joint positions at each frame
    pos_err: np.ndarray  # (T,) [m] the mount site's distance from its target
    rot_err: np.ndarray  # (T,) [rad]
    margin: float  # the smallest distance from a joint's range [rad]

    @property
    def worst(self) -> tuple[float, float]:
        return float(self.pos_err.max()), float(self.rot_err.max())


def _se3(T: np.ndarray):
    import mink

    return mink.SE3.from_matrix(T)


def _errors(model: mujoco.MjModel, data: mujoco.MjData, site: int, T: np.ndarray) -> tuple[float, float]:
    from task_compiler.quat import matrix_angle

    dp = float(np.linalg.norm(data.site_xpos[site] - T[:3, 3]))
    return dp, matrix_angle(data.site_xmat[site].reshape(3, 3), T[:3, :3])


def solve_track(model: mujoco.MjModel, arm: ArmSpec, base: Base, targets: np.ndarray, dt: float, q0: np.ndarray | None = None, iters: int = ITERS) -> Solved:
    """Joint positions for each world pose in ``targets`` (T, 4, 4) of the mount site, the arm's
    base at ``base``; ``dt``: the control period (the velocity limit's horizon)."""
    import mink

    Tb_inv = np.linalg.inv(base.matrix())
    local = np.einsum("ij,tjk->tik", Tb_inv, targets)
    start = np.array(arm.ready if q0 is None else q0, dtype=float)
    conf = mink.Configuration(model)
    conf.update(start)
    frame = mink.FrameTask(MOUNT_SITE, "site", position_cost=1.0, orientation_cost=0.5, lm_damping=1e-3)
    posture = mink.PostureTask(model, cost=1e-3)
    posture.set_target(start)
    limits_pos = [mink.ConfigurationLimit(model, gain=0.5, min_distance_from_limits=JOINT_MARGIN)]
    vel = mink.VelocityLimit(model, {j: VELOCITY_SHARE * v for j, v in zip(arm.joints, arm.velocity)})
    site = model.site(MOUNT_SITE).id
    qs, pe, re = [], [], []
    for t, T in enumerate(local):
        frame.set_target(_se3(T))
        if t == 0:
            n, step, limits = START_ITERS, 0.05, limits_pos
        else:
            n, step, limits = iters, dt / iters, limits_pos + [vel]
        for _ in range(n):
            try:
                v = mink.solve_ik(conf, [frame, posture], step, "daqp", damping=1e-6, limits=limits)
            except mink.NoSolutionFound:
                v = mink.solve_ik(conf, [frame, posture], step, "daqp", damping=1e-3, limits=limits_pos)
            conf.integrate_inplace(v, step)
        e = _errors(model, conf.data, site, T)
        qs.append(conf.q.copy())
        pe.append(e[0])
        re.append(e[1])
    q = np.array(qs)
    rng = model.jnt_range[: len(arm.joints)]
    margin = float(np.min(np.minimum(q - rng[:, 0], rng[:, 1] - q)))
    return Solved(q, np.array(pe), np.array(re), margin)


def place_base(
    model: mujoco.MjModel, arm: ArmSpec, targets: np.ndarray, mount: np.ndarray, dt: float, candidates: list[Base] | None = None, contacts=None
) -> tuple[Base, tuple[float, ...], list[dict]]:
    """The base placement and start posture from which the whole track is reached with the most
    joint margin: each candidate base solves the whole track at the control rate, as the replay
    runs it, from each of the arm's start postures (``start_postures``: one per IK branch; a track
    sub-sampled under a velocity limit averaged over its longer steps reaches where the full one
    lags: docs/playback.md); of
    those that reach every frame (below 1 mm and 1 degree) with no arm link touching the table or
    the hand (``contacts(base, postures)`` counts them), the one ``choose`` ranks first (the
    torque of moving the hand along the track, ``torque_demand``, first). Returns the base, the
    start posture and every try's figures."""
    cands = candidates or default_candidates(targets, mount)
    postures = start_postures(arm)
    rows = []
    for b in cands:
        for branch, q0 in enumerate(postures):
            s = solve_track(model, arm, b, targets, dt, q0=np.array(q0))
            pe, re = s.worst
            speed = float(np.abs(np.diff(s.q, axis=0)).max() / dt) if len(s.q) > 1 else 0.0
            rows.append(
                {
                    "base": b.as_list(),
                    "branch": branch,
                    "pos_err_mm": 1000 * pe,
                    "rot_err_deg": float(np.degrees(re)),
                    "margin_rad": s.margin,
                    "peak_speed_rad_s": speed,
                    "gravity_torque_of_limit": gravity_torque(model, arm, s.q),
                    "torque_of_limit": torque_demand(model, arm, s.q, dt),
                    "arm_contacts": contacts(b, s.q) if contacts is not None else 0,
                }
            )
    best = choose(rows)
    return Base(*best["base"]), postures[best["branch"]], rows


def reaches(row: dict) -> bool:
    """A base search row whose track is reached at every frame (below 1 mm and 1 degree)."""
    return row["pos_err_mm"] < 1.0 and row["rot_err_deg"] < 1.0


def reaches_clear(row: dict) -> bool:
    """A base search row that reaches every frame with no arm link in contact."""
    return reaches(row) and row["arm_contacts"] == 0


def choose(rows: list[dict]) -> dict:
    """``place_base``'s pick among its rows: of those that reach every frame with no arm link in
    contact (from the ready posture's branch where one is), the one that moves the hand within
    every joint's torque (else the least over it), then holds it up within ``GRAVITY_SHARE``, then
    with the most joint margin, then the slowest joints. Where none does: the one with the fewest
    postures in contact, then the least error (an arm that lags its track rather than one that
    runs through the hand or the object)."""
    return ranked(rows)[0]


def ranked(rows: list[dict]) -> list[dict]:
    """``choose``'s order: the rows that reach clear (from the ready posture's branch where one
    does), best first; where none does, every row, best first."""
    ok = [r for r in rows if reaches_clear(r)]
    ok = [r for r in ok if r["branch"] == 0] or ok  # another branch only where it clears what the first cannot

    def rank(r: dict) -> tuple:
        over = round(max(r["torque_of_limit"], 1.0), 1)
        return (over <= 1.0, -over, r["gravity_torque_of_limit"] < GRAVITY_SHARE, round(r["margin_rad"], 2), -r["peak_speed_rad_s"])

    def error(r: dict) -> float:
        return r["pos_err_mm"] + 10 * r["rot_err_deg"]

    if ok:
        return sorted(ok, key=rank, reverse=True)
    return sorted(rows, key=lambda r: (r["arm_contacts"], error(r)))


def gravity_torque(model: mujoco.MjModel, arm: ArmSpec, q: np.ndarray) -> float:
    """The largest share of a joint's torque limit that gravity takes over the postures ``q``
    (the model carries the hand's mass: ``arm_ik_model``'s load)."""
    d = mujoco.MjData(model)
    worst = 0.0
    eff = np.array(arm.effort)
    for qi in q:
        d.qpos[: len(qi)] = qi
        d.qvel[:] = 0.0
        mujoco.mj_forward(model, d)
        worst = max(worst, float(np.max(np.abs(d.qfrc_bias[: len(qi)]) / eff)))
    return worst


def playback_points(model: mujoco.MjModel, arm: ArmSpec, q: np.ndarray, dt: float) -> tuple[np.ndarray, int, int]:
    """The control points the arm plays for the IK's frames ``q`` (``replay.control_points``):
    the lead-in from rest, the frames, and the stop within ``ACCEL_SHARE`` of ``arm``'s torques
    and accelerations, clear of ``JOINT_MARGIN``; ``model`` the arm with the hand
    (``arm_ik_model``). Returns the points, L and S."""
    return control_points(model, np.array(arm.effort), q, dt, ACCEL_SHARE, JOINT_MARGIN, arm.acceleration)


def torque_demand(model: mujoco.MjModel, arm: ArmSpec, q: np.ndarray, dt: float, per_step: int = 4) -> float:
    """The largest share of a joint's torque limit that moving along ``q`` (T, n), a frame each
    ``dt``, takes: the arm's inverse dynamics (gravity, inertia and Coriolis, the hand carried as
    ``arm_ik_model``'s load) along the spline the replay runs through the frames, with the
    lead-in before them and the stop after them (``playback_points``), ``per_step`` points per
    control step. No contact is counted."""
    if len(q) < 2:
        return gravity_torque(model, arm, q)
    eff = np.array(arm.effort)
    pos, vel, acc = sampled(playback_points(model, arm, q, dt)[0], dt, per_step)
    d = mujoco.MjData(model)
    n = len(eff)
    worst = 0.0
    for p, v, a in zip(pos, vel, acc, strict=True):
        d.qpos[:n], d.qvel[:n], d.qacc[:n] = p, v, a
        mujoco.mj_inverse(model, d)
        worst = max(worst, float(np.max(np.abs(d.qfrc_inverse[:n]) / eff)))
    return worst


def default_candidates(targets: np.ndarray, mount: np.ndarray) -> list[Base]:
    """Bases bolted to the table top (z = 0) on rings around the track's centre, 0.45, 0.6 and
    0.75 m from it every 30 degrees, each turned to face the centre."""
    centre = targets[:, :3, 3].mean(axis=0)
    out = []
    for r in (0.45, 0.6, 0.75):
        for k in range(12):
            th = 2 * np.pi * k / 12
            out.append(Base(float(centre[0] + r * np.cos(th)), float(centre[1] + r * np.sin(th)), 0.0, float(th + np.pi)))
    return out
