"""A mink task that tracks many points at once (one stacked residual instead of a FrameTask each)."""

from __future__ import annotations

import mink
import mujoco
import numpy as np


class KeypointsTask(mink.Task):
    """Position targets for K sites or bodies: error (3K,) = positions - targets, Jacobian (3K, nv).

    weights: (K,) cost per point (the same on x, y, z).
    """

    def __init__(self, model: mujoco.MjModel, frames: list[tuple[str, str]], weights: np.ndarray, gain: float = 1.0, lm_damping: float = 0.0):
        super().__init__(cost=np.repeat(np.asarray(weights, dtype=float), 3), gain=gain, lm_damping=lm_damping)
        self.model = model
        self.kinds = [kind for _, kind in frames]
        self.ids = [getattr(model, kind)(name).id for name, kind in frames]
        self.targets = np.zeros((len(frames), 3))
        self._jac = np.zeros((3 * len(frames), model.nv))

    def set_targets(self, targets: np.ndarray) -> None:
        self.targets[:] = targets

    def positions(self, data: mujoco.MjData) -> np.ndarray:
        return np.array([(data.site_xpos if k == "site" else data.xpos)[i] for k, i in zip(self.kinds, self.ids)])

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        return (self.positions(configuration.data) - self.targets).ravel()

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        m, d = self.model, configuration.data
        for row, (kind, i) in enumerate(zip(self.kinds, self.ids)):
            jac = self._jac[3 * row : 3 * row + 3]
            if kind == "site":
                mujoco.mj_jacSite(m, d, jac, None, i)
            else:
                mujoco.mj_jacBody(m, d, jac, None, i)
        return self._jac


class FrameStepLimit(mink.Limit):
    """Joint velocity limit between frames: |q - q_prev| <= v_max * frame_dt for every robot joint.

    Unlike mink's VelocityLimit (a bound on one solver step), this bounds the motion between two
    retargeted frames, however many IK iterations a frame takes.
    dofs: robot dof indices; v_max: (len(dofs),) [rad/s or m/s].
    """

    def __init__(self, model: mujoco.MjModel, qpos_adr: np.ndarray, dofs: np.ndarray, v_max: np.ndarray):
        self.model = model
        self.qadr, self.dofs = np.asarray(qpos_adr), np.asarray(dofs)
        self.v_max = np.asarray(v_max, dtype=float)
        self.q_prev: np.ndarray | None = None
        self.frame_dt = np.inf
        n = len(self.dofs)
        self._G = np.zeros((2 * n, model.nv))
        self._G[np.arange(n), self.dofs] = 1.0
        self._G[n + np.arange(n), self.dofs] = -1.0

    def start_frame(self, q_prev: np.ndarray, frame_dt: float) -> None:
        self.q_prev, self.frame_dt = np.asarray(q_prev, dtype=float).copy(), float(frame_dt)

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> mink.Constraint:
        if self.q_prev is None or not np.isfinite(self.frame_dt):
            return mink.Constraint()
        step = self.v_max * self.frame_dt
        moved = configuration.q[self.qadr] - self.q_prev
        h = np.concatenate([step - moved, step + moved])
        return mink.Constraint(G=self._G, h=np.maximum(h, 0.0))


class JointCouplingTask(mink.Task):
    """Joint couplings q_a = multiplier * q_b + offset (URDF mimic joints), as a task: error (C,),
    Jacobian (C, nv). Given to ``mink.solve_ik`` as a constraint, they hold exactly.

    couplings: (joint id, source joint id, multiplier, offset), as ``mjutil.joint_couplings``.
    """

    def __init__(self, model: mujoco.MjModel, couplings):
        super().__init__(cost=np.ones(len(couplings)), gain=1.0, lm_damping=0.0)
        self.qa = np.array([model.jnt_qposadr[a] for a, *_ in couplings])
        self.qb = np.array([model.jnt_qposadr[b] for _, b, *_ in couplings])
        self.mult = np.array([c[2] for c in couplings])
        self.off = np.array([c[3] for c in couplings])
        self._jac = np.zeros((len(couplings), model.nv))
        rows = np.arange(len(couplings))
        self._jac[rows, [model.jnt_dofadr[a] for a, *_ in couplings]] = 1.0
        self._jac[rows, [model.jnt_dofadr[b] for _, b, *_ in couplings]] = -self.mult

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        q = configuration.q
        return q[self.qa] - self.mult * q[self.qb] - self.off

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        return self._jac
