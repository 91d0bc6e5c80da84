"""TCDM's object-mimic reward, termination and success metric, as pure functions: each in one
form for one env (Python floats: ``TaskEnv``, the readable reference) and one for N envs at once
((N, ...) arrays: ``BatchedTaskEnv``), the same expressions term by term (tests/test_vector.py
holds the two equal to 1e-9).

reward = lambda1 * exp(-alpha * |dx| - beta * rot_err / pi) + lambda2 * lifted
  (TCDM writes exp(-50 * (|dx| + 0.1 * rot_err / pi)): alpha 50, beta = 0.1 * alpha = 5)
lifted = target z >= z0 + zeta and object z >= z0 + zeta  (z0: the object's height at reset)
terminated when |dx| >= omega.
"""

from __future__ import annotations

import math

import numpy as np

from task_compiler.types import RewardParams as RewardConstants  # the bundle's reward table

#: TCDM's success threshold (rewards.py ``_ErrorTracker``): a step counts when the object is within 1 cm
SUCCESS_THRESH = 0.01


def rotation_distance(q1: np.ndarray, q2: np.ndarray) -> float:
    """Geodesic angle [rad, 0..pi] between two unit quaternions (wxyz); q and -q are the same."""
    w1, x1, y1, z1 = q1[0], q1[1], q1[2], q1[3]
    w2, x2, y2, z2 = q2[0], q2[1], q2[2], q2[3]
    # relative rotation q2 * conj(q1); angle = 2 atan2(|v|, |w|) (stable near 0, unlike acos)
    w = w2 * w1 + x2 * x1 + y2 * y1 + z2 * z1
    x = -w2 * x1 + x2 * w1 - y2 * z1 + z2 * y1
    y = -w2 * y1 + x2 * z1 + y2 * w1 - z2 * x1
    z = -w2 * z1 - x2 * y1 + y2 * x1 + z2 * w1
    return 2.0 * math.atan2(math.sqrt(x * x + y * y + z * z), abs(w))


def object_reward(dx: float, rot_err: float, c: RewardConstants) -> float:
    """exp(-alpha |dx| - beta rot_err / pi), in (0, 1]."""
    return math.exp(-c.alpha * dx - c.beta * rot_err / math.pi)


def is_lifted(target_z: float, object_z: float, start_z: float, c: RewardConstants) -> bool:
    lift_z = start_z + c.zeta
    return target_z >= lift_z and object_z >= lift_z


def _floats(x) -> list[float]:
    """Python floats (arithmetic on them is cheaper than on numpy scalars)."""
    return x.tolist() if isinstance(x, np.ndarray) else [float(v) for v in x]


def mimic_reward(obj_pos, obj_quat, tgt_pos, tgt_quat, start_z: float, c: RewardConstants, lambda1: float | None = None):
    """Returns (reward, dx [m], rot_err [rad], lifted, terminated)."""
    (px, py, pz), (tx, ty, tz) = _floats(obj_pos), _floats(tgt_pos)
    ex, ey, ez = px - tx, py - ty, pz - tz
    dx = math.sqrt(ex * ex + ey * ey + ez * ez)
    rot = rotation_distance(_floats(obj_quat), _floats(tgt_quat))
    lifted = is_lifted(tz, pz, start_z, c)
    l1 = c.lambda1 if lambda1 is None else lambda1
    reward = l1 * object_reward(dx, rot, c) + c.lambda2 * float(lifted)
    return reward, dx, rot, lifted, dx >= c.omega


