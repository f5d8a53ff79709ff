"""The env interface's types: what an env copy (:class:`AgentEnv`) and a set of copies
(:class:`VectorEnv`) give the trainer, and the steps and episodes they return.

A single-agent env is the one-agent case: every adapter returns per-agent arrays of shape
``[A, ...]`` and a global state of shape ``[S]``; vector envs stack copies into
``[E, A, ...]``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import gymnasium as gym
import numpy as np


@dataclass
class Step:
    """What one env copy returns from :meth:`AgentEnv.step`."""

    obs: np.ndarray  # [A, D] float32, observation after the step (zeros for absent agents;
    # an agent whose own observation is narrower than D is zero-padded on the right)
    state: np.ndarray  # [S] float32
    alive: np.ndarray  # [A] bool, agent present in the next observation
    reward: np.ndarray  # [A] float32 (0 for agents that were not present)
    terminated: np.ndarray  # [A] bool, agent's trajectory ended at a terminal state
    truncated: np.ndarray  # [A] bool, agent's trajectory was cut off (bootstrap from obs)
    done: bool  # the whole episode is over; the next call must be reset()
    # observation / state to bootstrap truncated agents from, where it differs from obs/state
    # (an agent truncated while the episode goes on has left obs already); None = obs/state
    final_obs: np.ndarray | None = None
    final_state: np.ndarray | None = None


class AgentEnv(Protocol):
    """One env copy in array form."""

    agents: list[str]
    obs_dim: int  # width of the observation rows: the widest agent's flattened observation
    obs_dims: list[int]  # each agent's own flattened observation width, in ``agents`` order
    state_dim: int
    observation_spaces: dict[str, gym.Space[Any]]
    action_spaces: dict[str, gym.Space[Any]]
    has_env_state: bool
    # the env supplies action masks (Discrete actions): ``action_mask`` is then the current
    # ``[A, n]`` bool mask of legal actions (n: the largest Discrete action count; an agent's
    # columns past its own count are False), updated by reset() and step()
    has_action_mask: bool
    action_mask: np.ndarray | None

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (obs [A, D], state [S], alive [A])."""
        ...

    def step(self, actions: Sequence[np.ndarray]) -> Step:
        """``actions[i]``: agent ``i``'s action in the trainer's form (see to_env_action)."""
        ...

    def render(self) -> Any:
        """The env's own ``render()`` (an RGB array with ``render_mode="rgb_array"`` in
        ``env.kwargs``)."""
        ...

    def close(self) -> None: ...


@dataclass
class Episode:
    """A finished training episode of one env copy."""

    return_sum: float  # sum over agents and steps
    return_mean: float  # per-agent return, averaged over agents
    length: int  # env steps
    returns: np.ndarray  # [A] each agent's return
    index: int = -1  # which env copy (slot) it ran in, where the vector env says
    terminated: bool = False  # it ended at a terminal state (not cut off), where known


# numpy arrays from the Python env families; torch tensors (on the run's device) from a batched
# VMAS env
Array = Any


@dataclass
class VecStep:
    obs: Array  # [E, A, D] next observation (first of a new episode where done)
    state: Array  # [E, S]
    alive: Array  # [E, A]
    reward: Array  # [E, A]
    terminated: Array  # [E, A]
    truncated: Array  # [E, A]
    final_obs: Array  # [E, A, D] observation that ended the episode (= obs where not done)
    final_state: Array  # [E, S]
    done: Array  # [E]
    episodes: list[Episode] = field(default_factory=list)


ARRAYS = ("obs", "state", "alive", "reward", "terminated", "truncated", "final_obs",
          "final_state", "done")


class VectorEnv(Protocol):
    """What the trainer needs of a set of env copies."""

    num_envs: int
    agents: list[str]
    num_agents: int
    obs_dim: int  # width of the observation rows (the widest agent's; narrower ones padded)
    obs_dims: list[int]  # each agent's own observation width
    state_dim: int
    observation_spaces: dict[str, gym.Space[Any]]
    action_spaces: dict[str, gym.Space[Any]]
    has_action_mask: bool
    action_mask: np.ndarray | None  # [E, A, n] legal actions, after reset() / step()

    def reset(self, seeds: Sequence[int | None]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (obs [E, A, D], state [E, S], alive [E, A])."""
        ...

    def step(self, actions: Sequence[np.ndarray]) -> VecStep:
        """``actions[i]``: agent ``i``'s actions ``[E, ...]`` in the trainer's form."""
        ...

    def close(self) -> None: ...
