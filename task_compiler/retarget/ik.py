"""Keypoint IK (mink by default; pink or placo: retarget/backends.py): per frame, position tasks on the wrist and mapped keypoints (fingertips
weighted most), posture regularisation towards the previous frame and the rest pose, joint
limits, and collision avoidance between the hand and the table (and the object, for pre-grasps).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from task_compiler.errors import TaskCompilerError
from task_compiler.mjutil import apply_couplings, is_under, joint_couplings, qpos_adr
from task_compiler.retarget.keypoints import KeypointError, KeypointTrajectory, hand_length, to_mano_names
from task_compiler.robots.spec import RobotSpec
from task_compiler.world import TABLE_GEOM

#: iterations in a row without ``RetargetConfig.stall``'s improvement that end a trajectory frame
STALL_PATIENCE = 3
#: Approximate adult hand, flat: wrist to fingertip [m] per MANO finger (anthropometric means).
HUMAN_FINGER_LENGTH = {"thumb": 0.12, "index": 0.175, "middle": 0.185, "ring": 0.175, "pinky": 0.155}


@dataclass(frozen=True)
class RetargetConfig:
    tip_weight: float = 1.0
    #: the wrist and the other keypoints weigh little: a robot hand is not a human's (or another
    #: robot's) scaled, and a wrist held where the human's is keeps its fingertips from the targets
    #: (bench_vs_dex_retargeting.py: synthetic MANO onto Adroit, wrist 1.0 -> 6.1 mm median
    #: fingertip error, 0.05 -> 0.12 mm)
    wrist_weight: float = 0.05
    other_weight: float = 0.01  # knuckle / middle / distal keypoints
    smooth_weight: float = 1e-3  # posture task towards the previous frame
    rest_weight: float = 1e-5  # posture task towards the rest pose
    tolerance: float = 1e-3  # per-fingertip residual that ends a frame's iterations [m]
    max_iters: int = 40
    damping: float = 1e-6
    table: bool = True  # avoid the table top (z < 0)
    clearance: float = 0.0  # minimum hand-object / hand-table distance [m]
    scale: float | None = None  # override the human->robot scale
    max_joint_speed: float = 20.0  # hinge speed limit between frames [rad/s] (fast human fingers)
    max_slide_speed: float = 3.0  # slide speed limit between frames [m/s] (fast human wrist)
    ik: str = "mink"  # IK backend: mink, pink or placo (retarget/backends.py)
    #: a trajectory frame also ends when STALL_PATIENCE iterations in a row improve the summed
    #: fingertip residual by less than this [m] (targets the hand cannot reach), on its best
    #: iterate; None: only tolerance and max_iters
    stall: float | None = 1e-5


@dataclass
class RetargetResult:
    qpos: np.ndarray  # (N, nq) robot joints, robot.joints order
    residuals: np.ndarray  # (N, F) mapped-fingertip residual [m]
    fingers: tuple[str, ...]
    tolerance: float
    seconds: float
    iterations: np.ndarray  # (N,)
    scale: float = 1.0
    extras: dict[str, Any] = field(default_factory=dict)

    @property
    def frames_over(self) -> np.ndarray:
        return np.nonzero(self.residuals.max(axis=1) > 3 * self.tolerance)[0]

    def report(self) -> dict[str, Any]:
        r = self.residuals
        return {
            "frames": int(r.shape[0]),
            "fingers": list(self.fingers),
            "median_m": float(np.median(r)),
            "p95_m": float(np.percentile(r, 95)),
            "max_m": float(r.max()),
            "frames_over_tolerance": [int(i) for i in self.frames_over],
            "tolerance_m": 3 * self.tolerance,
            "frames_per_s": float(r.shape[0] / self.seconds) if self.seconds > 0 else None,
            "scale": self.scale,
            **self.extras,
        }

    def report_line(self) -> str:
        rep = self.report()
        over = rep["frames_over_tolerance"]
        return (
            f"{rep['frames']} frames: fingertip residual median {rep['median_m'] * 1000:.2f} mm, p95 {rep['p95_m'] * 1000:.2f} mm, "
            f"max {rep['max_m'] * 1000:.2f} mm; {len(over)} frame(s) over {rep['tolerance_m'] * 1000:.0f} mm"
            + (f" (first: {over[0]})" if over else "")
            + (f"; {rep['frames_per_s']:.0f} frames/s" if rep["frames_per_s"] else "")
        )


class Retargeter:
    """Retarget keypoints onto ``robot``. ``source``: None for MANO-named input, else the robot
    whose keypoints (its own names) are given. ``obstacles``: callback(spec) adding static
    geoms (an object for pre-grasps) named in ``avoid``."""

    def __init__(self, robot: RobotSpec, source: RobotSpec | None = None, config: RetargetConfig = RetargetConfig(), obstacles=None, avoid: tuple[str, ...] = (), require_all_tips: bool = True):
        import mujoco

        from task_compiler.retarget.backends import make_backend

        self.robot, self.source, self.cfg = robot, source, config
        self.require_all_tips = require_all_tips
        spec = robot.build()
        if config.table:
            spec.worldbody.add_geom(name=TABLE_GEOM, type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.6, 0.6, 0.025], pos=[0, 0, -0.025])
        if obstacles is not None:
            obstacles(spec)
        self.model = spec.compile()
        m = self.model
        self.qadr = qpos_adr(m, robot.joints)
        lo, hi = m.jnt_range[[m.joint(n).id for n in robot.joints]].T
        self.rest = np.array([robot.rest_pose.get(n, float(np.clip(0.0, a, b))) for n, a, b in zip(robot.joints, lo, hi)])
        self.hand_geoms = [g for g in range(m.ngeom) if m.geom_contype[g] and self._in_robot(m.geom_bodyid[g])]
        self.avoid = [m.geom(n).id for n in ((TABLE_GEOM,) if config.table else ()) + tuple(avoid)]
        self.couplings = joint_couplings(m)
        self.ik = make_backend(config.ik, self)
        if avoid and not self.ik.avoids_collisions:
            raise TaskCompilerError(f"--ik {config.ik} cannot keep the hand clear of the object ({avoid[0]}, ...)", fix="retarget pre-grasps with --ik mink (only mink avoids collisions)")
        # MuJoCo's view of the result (distances, FK): the backend's own data where it works on MuJoCo's
        self.data = self.ik.data if self.ik.data is not None else mujoco.MjData(m)
        self.scale = config.scale if config.scale is not None else self._scale()

    def apply_couplings(self, qpos: np.ndarray) -> None:
        """Set every coupled (mimic) joint of a full qpos from its source joint."""
        apply_couplings(self.model, self.couplings, qpos)

    def _sync(self) -> None:
        """Copy the backend's solution into the MuJoCo data (a MuJoCo backend's is the data itself)."""
        import mujoco

        if self.ik.data is None:
            self.data.qpos[self.qadr] = self.ik.q()
            self.apply_couplings(self.data.qpos)
            mujoco.mj_kinematics(self.model, self.data)

    def _in_robot(self, body: int) -> bool:
        return is_under(self.model, body, self.model.body(self.robot.root_body).id)

    def _scale(self) -> float:
        """Human (or source robot) -> robot hand scale about the wrist."""
        import mujoco

        def measured(robot: RobotSpec) -> float:
            if robot.hand_scale is not None:
                return robot.hand_scale
            m = robot.build().compile()
            d = mujoco.MjData(m)
            mujoco.mj_kinematics(m, d)
            return hand_length(robot, m, d) / np.mean([HUMAN_FINGER_LENGTH[f] for f in robot.finger_map])

        target = measured(self.robot)
        return target / (measured(self.source) if self.source is not None else 1.0)

    # -------------------------------------------------------------- targets

    def _plan_targets(self, names: tuple[str, ...]):
        """(input index, robot element, element type, weight, tip finger or None, keypoint name) for every usable keypoint."""
        mano = to_mano_names(names, self.source)
        by_mano = {mano[n]: i for i, n in enumerate(names) if n in mano}
        robot_kp = {k[0]: (k[2], k[1]) for k in self.robot.keypoints}
        plan = []
        if "wrist" in by_mano and "wrist" in robot_kp:
            el, kind = robot_kp["wrist"]
            plan.append((by_mano["wrist"], el, kind, self.cfg.wrist_weight, None, "wrist"))
        missing = []
        for mano_f, robot_f in self.robot.finger_map.items():
            for part in ("knuckle", "middle", "distal", "tip"):
                key = f"{robot_f}_{part}"
                src = by_mano.get(f"{mano_f}_{part}")
                if part == "tip" and src is None:
                    missing.append(f"{mano_f}_tip")
                if src is None or key not in robot_kp:
                    continue
                el, kind = robot_kp[key]
                plan.append((src, el, kind, self.cfg.tip_weight if part == "tip" else self.cfg.other_weight, robot_f if part == "tip" else None, key))
        if missing and (self.require_all_tips or len(missing) == len(self.robot.finger_map)):
            raise KeypointError(
                f"keypoints lack {', '.join(missing)} needed by {self.robot.name}'s finger map",
                fix=f"give {'MANO' if self.source is None else self.source.name} keypoints incl. every mapped fingertip (have: {', '.join(names)})",
            )
        if "wrist" not in by_mano:
            if self.scale != 1.0:
                raise KeypointError("keypoints lack 'wrist'", fix="give the wrist keypoint: the scale is applied about it")
            return plan, None
        return plan, by_mano["wrist"]

    def _setup_tasks(self, plan):
        self.ik.setup([(name, el, kind) for _, el, kind, _, _, name in plan], np.array([p[3] for p in plan]))
        self.src_index = np.array([src for src, *_ in plan])
        self.tip_rows = np.array([i for i, p in enumerate(plan) if p[4] is not None])
        self.tip_fingers = [p[4] for p in plan if p[4] is not None]
        self.tip_sites = [(p[1], p[2]) for p in plan if p[4] is not None]
        self.plan = plan

    # -------------------------------------------------------------- solving

    def _solve(self, targets: np.ndarray, q_prev: np.ndarray, stall: float | None = None) -> tuple[np.ndarray, np.ndarray, int]:
        """Iterate towards the targets. ``stall``: also end once ``STALL_PATIENCE`` iterations in a
        row improved the summed fingertip residual by less than it [m], keeping the best iterate."""
        pts = targets[self.src_index]
        tip_targets = pts[self.tip_rows]
        it, res, best, since = 0, None, (np.inf, None, None), 0
        for it in range(1, self.cfg.max_iters + 1):  # noqa: B007 - the count is returned
            moved = self.ik.step(pts, q_prev)
            res = np.linalg.norm(self.ik.positions()[self.tip_rows] - tip_targets, axis=1)
            if res.max() <= self.cfg.tolerance or moved < 1e-7:
                break
            if stall is not None:
                if res.sum() < best[0] - stall:
                    best, since = (res.sum(), self.ik.q(), res), 0
                else:
                    since += 1
                if since >= STALL_PATIENCE:
                    if best[1] is not None and best[0] < res.sum():
                        self.ik.set_q(best[1])
                        res = best[2]
                    break
        return self.ik.q(), res, it

    def prepare(self, keypoints: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
        """Set the IK's tasks up for keypoints with these ``names`` (the robot elements they map to,
        their weights, the fingertip rows) and return the keypoints (..., K, 3) scaled to the
        robot's hand about the wrist: what ``trajectory`` and ``pregrasp`` then track."""
        plan, wrist = self._plan_targets(tuple(names))
        self._setup_tasks(plan)
        return self._scaled(np.asarray(keypoints, dtype=float), wrist)

    def tip_targets(self, scaled: np.ndarray) -> np.ndarray:
        """The fingertip targets (T, 3) among ``prepare``'s scaled keypoints (K, 3)."""
        return scaled[self.src_index][self.tip_rows]

    def _scaled(self, kp: np.ndarray, wrist: int | None) -> np.ndarray:
        if wrist is None or self.scale == 1.0:
            return kp
        w = kp[..., wrist : wrist + 1, :]
        return w + self.scale * (kp - w)

    def trajectory(self, traj: KeypointTrajectory, q0: np.ndarray | None = None, progress: bool = False) -> RetargetResult:
        """Retarget every frame, warm-starting each from the last."""
        from task_compiler.progress import bar

        kp = self.prepare(traj.keypoints, traj.names)
        q = self.rest.copy() if q0 is None else np.asarray(q0, dtype=float).copy()
        self.ik.set_q(q)
        n = len(traj)
        first_free = q0 is None  # without a start pose, frame 0 may move as far as it needs
        out, res, iters = np.zeros((n, len(self.qadr))), np.zeros((n, len(self.tip_sites))), np.zeros(n, dtype=int)
        t0 = time.perf_counter()
        frames = bar(range(n), desc=f"retarget -> {self.robot.name}", total=n) if progress else range(n)
        for i in frames:
            self.ik.start_frame(q, np.inf if (i == 0 and first_free) else 1.0 / traj.fps)
            q, res[i], iters[i] = self._solve(kp[i], q, self.cfg.stall)
            out[i] = q
        self.ik.start_frame(q, np.inf)
        secs = time.perf_counter() - t0
        self._sync()
        extras = {"ik": self.ik.name}
        if self.cfg.table and not self.ik.avoids_collisions:
            extras["table_clearance_min_m"] = self._table_clearance(out)
        return RetargetResult(out, res, tuple(self.tip_fingers), self.cfg.tolerance, secs, iters, self.scale, extras)

    def _table_clearance(self, qs: np.ndarray) -> float:
        """The smallest hand-table distance over the frames [m] (for a backend that does not avoid the table)."""
        import mujoco

        table = self.model.geom(TABLE_GEOM).id
        best = np.inf
        for q in qs:
            self.data.qpos[self.qadr] = q
            self.apply_couplings(self.data.qpos)
            mujoco.mj_kinematics(self.model, self.data)
            best = min(best, min(table_gap(self.model, self.data, h, table) for h in self.hand_geoms))
        return float(best)

    def pregrasp(self, keypoints: np.ndarray, names: tuple[str, ...], q0: np.ndarray | None = None, restarts: int = 1) -> RetargetResult:
        """One configuration from target keypoints (K, 3), keeping ``config.clearance`` from the
        avoided geoms; iterated longer than a trajectory frame."""
        import mujoco

        traj = KeypointTrajectory(np.asarray(keypoints, dtype=float)[None], tuple(names), 1.0)
        kp = self.prepare(traj.keypoints, traj.names)[0]
        q = self.rest.copy() if q0 is None else np.asarray(q0, dtype=float).copy()
        self.ik.set_q(q)
        t0 = time.perf_counter()
        total = 0
        for _ in range(max(1, restarts)):
            q, res, it = self._solve(kp, q)
            total += it
        self._sync()
        mujoco.mj_forward(self.model, self.data)
        clear = self.min_distance()
        return RetargetResult(q[None], res[None], tuple(self.tip_fingers), self.cfg.tolerance, time.perf_counter() - t0, np.array([total]), self.scale, {"min_clearance_m": clear})

    def min_distance(self) -> float:
        """Smallest hand-to-avoided-geom signed distance at the current configuration [m]; the table
        by its top face (``table_gap``: continuous where mj_geomDistance jumps in deep penetration)."""
        import mujoco

        if not self.avoid:
            return float("inf")
        ft, m, d = np.zeros(6), self.model, self.data
        table = m.geom(TABLE_GEOM).id if self.cfg.table else -1
        return float(min(table_gap(m, d, h, a) if a == table else mujoco.mj_geomDistance(m, d, h, a, 0.1, ft) for h in self.hand_geoms for a in self.avoid))


