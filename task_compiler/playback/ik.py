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

from task_compiler.playback.arms import ArmSpec, start_postures
from task_compiler.playback.scene import MOUNT_SITE, Base

#: the position margin kept from each joint's range [rad]
JOINT_MARGIN = 0.05
#: the share of each joint's velocity limit a step between two frames may take: the spline the
#: replay (and a robot's trajectory controller) runs through the frames overshoots a step's
#: speed where its neighbours are slower (1.5x where both are at rest; with the steps at the full
#: limit a UR5 track's spline ran at 1.27x, at 0.75 within it: docs/playback.md)
VELOCITY_SHARE = 0.75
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
    model: mujoco.MjModel, arm: ArmSpec, targets: np.ndarray, mount: np.ndarray, dt: float, candidates: list[Base] | None = None, every: int = 4, contacts=None
) -> tuple[Base, tuple[float, ...], list[dict]]:
    """The base placement and start posture from which the whole track is reached with the most
    joint margin: each candidate base solves every ``every``-th frame (the velocity limit scaled
    to match) from each of the arm's start postures (``start_postures``: one per IK branch); of
    those that reach every frame (below 1 mm and 1 degree) with no arm link touching the table or
    the hand (``contacts(base, postures)`` counts them), from the ready posture where one is (else
    from another), the one that holds the hand up within
    ``GRAVITY_SHARE`` of each joint's torque, then with the largest joint margin, then the
    slowest joints, wins. Where none does: of those that reach every frame, the one with the
    fewest such postures, else the smallest error. Returns the base, the start posture and every
    try's figures."""
    cands = candidates or default_candidates(targets, mount)
    postures = start_postures(arm)
    sub = targets[::every]
    rows = []
    for b in cands:
        for branch, q0 in enumerate(postures):
            s = solve_track(model, arm, b, sub, dt * every, q0=np.array(q0), iters=6)
            pe, re = s.worst
            speed = float(np.abs(np.diff(s.q, axis=0)).max() / (dt * every)) if len(s.q) > 1 else 0.0
            rows.append(
                {
                    "base": b.as_list(),
                    "branch": branch,
                    "pos_err_mm": 1000 * pe,
                    "rot_err_deg": float(np.degrees(re)),
                    "margin_rad": s.margin,
                    "peak_speed_rad_s": speed,
                    "gravity_torque_of_limit": gravity_torque(model, arm, s.q),
                    "arm_contacts": contacts(b, s.q) if contacts is not None else 0,
                }
            )
    reach = [r for r in rows if r["pos_err_mm"] < 1.0 and r["rot_err_deg"] < 1.0]
    ok = [r for r in reach if r["arm_contacts"] == 0]
    # the ready posture's branch first: another branch only where it clears what the first cannot
    ok = [r for r in ok if r["branch"] == 0] or ok
    # holding the hand up within 60 % of every joint's torque first, then the most joint margin,
    # then the slowest joints (the smallest accelerations follow)
    if ok:
        best = max(ok, key=lambda r: (r["gravity_torque_of_limit"] < GRAVITY_SHARE, round(r["margin_rad"], 2), -r["peak_speed_rad_s"]))
    elif reach:
        best = min(reach, key=lambda r: (r["arm_contacts"], -round(r["margin_rad"], 2)))
    else:
        best = min(rows, key=lambda r: r["pos_err_mm"] + 10 * r["rot_err_deg"])
    return Base(*best["base"]), postures[best["branch"]], rows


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
