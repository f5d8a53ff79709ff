"""Gymnasium adapter: a single-agent env as the one-agent case of the array interface."""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from ppo_cli.envs.loading import construction_error, import_attr, sibling_ids
from ppo_cli.envs.spaces import (
    box_action,
    check_action_space,
    check_mask_space,
    check_obs_space,
    flatten_obs,
    mask_spec,
    numpy_actions,
    split_obs,
    to_env_action,
)
from ppo_cli.envs.types import Episode, Step, VecStep
from ppo_cli.errors import ConfigError


def make_gymnasium(env_id: str, kwargs: dict[str, Any], max_episode_steps: int | None) -> gym.Env:
    """Build a gymnasium env from a registered id or a ``pkg.module:EnvClass`` path."""
    _, sep, attr = env_id.partition(":")
    if sep and attr.isidentifier():
        cls = import_attr(env_id, "env.id")
        if not (isinstance(cls, type) and issubclass(cls, gym.Env)):
            raise ConfigError(f"env.id={env_id!r}: {cls!r} is not a gymnasium.Env subclass")
        try:
            env = cls(**kwargs)
        except Exception as e:
            raise construction_error(env_id, kwargs, e) from None
        if max_episode_steps is not None:
            env = gym.wrappers.TimeLimit(env, max_episode_steps)
        return env
    try:
        with warnings.catch_warnings(record=True) as caught:  # shown only if the env builds
            env = gym.make(env_id, max_episode_steps=max_episode_steps, **kwargs)
        for w in caught:
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
        return env
    except gym.error.DependencyNotInstalled as e:
        box2d = "box2d" in str(e).lower()
        hint = "; install the extra: pip install 'ppo_cli[box2d]'" if box2d else ""
        raise ConfigError(f"env.id={env_id!r}: a package it needs is not installed ({e}){hint}"
                          ) from None
    except gym.error.Error as e:
        other = sibling_ids(env_id)
        if other:
            raise ConfigError(f"env.id={env_id!r}: {other}") from None
        raise ConfigError(f"env.id={env_id!r}: not a registered Gymnasium env ({e}); an env "
                          "that its package registers when imported takes the package first, "
                          "as env.id=minigrid:MiniGrid-Empty-5x5-v0") from None
    except ModuleNotFoundError as e:
        raise ConfigError(f"env.id={env_id!r}: cannot import its module ({e})") from None
    except Exception as e:
        raise construction_error(env_id, kwargs, e) from None


def wrapped(env_id: str, kwargs: dict[str, Any], max_episode_steps: int | None,
            wrappers: Sequence[Any] = ()) -> gym.Env:
    """The env with ``env.wrappers`` applied in order."""
    env = make_gymnasium(env_id, kwargs, max_episode_steps)
    if wrappers:
        from ppo_cli.envs.wrappers import apply_wrappers

        env = apply_wrappers(env, wrappers)
    return env


def make_gymnasium_env(env_id: str, kwargs: dict[str, Any], max_episode_steps: int | None,
                       wrappers: Sequence[Any] = ()) -> Any:
    """One env copy of the gymnasium family: a single-agent env (:class:`GymnasiumEnv`), or
    a multi-agent one with Tuple spaces, one element per agent
    (:class:`~ppo_cli.envs.gymma_env.GymnasiumMultiAgentEnv`)."""
    from ppo_cli.envs.gymma_env import GymnasiumMultiAgentEnv, is_multi_agent

    env = wrapped(env_id, kwargs, max_episode_steps, wrappers)
    if is_multi_agent(env):
        return GymnasiumMultiAgentEnv(env, env_id, kwargs)
    return GymnasiumEnv(env_id, kwargs, max_episode_steps, wrappers, env=env)


class GymnasiumEnv:
    """One gymnasium env copy; ``A = 1`` and the global state is the observation."""

    agents = ["agent_0"]
    has_env_state = False

    def __init__(self, env_id: str, kwargs: dict[str, Any], max_episode_steps: int | None = None,
                 wrappers: Sequence[Any] = (), env: gym.Env | None = None):
        self.env = env if env is not None else wrapped(env_id, kwargs, max_episode_steps,
                                                       wrappers)
        where = f"env.id={env_id!r}"
        self._obs_space, self._mask_in_obs = mask_spec(self.env.observation_space)
        self.obs_dim = check_obs_space(self._obs_space, where)
        self.obs_dims = [self.obs_dim]
        check_action_space(self.env.action_space, where)
        self.state_dim = self.obs_dim
        self.observation_spaces = {"agent_0": self.env.observation_space}
        self.action_spaces = {"agent_0": self.env.action_space}
        self._alive = np.ones(1, dtype=bool)
        self.action_mask: np.ndarray | None = None
        self.has_action_mask = False
        self._n_actions = 1
        try:
            self.reset(seed=0)  # masks may come in info only: look once
        except Exception as e:
            raise construction_error(env_id, kwargs, e) from None
        self.has_action_mask = self.action_mask is not None
        if self.has_action_mask:
            self._n_actions = check_mask_space(self.env.action_space, where)

    def _obs(self, raw: Any, info: Any) -> np.ndarray:
        raw, mask = split_obs(raw, info, self._mask_in_obs)
        if mask is None and self.has_action_mask:  # this step's info carries none: all legal
            mask = np.ones(self._n_actions, dtype=bool)
        self.action_mask = None if mask is None else mask[None]
        return flatten_obs(self._obs_space, raw)[None]

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raw, info = self.env.reset(seed=seed)
        obs = self._obs(raw, info)
        return obs, obs[0], self._alive

    def step(self, actions: Sequence[np.ndarray]) -> Step:
        raw, reward, terminated, truncated, info = self.env.step(
            to_env_action(self.env.action_space, actions[0]))
        obs = self._obs(raw, info)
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

    def render(self) -> Any:
        return self.env.render()

    def close(self) -> None:
        self.env.close()


