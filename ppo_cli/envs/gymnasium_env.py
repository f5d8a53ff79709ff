"""Gymnasium adapter: a single-agent env as the one-agent case of the array interface."""

from __future__ import annotations

import importlib
from typing import Any

import gymnasium as gym
import numpy as np

from ppo_cli.envs.base import Step, check_action_space, check_obs_space, flatten_obs
from ppo_cli.errors import ConfigError


def _import_attr(path: str, key: str) -> Any:
    """Resolve ``"pkg.module:name"``; raise ConfigError naming ``key`` when it does not exist."""
    module_name, _, attr = path.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as e:
        raise ConfigError(f"{key}={path!r}: cannot import module {module_name!r} ({e})") from None
    if not hasattr(module, attr):
        raise ConfigError(f"{key}={path!r}: module {module_name!r} has no attribute {attr!r}")
    return getattr(module, attr)


def make_gymnasium(env_id: str, kwargs: dict[str, Any], max_episode_steps: int | None) -> gym.Env:
    """Build a gymnasium env from a registered id or a ``pkg.module:EnvClass`` path."""
    _, sep, attr = env_id.partition(":")
    if sep and attr.isidentifier():
        cls = _import_attr(env_id, "env.id")
        if not (isinstance(cls, type) and issubclass(cls, gym.Env)):
            raise ConfigError(f"env.id={env_id!r}: {cls!r} is not a gymnasium.Env subclass")
        try:
            env = cls(**kwargs)
        except TypeError as e:
            raise ConfigError(f"env.kwargs={kwargs!r}: rejected by {env_id} ({e})") from None
        if max_episode_steps is not None:
            env = gym.wrappers.TimeLimit(env, max_episode_steps)
        return env
    try:
        return gym.make(env_id, max_episode_steps=max_episode_steps, **kwargs)
    except gym.error.Error as e:
        raise ConfigError(f"env.id={env_id!r}: not a registered Gymnasium env ({e})") from None
    except ModuleNotFoundError as e:
        raise ConfigError(f"env.id={env_id!r}: cannot import its module ({e})") from None
    except TypeError as e:
        raise ConfigError(f"env.kwargs={kwargs!r}: rejected by {env_id} ({e})") from None


class GymnasiumEnv:
    """One gymnasium env copy; ``A = 1`` and the global state is the observation."""

    agents = ["agent_0"]
    has_env_state = False

    def __init__(self, env_id: str, kwargs: dict[str, Any], max_episode_steps: int | None = None):
        self.env = make_gymnasium(env_id, kwargs, max_episode_steps)
        where = f"env.id={env_id!r}"
        self._obs_space = self.env.observation_space
        self.obs_dim = check_obs_space(self._obs_space, where)
        check_action_space(self.env.action_space, where)
        self.state_dim = self.obs_dim
        self.observation_spaces = {"agent_0": self._obs_space}
        self.action_spaces = {"agent_0": self.env.action_space}
        self._alive = np.ones(1, dtype=bool)

    def _obs(self, raw: Any) -> np.ndarray:
        return flatten_obs(self._obs_space, raw)[None]

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raw, _ = self.env.reset(seed=seed)
        obs = self._obs(raw)
        return obs, obs[0], self._alive

    def step(self, actions: np.ndarray) -> Step:
        raw, reward, terminated, truncated, _ = self.env.step(actions[0].item())
        obs = self._obs(raw)
        term = bool(terminated)
        trunc = bool(truncated) and not term
        return Step(
            obs=obs,
            state=obs[0],
            alive=self._alive,
            reward=np.array([reward], dtype=np.float32),
            terminated=np.array([term]),
            truncated=np.array([trunc]),
            done=term or trunc,
        )

    def close(self) -> None:
        self.env.close()