def fk_keypoints(robot: RobotSpec, qpos: np.ndarray) -> tuple[np.ndarray, tuple[str, ...]]:
    """Forward kinematics: (N, nq) joint values -> (N, K, 3) keypoints with the robot's names."""
    import mujoco

    from task_compiler.retarget.keypoints import robot_keypoint_positions

    m = robot.build().compile()
    d = mujoco.MjData(m)
    adr = qpos_adr(m, robot.joints)
    couplings = joint_couplings(m)  # mimic joints follow their source
    q = np.atleast_2d(qpos)
    if q.shape[1] != len(adr):
        raise TaskCompilerError(f"joint values have {q.shape[1]} columns, robot '{robot.name}' has {len(adr)} joints", fix="give values in robot.joints order")
    out = np.zeros((len(q), len(robot.keypoints), 3))
    for i, qi in enumerate(q):
        d.qpos[adr] = qi
        apply_couplings(m, couplings, d.qpos)
        mujoco.mj_kinematics(m, d)
        out[i] = robot_keypoint_positions(robot, m, d)
    return out, tuple(k[0] for k in robot.keypoints)


def table_gap(m, d, geom: int, table: int) -> float:
    """Signed height of a geom's lowest point above the table's top face [m] (negative: below it),
    from the geom's pose (``mj_kinematics``). MuJoCo's capsule-box distance jumps where a deep
    penetration changes contact feature (measured: -10.0 -> -21.1 mm under a 5e-5 rad move of
    Adroit's ARTy), which stalls a finite-difference refine; this is continuous (the table top is
    a half-space over the hand's reach). Planes, height fields and SDFs: mj_geomDistance."""
    import mujoco

    t = mujoco.mjtGeom
    kind, size, r = int(m.geom_type[geom]), m.geom_size[geom], d.geom_xmat[geom].reshape(3, 3)[2]  # r: world z of the geom's axes
    top = d.geom_xpos[table][2] + m.geom_size[table][2]
    z = d.geom_xpos[geom][2]
    if kind == t.mjGEOM_SPHERE:
        low = z - size[0]
    elif kind == t.mjGEOM_CAPSULE:
        low = z - abs(r[2]) * size[1] - size[0]
    elif kind == t.mjGEOM_CYLINDER:
        low = z - abs(r[2]) * size[1] - size[0] * np.sqrt(max(0.0, 1.0 - r[2] ** 2))
    elif kind == t.mjGEOM_BOX:
        low = z - float(np.abs(r) @ size)
    elif kind == t.mjGEOM_ELLIPSOID:
        low = z - float(np.linalg.norm(r * size))
    elif kind == t.mjGEOM_MESH:
        mid = m.geom_dataid[geom]
        verts = m.mesh_vert[m.mesh_vertadr[mid] : m.mesh_vertadr[mid] + m.mesh_vertnum[mid]]
        low = z + float((verts @ r).min())
    else:
        return float(mujoco.mj_geomDistance(m, d, geom, table, 0.1, np.zeros(6)))
    return float(low - top)