class GymnasiumNativeVectorEnv:
    """A gymnasium env's own vectorized implementation (``gym.make_vec(...,
    vectorization_mode="vector_entry_point")``, e.g. CartPole's numpy ``CartPoleVectorEnv``).

    Gymnasium 1.x vector envs autoreset on the *next* step: the step after an episode ends
    ignores its action and returns the first observation of the next episode with reward 0.
    Here that step's row is marked ``alive = False``, so the trainer masks it out of the loss
    exactly as it masks an agent that has left an episode.
    """

    agents = ["agent_0"]
    num_agents = 1
    has_action_mask = False
    action_mask: np.ndarray | None = None

    def __init__(self, env_id: str, kwargs: dict[str, Any], num_envs: int,
                 max_episode_steps: int | None = None):
        from gymnasium.vector import AutoresetMode

        extra: dict[str, Any] = dict(kwargs)
        if max_episode_steps is not None:
            extra["max_episode_steps"] = max_episode_steps
        try:
            self.env = gym.make_vec(env_id, num_envs=num_envs,
                                    vectorization_mode="vector_entry_point", **extra)
        except gym.error.Error as e:
            raise ConfigError(
                f"env.vectorization='native': {env_id!r} has no vectorized implementation of "
                f"its own ({e}); use env.vectorization=sync or subprocess") from None
        except ModuleNotFoundError as e:
            raise ConfigError(f"env.id={env_id!r}: cannot import its module ({e})") from None
        except Exception as e:
            raise construction_error(env_id, kwargs, e) from None
        mode = self.env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        if mode != AutoresetMode.NEXT_STEP:
            raise ConfigError(f"env.vectorization='native': {env_id!r} autoresets in mode "
                              f"{mode}; only next-step autoreset is supported")
        where = f"env.id={env_id!r}"
        self._obs_space = self.env.single_observation_space
        if not isinstance(self._obs_space, gym.spaces.Box):
            raise ConfigError(f"env.vectorization='native': {where} needs a Box observation")
        self.obs_dim = check_obs_space(self._obs_space, where)
        self.obs_dims = [self.obs_dim]
        self.state_dim = self.obs_dim
        self.action_space = self.env.single_action_space
        check_action_space(self.action_space, where)
        self.observation_spaces: dict[str, gym.Space[Any]] = {"agent_0": self._obs_space}
        self.action_spaces: dict[str, gym.Space[Any]] = {"agent_0": self.action_space}
        self.num_envs = num_envs
        _, info = self.env.reset(seed=0)
        if isinstance(info, dict) and "action_mask" in info:
            raise ConfigError(f"env.vectorization='native': {env_id!r} gives action masks, which "
                              "only env.vectorization=sync or subprocess pass on")
        self._prev_done = np.zeros(num_envs, dtype=bool)
        self._returns = np.zeros(num_envs)
        self._lengths = np.zeros(num_envs, dtype=np.int64)

    def reset(self, seeds: Sequence[int | None]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raw, _ = self.env.reset(seed=seeds[0])
        obs = np.asarray(raw, dtype=np.float32).reshape(self.num_envs, 1, -1)
        self._prev_done[:] = False
        self._returns[:] = 0.0
        self._lengths[:] = 0
        return obs, obs[:, 0], np.ones((self.num_envs, 1), dtype=bool)

    def step(self, actions: Sequence[np.ndarray]) -> VecStep:
        act = numpy_actions(actions)[0]
        if isinstance(self.action_space, gym.spaces.Box):
            act = box_action(self.action_space, act)
        elif isinstance(self.action_space, gym.spaces.Discrete | gym.spaces.MultiDiscrete):
            act = act + self.action_space.start  # the trainer's actions are 0-based
        raw, reward, terminated, truncated, _ = self.env.step(act)
        obs = np.asarray(raw, dtype=np.float32).reshape(self.num_envs, 1, -1)
        valid = ~self._prev_done  # rows that were real steps, not the autoreset step
        term = np.asarray(terminated, dtype=bool) & valid
        trunc = np.asarray(truncated, dtype=bool) & valid & ~term
        done = term | trunc
        reward = np.where(valid, reward, 0.0).astype(np.float32)
        self._returns += reward
        self._lengths += valid
        episodes = [Episode(float(self._returns[i]), float(self._returns[i]),
                            int(self._lengths[i]), self._returns[i:i + 1].copy(), index=int(i),
                            terminated=bool(term[i]))
                    for i in np.flatnonzero(done)]
        self._returns[done] = 0.0
        self._lengths[done] = 0
        self._prev_done = done
        state = obs[:, 0]
        return VecStep(obs=obs, state=state, alive=~done[:, None], reward=reward[:, None],
                       terminated=term[:, None], truncated=trunc[:, None], final_obs=obs,
                       final_state=state, done=done, episodes=episodes)

    def close(self) -> None:
        self.env.close()
