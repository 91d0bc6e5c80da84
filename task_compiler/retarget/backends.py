"""IK backends for the keypoint retargeter: mink (on the MuJoCo model), pink and placo (both over
pinocchio, on the robot's kinematic URDF: robots/kinematic_urdf.py).

Each solves the same problem per iteration, in the same units (a task of cost c weighs
c^2 * |error|^2 in every backend; placo's weights are those squares):

- the mapped keypoints' positions, fingertips at ``tip_weight``, the wrist at ``wrist_weight``,
  the rest at ``other_weight`` (one stacked position task);
- posture towards the previous frame (``smooth_weight``) and the rest pose (``rest_weight``);
- Tikhonov damping ``damping``;
- hard limits: the joint ranges (mink's and pink's configuration limit at gain 0.95; placo's own
  joint limits), the per-frame joint speed bound ``max_joint_speed`` / ``max_slide_speed``;
- hard equalities: joint couplings (URDF mimic joints: q = multiplier * q_source + offset).

Only mink avoids collisions (``mink.CollisionAvoidanceLimit`` against the table and the object):
pink and placo have no collision model here, so they retarget keypoint trajectories without
the table (the report gives the hand-table distance they reached) and refuse pre-grasps, which
must keep clear of the object.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from task_compiler.errors import TaskCompilerError

BACKENDS = ("mink", "pink", "placo")
#: the configuration limit's gain in mink and pink: a step covers at most 95 % of the way to a limit
LIMIT_GAIN = 0.95


class IkBackend(Protocol):
    """One keypoint IK solver. q vectors are in ``robot.joints`` order."""

    name: str
    avoids_collisions: bool
    data: object | None  # its MjData where it solves on the MuJoCo model, else None

    def setup(self, points: list[tuple[str, str, str]], weights: np.ndarray) -> None:
        """The tracked points: (keypoint name, element, "site" | "body" | "geom"), and their costs."""

    def set_q(self, q: np.ndarray) -> None: ...

    def q(self) -> np.ndarray: ...

    def positions(self) -> np.ndarray:
        """(K, 3) the tracked points at the current q."""

    def start_frame(self, q_prev: np.ndarray, frame_dt: float) -> None:
        """Bound this frame's motion from q_prev: |q - q_prev| <= v_max * frame_dt (inf: free)."""

    def step(self, targets: np.ndarray, q_prev: np.ndarray) -> float:
        """One QP step towards (K, 3) targets, posture towards q_prev and the rest pose; applied.
        Returns the step's norm."""


def make_backend(name: str, retargeter) -> IkBackend:
    """The backend ``name`` for a Retargeter (its robot, config, MuJoCo model, rest pose, limits)."""
    if name == "mink":
        return MinkIk(retargeter)
    if name not in BACKENDS:
        raise TaskCompilerError(f"IK backend '{name}' unknown", fix=f"--ik {' | '.join(BACKENDS)}")
    try:
        if name == "pink":
            import pink  # noqa: F401
            import pinocchio  # noqa: F401
        else:
            import placo  # noqa: F401
    except ImportError:
        raise TaskCompilerError(f"--ik {name} needs {'pin-pink' if name == 'pink' else 'placo'}", fix="pip install 'task-compiler[ik]' (pin-pink and placo)") from None
    return PinkIk(retargeter) if name == "pink" else PlacoIk(retargeter)


def _speed_limits(rt) -> np.ndarray:
    import mujoco

    m = rt.model
    return np.array([rt.cfg.max_slide_speed if m.jnt_type[m.joint(n).id] == mujoco.mjtJoint.mjJNT_SLIDE else rt.cfg.max_joint_speed for n in rt.robot.joints])


# ----------------------------------------------------------------------------------------- mink


