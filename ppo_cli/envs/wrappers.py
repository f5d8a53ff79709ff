"""Env wrappers from config (``env.wrappers``), and the wrappers the presets use.

Each entry of ``env.wrappers`` is a wrapper path (``gymnasium.wrappers.TimeAwareObservation``
or ``pkg.module:Class``) or a mapping ``{_target_: <path>, <kwarg>: <value>, ...}`` as Hydra's
``instantiate`` writes it; they wrap each env copy in order, inside out (the first entry is
applied first). A Gymnasium env takes ``gymnasium.Wrapper`` classes (after its TimeLimit); a
PettingZoo env takes any callable that returns a PettingZoo env from one, as SuperSuit's
wrappers are (``supersuit.color_reduction_v0``, ``supersuit.resize_v1``,
``supersuit.frame_stack_v1``), applied to the parallel env
(:func:`ppo_cli.envs.pettingzoo_env.apply_pettingzoo_wrappers`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from ppo_cli.envs.loading import import_attr, module_attr
from ppo_cli.errors import ConfigError


def wrapper_specs(specs: Sequence[Any]) -> list[tuple[str, str, dict[str, Any]]]:
    """``env.wrappers`` as ``(key, class path, kwargs)``; a malformed entry is one line naming
    it (``env.wrappers[1]``)."""
    out: list[tuple[str, str, dict[str, Any]]] = []
    for i, spec in enumerate(specs):
        key = f"env.wrappers[{i}]"
        if isinstance(spec, str):
            out.append((key, spec, {}))
            continue
        if not isinstance(spec, dict) or not isinstance(spec.get("_target_"), str):
            raise ConfigError(f"{key}={spec!r}: must be a wrapper class path or "
                              "{_target_: <class path>, <kwarg>: <value>, ...}")
        out.append((key, spec["_target_"], {k: v for k, v in spec.items() if k != "_target_"}))
    return out


def resolve(path: str, key: str) -> Any:
    """What ``pkg.module.name`` or ``pkg.module:name`` names; one line naming ``key`` where
    it does not exist."""
    if ":" in path:
        return import_attr(path, key)
    module, _, name = path.rpartition(".")
    if not module:
        raise ConfigError(f"{key}={path!r}: give the wrapper's module too "
                          "(gymnasium.wrappers.TimeAwareObservation)")
    return module_attr(module, name, key, path)


def wrapper_class(path: str, key: str) -> type[gym.Wrapper[Any, Any, Any, Any]]:
    """The class at ``pkg.module.Class`` or ``pkg.module:Class``; one line naming ``key``
    unless it is a Gymnasium wrapper."""
    cls = resolve(path, key)
    if not (isinstance(cls, type) and issubclass(cls, gym.Wrapper)):
        raise ConfigError(f"{key}={path!r}: {cls!r} is not a gymnasium.Wrapper")
    return cls


def apply_wrappers(env: gym.Env[Any, Any], specs: Sequence[Any]) -> gym.Env[Any, Any]:
    """``env`` inside each wrapper of ``specs`` in order; a wrapper that cannot be built with
    its kwargs is one line naming it."""
    for key, path, kwargs in wrapper_specs(specs):
        cls = wrapper_class(path, key)
        try:
            env = cls(env, **kwargs)
        except Exception as e:
            what = f"{type(e).__name__}: {e}".splitlines()[0]
            raise ConfigError(f"{key}={path!r} with {kwargs!r}: the wrapper failed to "
                              f"build ({what})") from None
    return env


class KeepObservation(gym.ObservationWrapper[Any, Any, Any]):
    """Only the entries ``indices`` of a 1-D Box observation: ``indices=[0, 2]`` turns
    CartPole into CartPoleNoVel (position and angle, no velocities), as rl-baselines3-zoo's
    ``MaskVelocityWrapper`` does, so that the task needs memory."""

    def __init__(self, env: gym.Env[Any, Any], indices: Sequence[int]):
        super().__init__(env)
        space = env.observation_space
        if not (isinstance(space, gym.spaces.Box) and len(space.shape) == 1):
            raise ValueError(f"needs a 1-D Box observation, not {space}")
        self.indices = np.asarray(list(indices), dtype=np.int64)
        if not len(self.indices) or self.indices.min() < 0 or self.indices.max() >= space.shape[0]:
            raise ValueError(f"indices={list(indices)} outside the {space.shape[0]} entries")
        self.observation_space = gym.spaces.Box(space.low[self.indices],
                                                space.high[self.indices], dtype=space.dtype)

    def observation(self, observation: Any) -> Any:
        return observation[self.indices]
