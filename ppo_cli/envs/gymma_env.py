"""Gymnasium multi-agent envs with Tuple spaces (EPyMARL's ``gymma`` convention: Level-Based
Foraging, the Multi-Robot Warehouse) in array form.

One Gymnasium env holds every agent: its observation and action spaces are Tuples with one
element per agent, ``step()`` takes a tuple of actions and returns a list of rewards (one per
agent; a scalar is every agent's), and ``terminated`` / ``truncated`` are one flag for all or
one per agent. Each Tuple element is an agent (``agent_0``, ``agent_1``, ...); their
observations are flattened, the global state is their concatenation, and groups and parameter
sharing work as for PettingZoo (alike agents share one network). ``env.max_episode_steps`` is
the task's time limit (EPyMARL's ``time_limit``: 50 steps for LBF, 500 for RWARE), a
truncation. An env that ends episodes at its own step limit reports that as termination
(lbforaging does), which the trainer then takes as a terminal state, as EPyMARL does.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from ppo_cli.envs.loading import construction_error
from ppo_cli.envs.spaces import check_action_space, check_obs_space, flatten_obs, to_env_action
from ppo_cli.envs.types import Step
from ppo_cli.errors import ConfigError


def is_multi_agent(env: gym.Env) -> bool:
    """A Gymnasium env whose action space is a Tuple: one element per agent."""
    return isinstance(env.action_space, gym.spaces.Tuple)


class GymnasiumMultiAgentEnv:
    """One Tuple-space Gymnasium env copy: agent ``i`` is element ``i`` of the Tuples."""

    has_env_state = False
    has_action_mask = False
    action_mask: np.ndarray | None = None

    def __init__(self, env: gym.Env, env_id: str, kwargs: dict[str, Any]):
        self.env = env
        obs_space, act_space = env.observation_space, env.action_space
        n = len(act_space.spaces)  # type: ignore[attr-defined]
        where = f"env.id={env_id!r}"
        if not isinstance(obs_space, gym.spaces.Tuple) or len(obs_space.spaces) != n:
            raise ConfigError(f"{where}: a Tuple action space of {n} agents needs a Tuple "
                              f"observation space of {n}, not {obs_space}")
        self.agents = [f"agent_{i}" for i in range(n)]
        self.num_agents = n
        self.observation_spaces = dict(zip(self.agents, obs_space.spaces, strict=True))
        self.action_spaces = dict(zip(self.agents, act_space.spaces,  # type: ignore[attr-defined]
                                      strict=True))
        self.obs_dims = [check_obs_space(self.observation_spaces[a], f"{where} agent {a!r}")
                         for a in self.agents]
        for a in self.agents:
            check_action_space(self.action_spaces[a], f"{where} agent {a!r}")
        self.obs_dim = max(self.obs_dims)
        self.state_dim = sum(self.obs_dims)
        self._alive = np.ones(n, dtype=bool)
        try:
            self.reset(seed=0)
        except Exception as e:
            raise construction_error(env_id, kwargs, e) from None

    def _arrays(self, raw: Sequence[Any]) -> tuple[np.ndarray, np.ndarray]:
        obs = np.zeros((self.num_agents, self.obs_dim), dtype=np.float32)
        for i, a in enumerate(self.agents):
            obs[i, :self.obs_dims[i]] = flatten_obs(self.observation_spaces[a], raw[i])
        state = np.concatenate([obs[i, :d] for i, d in enumerate(self.obs_dims)])
        return obs, state

    def _flags(self, x: Any) -> np.ndarray:
        """One flag for all agents, or one per agent -> ``[A]`` bool."""
        a = np.asarray(x, dtype=bool).reshape(-1)
        return np.broadcast_to(a, (self.num_agents,)).copy() if a.size == 1 else a

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raw, _ = self.env.reset(seed=seed)
        self._alive = np.ones(self.num_agents, dtype=bool)
        obs, state = self._arrays(raw)
        return obs, state, self._alive.copy()

    def step(self, actions: Sequence[np.ndarray]) -> Step:
        joint = tuple(to_env_action(self.action_spaces[a], actions[i])
                      for i, a in enumerate(self.agents))
        with warnings.catch_warnings():  # Gymnasium's env checker expects one float reward
            warnings.filterwarnings("ignore", message=".*reward returned by `step")
            raw, reward, terminated, truncated, _ = self.env.step(joint)
        was = self._alive
        rew = np.zeros(self.num_agents, dtype=np.float32)
        rew[:] = np.asarray(reward, dtype=np.float32).reshape(-1)  # a scalar: every agent's
        rew[~was] = 0.0
        term = self._flags(terminated) & was
        trunc = self._flags(truncated) & was & ~term
        self._alive = was & ~(term | trunc)
        obs, state = self._arrays(raw)
        return Step(obs, state, self._alive.copy(), rew, term, trunc,
                    done=not self._alive.any())

    def render(self) -> Any:
        return self.env.render()

    def close(self) -> None:
        self.env.close()