class MinkIk:
    """mink on the MuJoCo model: the reference backend, and the one that avoids collisions."""

    name = "mink"
    avoids_collisions = True

    def __init__(self, rt):
        import mink

        from task_compiler.mjutil import dof_adr
        from task_compiler.retarget.tasks import FrameStepLimit, JointCouplingTask

        m, cfg = rt.model, rt.cfg
        self._mink, self.cfg, self.model = mink, cfg, m
        self.conf = mink.Configuration(m)
        self.data = self.conf.data
        self.qadr = rt.qadr
        self.step_limit = FrameStepLimit(m, self.qadr, dof_adr(m, rt.robot.joints), _speed_limits(rt))
        self.limits = [mink.ConfigurationLimit(m, gain=LIMIT_GAIN), self.step_limit]
        if rt.avoid and rt.hand_geoms:
            self.limits.append(mink.CollisionAvoidanceLimit(m, [(rt.hand_geoms, rt.avoid)], minimum_distance_from_collisions=cfg.clearance, collision_detection_distance=max(0.02, 2 * cfg.clearance)))
        self.constraints = [JointCouplingTask(m, rt.couplings)] if rt.couplings else []
        self.posture_prev = mink.PostureTask(m, cost=cfg.smooth_weight)
        self.posture_rest = mink.PostureTask(m, cost=cfg.rest_weight)
        q = self.data.qpos.copy()
        q[self.qadr] = rt.rest
        rt.apply_couplings(q)
        self.posture_rest.set_target(q)
        self._apply_couplings = rt.apply_couplings

    def setup(self, points, weights) -> None:
        from task_compiler.retarget.tasks import KeypointsTask

        self.points = KeypointsTask(self.model, [(el, kind) for _, el, kind in points], weights)

    def set_q(self, q) -> None:
        self.data.qpos[self.qadr] = q
        self._apply_couplings(self.data.qpos)
        self.conf.update()

    def q(self) -> np.ndarray:
        return self.data.qpos[self.qadr].copy()

    def positions(self) -> np.ndarray:
        return self.points.positions(self.data)

    def start_frame(self, q_prev, frame_dt) -> None:
        self.step_limit.start_frame(q_prev, frame_dt)

    def step(self, targets, q_prev) -> float:
        mink = self._mink
        self.points.set_targets(targets)
        full = self.data.qpos.copy()
        full[self.qadr] = q_prev
        self._apply_couplings(full)
        self.posture_prev.set_target(full)
        tasks = [self.points, self.posture_prev, self.posture_rest]
        try:
            v = mink.solve_ik(self.conf, tasks, 1.0, "daqp", damping=self.cfg.damping, limits=self.limits, constraints=self.constraints)
        except mink.NoSolutionFound:  # infeasible limits (e.g. deep in a collision): damped, unconstrained step
            v = mink.solve_ik(self.conf, tasks, 1.0, "daqp", damping=1e-3, limits=self.limits[:1], constraints=self.constraints)
        self.conf.integrate_inplace(v, 1.0)
        return float(np.linalg.norm(v))


# ----------------------------------------------------------------------------------------- pink


