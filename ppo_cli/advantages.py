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


def compute_gae_turns(
    rewards: torch.Tensor,
    values: torch.Tensor,
    next_values: torch.Tensor,
    acting: torch.Tensor,
    terminated: torch.Tensor,
    episode_end: torch.Tensor,
    gamma: float,
    gae_lambda: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """GAE over each agent's own turns, for turn-based games (one agent acts at a time).

    An agent's transition runs from a step where it acts (``acting[t]``) to its next one: the
    rewards of the steps in between (its opponents' moves, ``rewards[t]`` for every agent at
    every step) are summed into it, and it bootstraps from the value at its next turn, so
    ``gamma`` and ``lambda`` discount per turn, not per env step. Where the agent's episode
    ends (``episode_end[t]``, at its own move or an opponent's), the turn in progress ends:
    no bootstrap where ``terminated[t]``, else ``next_values[t]`` (the truncation's final
    observation). At the rollout's end the open turn bootstraps from ``next_values[-1]``
    (the agent's observation after the rollout). Steps where the agent does not act get
    advantage 0 (they are masked out of the loss). Same shapes and returns as
    :func:`compute_gae`; with ``acting`` all true it equals :func:`compute_gae`.
    """
    act = acting.bool()
    term = terminated.bool()
    end = episode_end.bool()
    advantages = torch.zeros_like(values)
    last = torch.zeros_like(values[0])  # the advantage of the agent's next turn
    nv = next_values[-1].clone()  # the value its open turn bootstraps from
    acc = torch.zeros_like(values[0])  # rewards since its open turn's move
    zero = torch.zeros_like(last)
    for t in range(values.shape[0] - 1, -1, -1):
        nv = torch.where(end[t], torch.where(term[t], zero, next_values[t]), nv)
        last = torch.where(end[t], zero, last)
        acc = torch.where(end[t], zero, acc) + rewards[t]
        here = acc + gamma * nv - values[t] + gamma * gae_lambda * last
        advantages[t] = torch.where(act[t], here, zero)
        last = torch.where(act[t], here, last)
        nv = torch.where(act[t], values[t], nv)
        acc = torch.where(act[t], zero, acc)
    return advantages, advantages + values
