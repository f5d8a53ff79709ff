"""Spaces: which observation and action spaces the trainer takes, and the conversions between
an env's own values and the trainer's arrays (flattened observations, 0-based actions, masks).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from ppo_cli.errors import ConfigError

SUPPORTED_OBS = ("Box (3-D Boxes are images: model.encoder), Discrete, MultiDiscrete, "
                 "MultiBinary and Dict/Tuple of these")
SUPPORTED_ACTIONS = "Discrete, MultiDiscrete (1-D), Box (1-D, finite bounds)"


def check_obs_space(space: gym.Space[Any], where: str) -> int:
    """Size of the flattened observation; a clear error for spaces that cannot be flattened."""
    if isinstance(space, gym.spaces.Dict | gym.spaces.Tuple):
        for sub in space.spaces.values() if isinstance(space, gym.spaces.Dict) else space.spaces:
            check_obs_space(sub, where)
    elif not isinstance(
        space,
        gym.spaces.Box | gym.spaces.Discrete | gym.spaces.MultiDiscrete | gym.spaces.MultiBinary,
    ):
        raise ConfigError(
            f"{where}: observation space {space} is not supported (supported: {SUPPORTED_OBS})"
        )
    return int(gym.spaces.flatdim(space))


def check_action_space(space: gym.Space[Any], where: str) -> None:
    ok = isinstance(space, gym.spaces.Discrete) or (
        isinstance(space, gym.spaces.MultiDiscrete) and len(space.shape) == 1) or (
        isinstance(space, gym.spaces.Box) and len(space.shape) == 1
        and bool(np.all(np.isfinite(space.low))) and bool(np.all(np.isfinite(space.high))))
    if not ok:
        raise ConfigError(
            f"{where}: action space {space} is not supported yet (supported: {SUPPORTED_ACTIONS})"
        )


def action_shape(space: gym.Space[Any]) -> tuple[int, ...]:
    """Shape of one agent's action in the trainer's arrays: ``()`` or ``(dims,)``."""
    if isinstance(space, gym.spaces.Box | gym.spaces.MultiDiscrete):
        return tuple(space.shape)
    return ()


def numpy_actions(actions: Sequence[Any]) -> list[np.ndarray]:
    """Per-agent actions as numpy arrays (the trainer's are tensors, maybe on a GPU): what the
    Python env adapters take. One copy per agent, not per env copy."""
    return [x.cpu().numpy() if hasattr(x, "cpu") else np.asarray(x) for x in actions]


def to_env_action(space: gym.Space[Any], action: np.ndarray) -> Any:
    """One agent's action as the env takes it. The trainer's actions are 0-based indices
    (Discrete, MultiDiscrete: the space's ``start`` is added here) or unclipped Gaussian
    samples (Box: clipped to the bounds here)."""
    if isinstance(space, gym.spaces.Box):
        return box_action(space, action)
    if isinstance(space, gym.spaces.MultiDiscrete):
        return (np.asarray(action, dtype=np.int64) + space.start).astype(space.dtype)
    assert isinstance(space, gym.spaces.Discrete)
    return _discrete_action(int(space.start), action)


def box_action(space: gym.spaces.Box, action: Any) -> np.ndarray:
    """A Gaussian sample (one copy's, or a batch of them) as a Box takes it: clipped to the
    bounds, and for an integer Box rounded to the nearest whole action (a cast alone would
    truncate, and all but never reach the upper bound)."""
    if np.issubdtype(space.dtype, np.integer):
        whole = np.rint(np.asarray(action, dtype=np.float64))
        return np.clip(whole, space.low, space.high).astype(space.dtype)
    return np.clip(np.asarray(action, dtype=space.dtype), space.low, space.high)


def _discrete_action(start: int, action: np.ndarray) -> int:
    return int(action) + start


def env_action_of(space: gym.Space[Any]) -> Any:
    """:func:`to_env_action` for one space, as a function of the action alone (a Discrete
    space's is ``int(action) + start``, without the checks of the space's type at each step);
    it pickles, as the env copies that hold it must."""
    if isinstance(space, gym.spaces.Discrete):
        return functools.partial(_discrete_action, int(space.start))
    return functools.partial(to_env_action, space)


def sample_action(space: gym.Space[Any], legal: np.ndarray | None = None) -> np.ndarray:
    """A uniformly random (legal, where ``legal`` masks a Discrete space) action from the
    seeded space, in the trainer's form (see :func:`to_env_action`)."""
    if legal is not None and isinstance(space, gym.spaces.Discrete):
        sample = np.asarray(space.sample(mask=legal.astype(np.int8)))
    else:
        sample = np.asarray(space.sample())
    if isinstance(space, gym.spaces.Discrete | gym.spaces.MultiDiscrete):
        return sample - space.start
    return sample


def flatten_obs(space: gym.Space[Any], obs: Any) -> np.ndarray:
    if isinstance(space, gym.spaces.Box):
        return np.asarray(obs, dtype=np.float32).reshape(-1)
    return np.asarray(gym.spaces.flatten(space, obs), dtype=np.float32)


def mask_spec(space: gym.Space[Any]) -> tuple[gym.Space[Any], bool]:
    """(the observation part of a space, whether its observations carry ``action_mask``):
    PettingZoo's convention is a Dict with ``observation`` and ``action_mask``."""
    if isinstance(space, gym.spaces.Dict) and {"observation", "action_mask"} <= set(space.spaces):
        return space["observation"], True
    return space, False


def split_obs(raw: Any, info: Any, mask_in_obs: bool) -> tuple[Any, np.ndarray | None]:
    """(the observation proper, the action mask from the observation or ``info``, or None)."""
    if mask_in_obs:
        return raw["observation"], np.asarray(raw["action_mask"], dtype=bool)
    mask = info.get("action_mask") if isinstance(info, dict) else None
    return raw, None if mask is None else np.asarray(mask, dtype=bool)


def check_mask_space(action_space: gym.Space[Any], where: str) -> int:
    if not isinstance(action_space, gym.spaces.Discrete):
        raise ConfigError(f"{where}: action masks are supported for Discrete actions only, "
                          f"not {action_space}")
    return int(action_space.n)


@dataclass
class AgentSpaces:
    """A PettingZoo env's agents (``possible_agents``, in order) and their spaces, checked:
    the observation proper of each (without an ``action_mask`` entry), whether its
    observations carry the mask, and its flattened width."""

    agents: list[str]
    index: dict[str, int]
    observation_spaces: dict[str, gym.Space[Any]]
    action_spaces: dict[str, gym.Space[Any]]
    inner: dict[str, gym.Space[Any]]
    mask_in_obs: dict[str, bool]
    obs_dims: list[int]


def agent_spaces(env: Any, env_id: str, kwargs: dict[str, Any]) -> AgentSpaces:
    """The agents and spaces of a parallel or AEC env (ConfigError for no agents or a space
    the trainer does not take, naming the agent)."""
    agents = list(env.possible_agents)
    if not agents:
        raise ConfigError(f"env.id={env_id!r} with env.kwargs={kwargs!r}: no agents")
    out = AgentSpaces(agents, {a: i for i, a in enumerate(agents)},
                      {a: env.observation_space(a) for a in agents},
                      {a: env.action_space(a) for a in agents}, {}, {}, [])
    for a in agents:
        where = f"env.id={env_id!r} agent {a!r}"
        out.inner[a], out.mask_in_obs[a] = mask_spec(out.observation_spaces[a])
        out.obs_dims.append(check_obs_space(out.inner[a], where))
        check_action_space(out.action_spaces[a], where)
    return out


def state_space(envs: Any) -> gym.Space[Any]:
    """The global state's space, for the critic's encoder: the env's own (``state_space``,
    where the adapter reads ``env.state()``), else every agent's observation concatenated in
    agent order (a Tuple: its flattened layout is the state's). Where that layout's width is not
    the state's, a flat Box of the state's width (no image parts: the critic's MLP)."""
    own = getattr(envs, "state_space", None)
    space = own if own is not None else gym.spaces.Tuple(
        [mask_spec(envs.observation_spaces[a])[0] for a in envs.agents])
    if gym.spaces.flatdim(space) != envs.state_dim:
        return gym.spaces.Box(-np.inf, np.inf, (envs.state_dim,), np.float32)
    return space