class PinkIk:
    """pink over pinocchio, on the robot's kinematic URDF."""

    name = "pink"
    avoids_collisions = False
    data = None

    def __init__(self, rt):
        import pink
        import pinocchio as pin

        from task_compiler.robots.kinematic_urdf import kinematic_urdf

        self.cfg, self.pin, self.pink = rt.cfg, pin, pink
        self.urdf = kinematic_urdf(rt.robot)
        self.model = pin.buildModelFromXML(self.urdf.text)
        self.pdata = self.model.createData()
        mdl = self.model
        self.iq = np.array([mdl.joints[mdl.getJointId(n)].idx_q for n in rt.robot.joints])
        self.iv = np.array([mdl.joints[mdl.getJointId(n)].idx_v for n in rt.robot.joints])
        self.couplings = [(mdl.joints[mdl.getJointId(a)].idx_q, mdl.joints[mdl.getJointId(b)].idx_q, mult, off) for a, b, mult, off in self.urdf.couplings]
        self.v_max = _speed_limits(rt)
        q0 = pin.neutral(mdl)
        q0[self.iq] = rt.rest
        self._couple(q0)
        self.conf = pink.Configuration(mdl, self.pdata, q0)
        self.posture_prev = pink.tasks.PostureTask(cost=self.cfg.smooth_weight)
        self.posture_rest = pink.tasks.PostureTask(cost=self.cfg.rest_weight)
        self.posture_rest.set_target(q0)
        self.config_limit = pink.limits.ConfigurationLimit(mdl, config_limit_gain=LIMIT_GAIN)
        self.step_bound: tuple[np.ndarray, float] | None = None
        self.constraints = [_pink_coupling_task(pink, mdl, self.couplings)] if self.couplings else []

    def _couple(self, q: np.ndarray) -> None:
        for a, b, mult, off in self.couplings:
            q[a] = mult * q[b] + off

    def setup(self, points, weights) -> None:
        self.frame_ids = [self.model.getFrameId(self.urdf.frames[name]) for name, _, _ in points]
        self.points = _pink_points_task(self.pink, self.pin, self.model, self.frame_ids, weights)

    def set_q(self, q) -> None:
        full = self.conf.q.copy()
        full[self.iq] = q
        self._couple(full)
        self.conf = self.pink.Configuration(self.model, self.pdata, full)

    def q(self) -> np.ndarray:
        return self.conf.q[self.iq].copy()

    def positions(self) -> np.ndarray:
        return np.array([self.conf.data.oMf[f].translation for f in self.frame_ids])

    def start_frame(self, q_prev, frame_dt) -> None:
        self.step_bound = None if not np.isfinite(frame_dt) else (np.asarray(q_prev, float).copy(), float(frame_dt))

    def step(self, targets, q_prev) -> float:
        pink = self.pink
        self.points.targets[:] = targets
        full = self.conf.q.copy()
        full[self.iq] = q_prev
        self._couple(full)
        self.posture_prev.set_target(full)
        limits = [self.config_limit]
        if self.step_bound is not None:
            limits.append(_PinkStepLimit(self.model.nv, self.iv, self.iq, self.v_max, *self.step_bound))
        tasks = [self.points, self.posture_prev, self.posture_rest]
        v = pink.solve_ik(self.conf, tasks, 1.0, "daqp", damping=self.cfg.damping, limits=limits, constraints=self.constraints, safety_break=False)
        self.conf.integrate_inplace(v, 1.0)
        return float(np.linalg.norm(v))


def _pink_points_task(pink, pin, model, frame_ids, weights):
    class PinkPoints(pink.tasks.Task):
        """Stacked position targets for K frames (pink's twin of retarget/tasks.KeypointsTask)."""

        def __init__(self):
            super().__init__(cost=np.repeat(np.asarray(weights, float), 3))
            self.targets = np.zeros((len(frame_ids), 3))

        def compute_error(self, configuration) -> np.ndarray:
            return np.concatenate([configuration.data.oMf[f].translation for f in frame_ids]) - self.targets.ravel()

        def compute_jacobian(self, configuration) -> np.ndarray:
            return np.vstack([pin.getFrameJacobian(model, configuration.data, f, pin.LOCAL_WORLD_ALIGNED)[:3] for f in frame_ids])

        def __repr__(self) -> str:
            return f"PinkPoints({len(frame_ids)} frames)"

    return PinkPoints()


def _pink_coupling_task(pink, model, couplings):
    """q[a] - mult * q[b] - off = 0 for every coupling, as a pink task (used as a hard constraint);
    revolute and prismatic joints only, so q and v indices coincide with the joints' own."""
    J = np.zeros((len(couplings), model.nv))
    for row, (a, b, mult, _) in enumerate(couplings):
        J[row, a], J[row, b] = 1.0, -mult  # nq == nv here: hinges and slides only

    class Couplings(pink.tasks.Task):
        def __init__(self):
            super().__init__(cost=1.0)

        def compute_error(self, configuration) -> np.ndarray:
            q = configuration.q
            return np.array([q[a] - mult * q[b] - off for a, b, mult, off in couplings])

        def compute_jacobian(self, configuration) -> np.ndarray:
            return J

        def __repr__(self) -> str:
            return f"Couplings({len(couplings)})"

    return Couplings()


class _PinkStepLimit:
    """The per-frame joint speed bound, as a pink limit: |q + dq - q_prev| <= v_max * frame_dt."""

    def __init__(self, nv, iv, iq, v_max, q_prev, frame_dt):
        self.iq, self.step, self.q_prev = iq, v_max * frame_dt, q_prev
        n = len(iv)
        self.G = np.zeros((2 * n, nv))
        self.G[np.arange(n), iv] = 1.0
        self.G[n + np.arange(n), iv] = -1.0

    def compute_qp_inequalities(self, configuration, dt):
        moved = configuration.q[self.iq] - self.q_prev
        return self.G, np.maximum(np.concatenate([self.step - moved, self.step + moved]), 0.0)


