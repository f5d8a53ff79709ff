"""Running mean / variance (Chan et al.'s parallel update), for value targets, observations
and returns."""

from __future__ import annotations

from typing import Any

import torch


class RunningMeanStd:
    """Running statistics of a stream of values of shape ``shape`` (``()`` for scalars)."""

    def __init__(self, shape: tuple[int, ...] = (), epsilon: float = 1e-4):
        self.shape = shape
        self.mean = torch.zeros(shape, dtype=torch.float64)
        self.var = torch.ones(shape, dtype=torch.float64)
        self.count = epsilon

    def update(self, x: torch.Tensor) -> None:
        x = x.detach().to("cpu", torch.float64).reshape(-1, *self.shape)
        n = x.shape[0]
        if n == 0:
            return
        batch_mean, batch_var = x.mean(0), x.var(0, unbiased=False)
        delta = batch_mean - self.mean
        total = self.count + n
        self.mean = self.mean + delta * n / total
        m2 = self.var * self.count + batch_var * n + delta**2 * self.count * n / total
        self.var = m2 / total
        self.count = total

    def std(self, like: torch.Tensor) -> torch.Tensor:
        return self.var.clamp(min=1e-8).sqrt().to(like)

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean.to(x)) / self.std(x)

    def denormalize(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.std(x) + self.mean.to(x)

    def state_dict(self) -> dict[str, Any]:
        return {"mean": self.mean.clone(), "var": self.var.clone(), "count": self.count}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.mean = torch.as_tensor(state["mean"], dtype=torch.float64).reshape(self.shape)
        self.var = torch.as_tensor(state["var"], dtype=torch.float64).reshape(self.shape)
        self.count = float(state["count"])


class ObsNormalizer:
    """Observations and global state normalized by running statistics of the training data,
    then clipped to ``[-clip, clip]``. Absent agents' zero rows do not enter the statistics."""

    def __init__(self, obs_dim: int, state_dim: int, clip: float):
        self.obs_rms = RunningMeanStd((obs_dim,))
        self.state_rms = RunningMeanStd((state_dim,))
        self.clip = clip

    def obs(self, obs: torch.Tensor, alive: torch.Tensor | None = None,
            update: bool = False) -> torch.Tensor:
        """``obs [..., A, D]``; ``update`` with the rows where ``alive`` (all when None)."""
        if update:
            self.obs_rms.update(obs if alive is None else obs[alive > 0])
        return self.obs_rms.normalize(obs).clamp(-self.clip, self.clip)

    def state(self, state: torch.Tensor, update: bool = False) -> torch.Tensor:
        if update:
            self.state_rms.update(state)
        return self.state_rms.normalize(state).clamp(-self.clip, self.clip)

    def state_dict(self) -> dict[str, Any]:
        return {"obs": self.obs_rms.state_dict(), "state": self.state_rms.state_dict(),
                "clip": self.clip}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.obs_rms.load_state_dict(state["obs"])
        self.state_rms.load_state_dict(state["state"])
        self.clip = state["clip"]


class RewardScaler:
    """Rewards divided by the running std of each agent's discounted return (as SB3's
    VecNormalize does), then clipped to ``[-clip, clip]``."""

    def __init__(self, shape: tuple[int, ...], gamma: float, clip: float):
        self.rms = RunningMeanStd()
        self.returns = torch.zeros(shape, dtype=torch.float64)
        self.gamma = gamma
        self.clip = clip

    def __call__(self, reward: torch.Tensor, alive: torch.Tensor,
                 episode_end: torch.Tensor) -> torch.Tensor:
        self.returns = self.returns.to(reward.device) * self.gamma + reward.to(torch.float64)
        self.rms.update(self.returns[alive > 0])
        scaled = (reward / self.rms.std(reward)).clamp(-self.clip, self.clip)
        self.returns[episode_end] = 0.0
        return scaled

    def state_dict(self) -> dict[str, Any]:
        """The return statistics and the running returns of the episodes in flight."""
        return {"rms": self.rms.state_dict(), "returns": self.returns.clone()}

    def load_state_dict(self, state: dict[str, Any], episodes_continue: bool = False) -> None:
        """``episodes_continue``: the resumed run continues the saved episodes (its
        checkpoint holds the envs), so their running returns are kept; else they restart
        from zero."""
        self.rms.load_state_dict(state["rms"])
        self.returns.zero_()
        if episodes_continue and state.get("returns") is not None:
            self.returns.copy_(torch.as_tensor(state["returns"]))
