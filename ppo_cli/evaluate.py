"""Seeded evaluation episodes for a policy, and the uniformly random baseline."""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from ppo_cli.envs.base import AgentEnv, sample_action
from ppo_cli.networks import ActorCritic

# (obs [P, A, D], legal-action mask [P, A, n] or None) -> actions [P, A, ...]
Policy = Callable[[np.ndarray, np.ndarray | None], np.ndarray]


@dataclass
class EvalResult:
    return_sum: list[float] = field(default_factory=list)  # per episode, sum over agents
    return_mean: list[float] = field(default_factory=list)  # per episode, mean over agents
    length: list[int] = field(default_factory=list)

    @property
    def mean(self) -> float:
        """The headline figure: mean over episodes of the return summed over agents."""
        return float(np.mean(self.return_sum))

    def summary(self) -> dict[str, Any]:
        def stats(x: Sequence[float]) -> dict[str, float]:
            return {"mean": float(np.mean(x)), "std": float(np.std(x))}

        return {
            "episodes": len(self.return_sum),
            "return_mean": self.mean,
            "return_std": float(np.std(self.return_sum)),
            "episode_return_sum": stats(self.return_sum),
            "episode_return_mean": stats(self.return_mean),
            "episode_length_mean": float(np.mean(self.length)),
        }


def evaluate(policy: Policy, envs: Sequence[AgentEnv], episodes: int, seed: int) -> EvalResult:
    """Run ``episodes`` episodes, episode ``j`` reset with ``seed + j``, on the given copies.

    Copies step side by side (copy ``k`` plays episodes ``k, k + P, ...``) so that the policy
    sees one batch per step; the result lists episodes in order of ``j``.
    """
    P = min(len(envs), episodes)
    queues = [list(range(k, episodes, P)) for k in range(P)]
    returns = np.zeros((episodes, len(envs[0].agents)))
    lengths = np.zeros(episodes, dtype=np.int64)
    current: dict[int, int] = {}
    obs = np.zeros((P, len(envs[0].agents), envs[0].obs_dim), dtype=np.float32)
    for k in range(P):
        j = queues[k].pop(0)
        current[k] = j
        obs[k] = envs[k].reset(seed=seed + j)[0]
    while current:
        active = sorted(current)
        masks = (np.stack([envs[k].action_mask for k in active])  # type: ignore[misc]
                 if envs[0].has_action_mask else None)
        actions = policy(obs[active], masks)
        for row, k in enumerate(active):
            s = envs[k].step(actions[row])
            j = current[k]
            returns[j] += s.reward
            lengths[j] += 1
            if s.done:
                if queues[k]:
                    current[k] = queues[k].pop(0)
                    obs[k] = envs[k].reset(seed=seed + current[k])[0]
                else:
                    del current[k]
            else:
                obs[k] = s.obs
    return EvalResult(
        return_sum=returns.sum(axis=1).tolist(),
        return_mean=returns.mean(axis=1).tolist(),
        length=lengths.tolist(),
    )


def agent_policy(agent: ActorCritic, device: torch.device, deterministic: bool,
                 preprocess: Callable[[torch.Tensor], torch.Tensor] | None = None) -> Policy:
    """The agent's actions; ``preprocess`` (observation normalization) runs first."""

    def act(obs: np.ndarray, masks: np.ndarray | None) -> np.ndarray:
        x = torch.as_tensor(obs, device=device)
        if preprocess is not None:
            x = preprocess(x)
        legal = None if masks is None else torch.as_tensor(masks, device=device)
        return agent.act(x, deterministic=deterministic, action_mask=legal).cpu().numpy()

    return act


def random_policy(action_space: gym.Space[Any], num_agents: int, seed: int) -> Policy:
    """Uniformly random actions for every agent, from a copy of the space seeded with ``seed``."""
    space = copy.deepcopy(action_space)
    space.seed(seed)

    def act(obs: np.ndarray, masks: np.ndarray | None) -> np.ndarray:
        return np.array([[sample_action(space, None if masks is None else masks[p, i])
                          for i in range(num_agents)] for p in range(len(obs))])

    return act