# ---------------------------------------------------------------------------------------- placo


class PlacoIk:
    """placo on the robot's kinematic URDF (its floating base masked: our wrist is in the URDF)."""

    name = "placo"
    avoids_collisions = False
    data = None

    def __init__(self, rt):
        import placo

        from task_compiler.robots.kinematic_urdf import kinematic_urdf

        self.cfg = rt.cfg
        self.urdf = kinematic_urdf(rt.robot)
        self.couplings = self.urdf.couplings
        self.robot = placo.RobotWrapper("", placo.Flags.ignore_collisions, self.urdf.text)
        self.joints = list(rt.robot.joints)
        self.limits = self.urdf.limits
        self.v_max = dict(zip(self.joints, _speed_limits(rt)))
        self.solver = placo.KinematicsSolver(self.robot)
        self.solver.mask_fbase(True)
        self.solver.enable_joint_limits(True)
        self.solver.enable_velocity_limits(False)
        self.solver.dt = 1.0
        self.solver.add_regularization_task(self.cfg.damping)
        moving = list(self.limits)
        self.posture_prev = self.solver.add_joints_task()
        self.posture_prev.configure("posture_prev", "soft", self.cfg.smooth_weight**2)
        self.posture_rest = self.solver.add_joints_task()
        self.posture_rest.configure("posture_rest", "soft", self.cfg.rest_weight**2)
        rest = dict(zip(self.joints, rt.rest))
        self._couple(rest)
        self.posture_rest.set_joints({n: rest.get(n, 0.0) for n in moving})
        self.moving = moving
        if self.couplings:  # q_a - mult q_b = off, as two half-spaces on the full configuration
            q_index = {n: self.robot.get_joint_offset(n) for n in moving}
            nq = len(self.robot.state.q)
            A = np.zeros((2 * len(self.couplings), nq))
            b = np.zeros(2 * len(self.couplings))
            for row, (a, src, mult, off) in enumerate(self.couplings):
                A[2 * row, q_index[a]], A[2 * row, q_index[src]], b[2 * row] = 1.0, -mult, off
                A[2 * row + 1] = -A[2 * row]
                b[2 * row + 1] = -off
            self.solver.add_joint_space_half_spaces_constraint(A, b).configure("couplings", "hard", 1.0)
        self.set_q(rt.rest)

    def _couple(self, q: dict) -> None:
        for a, b, mult, off in self.couplings:
            q[a] = mult * q[b] + off

    def setup(self, points, weights) -> None:
        self.frames = [self.urdf.frames[name] for name, _, _ in points]
        for t in getattr(self, "tasks", ()):  # a new input: the last one's point tasks go
            self.solver.remove_task(t)
        self.tasks = []
        for i, (f, w) in enumerate(zip(self.frames, weights)):
            t = self.solver.add_position_task(f, np.zeros(3))
            t.configure(f"point_{i}", "soft", float(w) ** 2)
            self.tasks.append(t)

    def set_q(self, q) -> None:
        vals = dict(zip(self.joints, q))
        self._couple(vals)
        for n, v in vals.items():
            self.robot.set_joint(n, float(v))
        self.robot.update_kinematics()

    def q(self) -> np.ndarray:
        return np.array([self.robot.get_joint(n) for n in self.joints])

    def positions(self) -> np.ndarray:
        return np.array([self.robot.get_T_world_frame(f)[:3, 3] for f in self.frames])

    def start_frame(self, q_prev, frame_dt) -> None:
        for n, qp in zip(self.joints, q_prev):
            lo, hi = self.limits[n]
            if np.isfinite(frame_dt):
                s = self.v_max[n] * frame_dt
                lo, hi = max(lo, qp - s), min(hi, qp + s)
            self.robot.set_joint_limits(n, lo, hi)

    def step(self, targets, q_prev) -> float:
        for t, p in zip(self.tasks, targets):
            t.target_world = p
        prev = dict(zip(self.joints, q_prev))
        self._couple(prev)
        self.posture_prev.set_joints({n: prev.get(n, self.robot.get_joint(n)) for n in self.moving})
        before = self.robot.state.q.copy()
        self.solver.solve(True)
        self.robot.update_kinematics()
        return float(np.linalg.norm(self.robot.state.q - before))
