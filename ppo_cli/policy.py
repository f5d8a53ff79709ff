"""Acting, split from learning: one group's networks and observation statistics, no storage.

A :class:`GroupPolicy` is what a trained group needs to act: its actor-critic, its observation
normalizer and which rows of the env arrays are its agents'. The learner
(:class:`ppo_cli.learner.GroupLearner`) holds one and adds the rollout storage, the optimizer
and the update; ``ppo-eval``, video and :func:`ppo_cli.runs.load_agents` build one from a
checkpoint without any of that. A recurrent actor's state per evaluation copy lives here
(:class:`~ppo_cli.evaluate.Memory`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
import torch

from ppo_cli.config import TrainConfig
from ppo_cli.errors import ConfigError
from ppo_cli.evaluate import Policy
from ppo_cli.groups import Group
from ppo_cli.networks import ActorCritic
from ppo_cli.normalization import ObsNormalizer

# an env array: numpy from Python envs, a tensor (possibly on the run's device) from VMAS
Array = np.ndarray | torch.Tensor


def as_tensor(x: Array, device: torch.device) -> torch.Tensor:
    """``x`` as a tensor on ``device``: no copy for a tensor already there, nor for a numpy
    array on the CPU."""
    return torch.as_tensor(x, device=device)


class GroupPolicy:
    """One group's actor-critic and observation normalizer, reading the group's rows
    ``[..., indices, :obs_dim]`` of the env arrays."""

    def __init__(self, group: Group, obs_dim: int, state_dim: int,
                 action_space: gym.Space[Any], cfg: TrainConfig, device: torch.device,
                 obs_space: gym.Space[Any] | None = None,
                 state_space: gym.Space[Any] | None = None):
        a = cfg.algo
        self.group, self.device, self.obs_dim = group, device, obs_dim
        self.rows = np.asarray(group.indices)
        lo, hi = int(self.rows[0]), int(self.rows[0]) + len(self.rows)
        # the group's rows of the env arrays: a slice where they are contiguous (a view, no copy)
        self.sel: slice | torch.Tensor = (
            slice(lo, hi) if list(self.rows) == list(range(lo, hi))
            else torch.as_tensor(self.rows, device=device))
        self.agent = ActorCritic(obs_dim, state_dim, len(self.rows), action_space, cfg.model,
                                 critic=a.critic, agent_id=a.agent_id,
                                 obs_space=obs_space, state_space=state_space).to(device)
        if a.bounds_coef > 0 and not isinstance(action_space, gym.spaces.Box):
            raise ConfigError(f"algo.bounds_coef={a.bounds_coef}: penalizes a Gaussian mean "
                              f"outside continuous (Box) action bounds; group "
                              f"{group.name!r} acts in {action_space}; set algo.bounds_coef=0")
        if a.norm_obs and (self.agent.image is not None or self.agent.critic_image is not None):
            raise ConfigError("algo.norm_obs=true with a CNN on image observations (or on an "
                              "image state): pixels "
                              "are scaled (uint8 by 1/255), not normalized; set "
                              "algo.norm_obs=false or model.encoder=mlp")
        self.obs_norm = ObsNormalizer(obs_dim, state_dim, a.clip_obs) if a.norm_obs else None
        discrete = isinstance(action_space, gym.spaces.Discrete)
        self.n_actions = int(action_space.n) if discrete else 0  # type: ignore[attr-defined]
        # a recurrent actor's state per evaluation copy [P, A_g, k, H], which copies start an
        # episode at their next step, and the copies the next act() is for (:class:`Memory`)
        self.state: torch.Tensor | None = None
        self.fresh: torch.Tensor | None = None
        self.copies: list[int] = []
        if self.agent.recurrent:
            self.begin(1)

    # -- memory (a recurrent actor): see ppo_cli.evaluate.Memory --------------------------------

    def begin(self, copies: int) -> None:
        memory = self.agent.actor_memory
        if memory is not None:
            self.state = memory.initial(copies, len(self.rows), device=self.device)
            self.fresh = torch.ones((copies, len(self.rows)), dtype=torch.bool,
                                    device=self.device)
            self.copies = list(range(copies))

    def restart(self, copies: Sequence[int]) -> None:
        if self.fresh is not None:
            self.fresh[list(copies)] = True

    def back(self, copy: int, agents: np.ndarray) -> None:
        """``agents`` (a mask over all the env's agents) of ``copy`` are present again after
        a step absent: their state starts anew at their next step, as in training."""
        if self.fresh is not None:
            mine = torch.as_tensor(np.asarray(agents)[self.rows], device=self.device)
            self.fresh[copy] |= mine

    def acting(self, copies: Sequence[int]) -> None:
        self.copies = list(copies)

    def rows_of(self, obs: Array) -> torch.Tensor:
        """This group's rows of ``obs [..., A_all, D]``, without the padding: ``[..., A_g, d]``
        (a numpy array, or a tensor from an env that lives in torch)."""
        return as_tensor(obs, self.device)[..., self.sel, :self.obs_dim]

    def legal(self, mask: Array | None) -> torch.Tensor | None:
        """This group's columns of the env's ``[..., A_all, n]`` action mask."""
        if mask is None or not self.n_actions:
            return None
        return as_tensor(mask, self.device)[..., self.sel, :self.n_actions]

    @torch.no_grad()
    def act(self, obs: np.ndarray, mask: np.ndarray | None, deterministic: bool) -> np.ndarray:
        """Actions ``[P, A_g, ...]`` for ``obs [P, A_all, D]`` (no statistics updated)."""
        o = self.rows_of(obs)
        if self.obs_norm is not None:
            o = self.obs_norm.obs(o)
        if self.state is None or self.fresh is None:
            return self.agent.act(o, deterministic, self.legal(mask)).cpu().numpy()
        if len(self.copies) != o.shape[0]:  # called on its own (no player said which copies)
            self.begin(o.shape[0])
        assert self.state is not None and self.fresh is not None
        rows = self.copies
        start = self.fresh[rows]
        legal = self.legal(mask)
        dist, self.state[rows] = self.agent.dist_sequence(
            self.agent.actor_input(o)[None], self.state[rows], start[None],
            None if legal is None else legal[None])
        self.fresh[rows] = False
        action = self.agent.head.mode(dist) if deterministic else dist.sample()  # type: ignore
        return action[0].cpu().numpy()

    def load(self, saved: dict[str, Any]) -> None:
        """The acting part of a checkpoint's group entry: model weights, observation
        statistics."""
        self.agent.load_state_dict(saved["model"])
        if self.obs_norm is not None and saved.get("obs_norm") is not None:
            self.obs_norm.load_state_dict(saved["obs_norm"])

    def train(self, mode: bool = True) -> None:
        self.agent.train(mode)


class HasGroup(Protocol):
    group: Group


def joint_actions(parts: Sequence[HasGroup], per_group: Sequence[Any], num_agents: int,
                  base: list[Any] | None = None) -> list[Any]:
    """Each group's actions ``[E, A_g, ...]`` -> one array per agent ``[E, ...]``, in the
    env's agent order (what the env adapters take); agents outside ``parts`` keep their
    actions from ``base``."""
    out: list[Any] = base if base is not None else [np.empty(0)] * num_agents
    for part, actions in zip(parts, per_group, strict=True):
        for j, i in enumerate(part.group.indices):
            out[i] = actions[:, j]
    return out


class JointPolicy:
    """An evaluation policy from the groups' actors (a :data:`~ppo_cli.evaluate.Policy`);
    agents of groups not in ``policies`` act by ``others``. It passes on what the player of
    its episodes says to the groups' memories (:class:`~ppo_cli.evaluate.Memory`)."""

    def __init__(self, policies: Sequence[GroupPolicy], num_agents: int, deterministic: bool,
                 others: Policy | None = None):
        self.policies, self.num_agents = list(policies), num_agents
        self.deterministic, self.others = deterministic, others

    def __call__(self, obs: np.ndarray, masks: np.ndarray | None) -> list[np.ndarray]:
        base = list(self.others(obs, masks)) if self.others is not None else None
        return joint_actions(self.policies,
                             [p.act(obs, masks, self.deterministic) for p in self.policies],
                             self.num_agents, base)

    def begin(self, copies: int) -> None:
        for p in self.policies:
            p.begin(copies)

    def restart(self, copies: Sequence[int]) -> None:
        for p in self.policies:
            p.restart(copies)

    def acting(self, copies: Sequence[int]) -> None:
        for p in self.policies:
            p.acting(copies)

    def back(self, copy: int, agents: np.ndarray) -> None:
        for p in self.policies:
            p.back(copy, agents)


def joint_policy(policies: Sequence[GroupPolicy], num_agents: int, deterministic: bool,
                 others: Policy | None = None) -> Policy:
    """An evaluation policy from the groups' actors; agents of groups not in ``policies`` act
    by ``others`` (the random policy, to evaluate one group against random opponents)."""
    return JointPolicy(policies, num_agents, deterministic, others)
