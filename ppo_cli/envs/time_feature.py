"""``env.time_feature``: the share of the episode's step limit used so far, ``t / T``, as one
more observation column of every agent and one more global-state column (Pardo et al. 2018,
"Time Limits in Reinforcement Learning"; Gymnasium's ``TimeAwareObservation`` for one agent).

An env cut off at a fixed horizon is not Markov in its observation alone: the same
observation is worth less one step before the limit than at the start. With the time in the
input, the critic can tell the two apart, so the time limit can be the task's end
(``algo.bootstrap_truncated=false``) while ``algo.gae_lambda`` below 1 stays unbiased.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from ppo_cli.envs.types import AgentEnv, Step
from ppo_cli.errors import ConfigError


def widened(space: gym.Space[Any]) -> gym.spaces.Box:
    """A 1-D Box with one more entry in [0, 1] at its end."""
    assert isinstance(space, gym.spaces.Box) and len(space.shape) == 1
    return gym.spaces.Box(np.append(space.low, 0.0).astype(np.float32),
                          np.append(space.high, 1.0).astype(np.float32), dtype=np.float32)


class TimeFeatureEnv:
    """An :class:`AgentEnv` with ``t / T`` after each agent's own observation columns (column
    ``obs_dims[i]`` of its row, so that agents of different widths each keep it in their own
    slice) and at the end of the global state. ``t`` counts the steps since the last reset."""

    _col: int | None = None  # absent from an env copy pickled by an older run: fancy indexing

    def __init__(self, env: AgentEnv, horizon: int):
        for agent, space in env.observation_spaces.items():
            if not (isinstance(space, gym.spaces.Box) and len(space.shape) == 1):
                raise ConfigError(f"env.time_feature=true: needs flat (1-D Box) observations; "
                                  f"{agent}'s is {space} (set it false)")
        self.env, self.horizon, self.t = env, horizon, 0
        self.agents = list(env.agents)
        self.obs_dims = [d + 1 for d in env.obs_dims]
        self.obs_dim = max(self.obs_dims)
        self.state_dim = env.state_dim + 1
        self.observation_spaces = {a: widened(s) for a, s in env.observation_spaces.items()}
        self.action_spaces = env.action_spaces
        self.has_env_state = env.has_env_state
        self.has_action_mask = env.has_action_mask
        # each agent's row and time column; every agent's final observation carries the time
        self._rows, self._cols = np.arange(len(self.agents)), np.asarray(env.obs_dims)
        # agents alike in width have their time in one column: a slice, not a fancy index
        self._col = env.obs_dims[0] if len(set(env.obs_dims)) == 1 else None
        self._everyone = np.ones(len(self.agents), dtype=bool)

    @property
    def action_mask(self) -> np.ndarray | None:
        return self.env.action_mask

    def _obs(self, obs: np.ndarray, alive: np.ndarray) -> np.ndarray:
        out = np.zeros((len(self.agents), self.obs_dim), dtype=np.float32)
        out[:, :obs.shape[1]] = obs
        time = alive * np.float32(self.t / self.horizon)
        if self._col is not None:
            out[:, self._col] = time
        else:
            out[self._rows, self._cols] = time
        return out

    def _state(self, state: np.ndarray) -> np.ndarray:
        out = np.empty(state.shape[0] + 1, dtype=np.float32)
        out[:-1] = state
        out[-1] = self.t / self.horizon
        return out

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        obs, state, alive = self.env.reset(seed=seed)
        self.t = 0
        return self._obs(obs, alive), self._state(state), alive

    def step(self, actions: Sequence[np.ndarray]) -> Step:
        s = self.env.step(actions)  # a new Step each call: widened in place
        self.t += 1
        if s.final_obs is not None:
            s.final_obs = self._obs(s.final_obs, self._everyone)
        elif (s.terminated | s.truncated).any():
            # the env bootstraps from obs (no final_obs of its own), where an agent that ended
            # is no longer alive: its final observation still carries the time
            s.final_obs = self._obs(s.obs, self._everyone)
        if s.final_state is not None:
            s.final_state = self._state(s.final_state)
        s.obs, s.state = self._obs(s.obs, s.alive), self._state(s.state)
        return s

    def render(self) -> Any:
        return self.env.render()

    def close(self) -> None:
        self.env.close()

    def __getattr__(self, name: str) -> Any:  # what else the trainer reads of the adapter
        if name == "env" or name.startswith("__"):  # not set yet (unpickling)
            raise AttributeError(name)
        return getattr(self.env, name)
