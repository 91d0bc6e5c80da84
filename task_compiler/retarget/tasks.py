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
