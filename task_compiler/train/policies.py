"""The trainer's policy options beyond PGDM's MLP policy, each stored inside the policy's weights.

- ``RunningObsNorm``: observation normalisation as the policy's features extractor: a running
  mean and variance (buffers of the module, so saved and loaded with the weights, and applied by
  ``predict`` wherever the policy runs), observations clipped to +-10 standard deviations, as SB3's
  ``VecNormalize`` with ``norm_reward=False``. ``ObsNormUpdate`` adds each rollout's observations
  once it has been trained on, so the statistics are constant while a rollout is collected and
  trained on (PPO's ratio starts at 1).
- ``StateStdPolicy``: a state-dependent diagonal Gaussian: the action layer outputs the mean and
  the log standard deviation, offset by ``log_std_init`` (the exploration the jamesheald/TCDM
  fork's "standard PPO" runs use: ``state_dependent_std.diagonal`` in its OBJEX agent config).
- ``ReturnScale``: the rewards PPO learns from (its value targets and advantages) divided by the
  running standard deviation of each env's discounted return and clipped to +-10, as SB3's
  ``VecNormalize`` with ``norm_obs=False, norm_reward=True`` (the "reward scaling" of Engstrom et
  al., "Implementation Matters in Deep Policy Gradients", ICLR 2020). Its statistics
  (``RunningReturnVar``) are a module of the policy, saved with the weights, so a resumed run
  continues them; the logged returns and ``env/step_reward`` stay the env's.
"""

from __future__ import annotations

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.distributions import DiagGaussianDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from torch import nn

CLIP = 10.0
EPS = 1e-8


class RunningObsNorm(BaseFeaturesExtractor):
    """Observations normalised by a running mean and variance held as module buffers."""

    def __init__(self, observation_space: spaces.Box):
        n = int(np.prod(observation_space.shape))
        super().__init__(observation_space, n)
        self.register_buffer("mean", torch.zeros(n))
        self.register_buffer("var", torch.ones(n))
        self.register_buffer("count", torch.tensor(1e-4, dtype=torch.float64))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x = obs.flatten(1)
        return torch.clamp((x - self.mean) / torch.sqrt(self.var + EPS), -CLIP, CLIP)

    def update(self, batch: np.ndarray) -> None:
        """The statistics take in a batch (B, n) of raw observations (``merge_moments``)."""
        merge_moments(self, torch.as_tensor(batch.reshape(-1, self.mean.numel()), dtype=torch.float64))


@torch.no_grad()
def merge_moments(stats: nn.Module, b: torch.Tensor) -> None:
    """Chan's parallel update of a module's ``mean``, ``var`` and ``count`` buffers with a batch
    ``b`` (B, ...) of float64 samples, computed in float64 and stored in the buffers' dtypes (as
    SB3's ``RunningMeanStd``)."""
    n_b = b.shape[0]
    if n_b == 0:
        return
    m_b, v_b = b.mean(0), b.var(0, unbiased=False)
    n_a = stats.count.clone()
    total = n_a + n_b
    delta = m_b - stats.mean.double()
    mean = stats.mean.double() + delta * n_b / total
    m2 = stats.var.double() * n_a + v_b * n_b + delta.square() * n_a * n_b / total
    stats.mean.copy_(mean)
    stats.var.copy_(m2 / total)
    stats.count.copy_(total)


class ObsNormUpdate(BaseCallback):
    """The policy's RunningObsNorm takes in each rollout's observations once that rollout has been
    trained on: kept at the rollout's end, added at the next rollout's start (SB3 empties its
    buffer first), so the statistics are constant while a rollout is collected and trained on."""

    _pending: np.ndarray | None = None

    def _on_rollout_start(self) -> None:
        norm = self.model.policy.features_extractor
        if isinstance(norm, RunningObsNorm) and self._pending is not None:
            norm.update(self._pending)
        self._pending = None

    def _on_rollout_end(self) -> None:
        if isinstance(self.model.policy.features_extractor, RunningObsNorm):
            self._pending = np.array(self.model.rollout_buffer.observations, copy=True)

    def _on_step(self) -> bool:
        return True