class ErrorTracker:
    """TCDM's per-episode metric (rewards.py ``_ErrorTracker``), reproduced exactly.

    targets: (N-1, 3) the reference positions from frame 1 on. Each step's value is
    written to its slot and to every later slot, so an episode that ends early keeps
    its last position for the steps it never reached.
    obj_err = ||values - targets||_F / (N-1); obj_success = mean(|v_i - t_i| <= thresh).
    """

    def __init__(self, targets: np.ndarray, thresh: float = SUCCESS_THRESH):
        self.targets = np.array(targets, dtype=float)
        self.values = np.zeros_like(self.targets)
        self.thresh = thresh
        self.i = 0

    def reset(self) -> None:
        """A new episode on the same targets."""
        self.values[:] = 0.0
        self.i = 0

    def append(self, v: np.ndarray) -> None:
        if self.i >= len(self.values):
            return
        self.values[self.i :] = v
        self.i += 1

    def _squared(self) -> np.ndarray:
        diff = self.values - self.targets
        return np.einsum("ij,ij->i", diff, diff)

    def distances(self) -> np.ndarray:
        """Each frame's distance [m] from the value held against it."""
        return np.sqrt(self._squared())

    def stats(self) -> tuple[float, float]:
        """(obj_err, obj_success) in one pass."""
        sq = self._squared()
        return math.sqrt(float(sq.sum())) / len(self.targets), float(np.count_nonzero(sq <= self.thresh**2)) / len(sq)

    @property
    def error(self) -> float:
        return self.stats()[0]

    @property
    def success(self) -> float:
        return self.stats()[1]


# ---------------------------------------------------------------------- N envs at once


def rotation_distance_batch(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """``rotation_distance`` for (N, 4) arrays."""
    w1, x1, y1, z1 = q1.T
    w2, x2, y2, z2 = q2.T
    w = w2 * w1 + x2 * x1 + y2 * y1 + z2 * z1
    x = -w2 * x1 + x2 * w1 - y2 * z1 + z2 * y1
    y = -w2 * y1 + x2 * z1 + y2 * w1 - z2 * x1
    z = -w2 * z1 - x2 * y1 + y2 * x1 + z2 * w1
    return 2.0 * np.arctan2(np.sqrt(x * x + y * y + z * z), np.abs(w))


def mimic_reward_batch(obj_pos: np.ndarray, obj_quat: np.ndarray, tgt_pos: np.ndarray, tgt_quat: np.ndarray, start_z: np.ndarray, c: RewardConstants):
    """``mimic_reward`` for (N, 3) / (N, 4) arrays: (reward, dx, rot_err, lifted, terminated), each (N,)."""
    e = obj_pos - tgt_pos
    dx = np.sqrt(e[:, 0] * e[:, 0] + e[:, 1] * e[:, 1] + e[:, 2] * e[:, 2])
    rot = rotation_distance_batch(obj_quat, tgt_quat)
    lift_z = start_z + c.zeta
    lifted = (tgt_pos[:, 2] >= lift_z) & (obj_pos[:, 2] >= lift_z)
    reward = c.lambda1 * np.exp(-c.alpha * dx - c.beta * rot / math.pi) + c.lambda2 * lifted
    return reward, dx, rot, lifted, dx >= c.omega


class BatchedErrorTracker:
    """``ErrorTracker`` for N episodes on the same targets."""

    def __init__(self, targets: np.ndarray, n: int, thresh: float = SUCCESS_THRESH):
        self.targets = np.array(targets, dtype=float)
        self.values = np.zeros((n,) + self.targets.shape)
        self.i = np.zeros(n, dtype=np.int64)
        self.thresh = thresh
        self._slot = np.arange(len(self.targets))[None, :]

    def reset(self, idx: np.ndarray) -> None:
        self.values[idx] = 0.0
        self.i[idx] = 0

    def append(self, v: np.ndarray) -> None:
        """Each episode's (N, 3) value into its slot and every later one (a full episode keeps its)."""
        live = self.i < len(self.targets)
        later = (self._slot >= self.i[:, None]) & live[:, None]
        self.values = np.where(later[..., None], v[:, None, :], self.values)
        self.i = np.where(live, self.i + 1, self.i)

    def keep(self, mask: np.ndarray):
        """The state of the masked episodes, for ``restore`` (a step not to be tracked)."""
        return self.values[mask].copy(), self.i[mask].copy()

    def restore(self, mask: np.ndarray, kept) -> None:
        self.values[mask], self.i[mask] = kept

    def stats(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(obj_err, obj_success) of the episodes ``idx``."""
        diff = self.values[idx] - self.targets[None]
        sq = np.einsum("nij,nij->ni", diff, diff)
        n = len(self.targets)
        return np.sqrt(sq.sum(axis=1)) / n, np.count_nonzero(sq <= self.thresh**2, axis=1) / n
