"""Generalized advantage estimation, as a pure function over ``[T, ...]`` arrays."""

from __future__ import annotations

import torch


def compute_gae(
    rewards: torch.Tensor,
    values: torch.Tensor,
    next_values: torch.Tensor,
    terminated: torch.Tensor,
    episode_end: torch.Tensor,
    gamma: float,
    gae_lambda: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """GAE(gamma, lambda) over a rollout of length ``T`` (first dim); any trailing dims.

    ``next_values[t]`` is the value of the observation that followed step ``t``: the next
    rollout row, or, where the trajectory ended at ``t``, the observation that ended it.
    ``terminated[t]``: step ``t`` reached a terminal state (no bootstrap).
    ``episode_end[t]``: the trajectory ended at ``t`` (terminated or truncated), so no
    advantage flows back across it. A truncated step bootstraps from ``next_values[t]``.
    Returns ``(advantages, returns)`` with ``returns = advantages + values``.
    """
    not_terminal = 1.0 - terminated.float()
    continues = 1.0 - episode_end.float()
    deltas = rewards + gamma * next_values * not_terminal - values
    advantages = torch.zeros_like(values)
    last = torch.zeros_like(values[0])
    for t in range(values.shape[0] - 1, -1, -1):
        last = deltas[t] + gamma * gae_lambda * continues[t] * last
        advantages[t] = last
    return advantages, advantages + values