class StateStdGaussian(DiagGaussianDistribution):
    """A diagonal Gaussian whose log standard deviation is the action layer's second half, plus a
    fixed offset (``log_std_init``)."""

    def proba_distribution_net(self, latent_dim: int, log_std_init: float = 0.0) -> tuple[nn.Module, nn.Parameter]:
        return nn.Linear(latent_dim, 2 * self.action_dim), nn.Parameter(torch.tensor(float(log_std_init)), requires_grad=False)

    def proba_distribution(self, mean_actions: torch.Tensor, log_std: torch.Tensor) -> StateStdGaussian:
        mean, raw = torch.split(mean_actions, self.action_dim, dim=-1)
        return super().proba_distribution(mean, raw + log_std)


class StateStdPolicy(ActorCriticPolicy):
    """SB3's actor-critic with a state-dependent diagonal exploration noise (``StateStdGaussian``)."""

    def _build(self, lr_schedule) -> None:
        self.action_dist = StateStdGaussian(int(np.prod(self.action_space.shape)))
        super()._build(lr_schedule)


def action_mean_bias(policy: ActorCriticPolicy) -> torch.Tensor:
    """The bias entries of the action layer that set the policy mean (all of them, or the first
    half for a state-dependent std)."""
    bias = policy.action_net.bias
    return bias[: bias.numel() // 2] if isinstance(policy, StateStdPolicy) else bias


class RunningReturnVar(nn.Module):
    """The running variance of the discounted return (buffers: saved with the policy's weights)."""

    def __init__(self):
        super().__init__()
        self.register_buffer("mean", torch.zeros((), dtype=torch.float64))
        self.register_buffer("var", torch.ones((), dtype=torch.float64))
        self.register_buffer("count", torch.tensor(1e-4, dtype=torch.float64))

    def update(self, batch: np.ndarray) -> None:
        """The statistics take in a batch of returns (``merge_moments``)."""
        merge_moments(self, torch.as_tensor(np.asarray(batch, dtype=np.float64).ravel()))


#: where a policy holds its return statistics (``policy.<RETURN_SCALE>``; its state dict keys say so)
RETURN_SCALE = "return_scale"


def add_return_scale(policy: ActorCriticPolicy) -> RunningReturnVar:
    """The policy's return statistics, added as its module ``return_scale`` where it has none."""
    if not hasattr(policy, RETURN_SCALE):
        policy.add_module(RETURN_SCALE, RunningReturnVar())
    return getattr(policy, RETURN_SCALE)


class ReturnScale(VecEnvWrapper):
    """Rewards divided by the running std of each env's discounted return, clipped (SB3's
    ``VecNormalize`` reward path: the return is accumulated, the statistics updated with it, the
    reward scaled, and an ended episode's return zeroed). ``bind`` the policy's statistics before
    stepping. Each info carries the env's own reward as ``raw_reward``."""

    def __init__(self, venv: VecEnv, gamma: float):
        super().__init__(venv)
        self.gamma = float(gamma)
        self.ret = np.zeros(self.num_envs)
        self.stats: RunningReturnVar | None = None

    def bind(self, stats: RunningReturnVar) -> None:
        self.stats = stats

    def reset(self):
        self.ret[:] = 0.0
        return self.venv.reset()

    def step_wait(self):
        obs, rew, dones, infos = self.venv.step_wait()
        if self.stats is None:
            from task_compiler.errors import TaskCompilerError

            raise TaskCompilerError("ReturnScale stepped before bind(): the policy's return statistics are not known", fix="bind(add_return_scale(model.policy)) once the model is built or loaded")
        self.ret = self.ret * self.gamma + rew
        self.stats.update(self.ret)
        scaled = np.clip(rew / np.sqrt(float(self.stats.var) + EPS), -CLIP, CLIP).astype(np.float32)
        for info, r in zip(infos, rew):
            info["raw_reward"] = float(r)
        self.ret[dones] = 0.0
        return obs, scaled, dones, infos
