"""Env adapters (one per family) and vectorization; see :mod:`ppo_cli.envs.base`."""

from __future__ import annotations

import functools

from ppo_cli.config import EnvConfig
from ppo_cli.envs.base import AgentEnv
from ppo_cli.envs.vector import SubprocVectorEnv, SyncVectorEnv, VectorEnv
from ppo_cli.errors import ConfigError


def make_env(cfg: EnvConfig) -> AgentEnv:
    """One env copy of the configured family."""
    if cfg.family == "gymnasium":
        from ppo_cli.envs.gymnasium_env import GymnasiumEnv

        return GymnasiumEnv(cfg.id, dict(cfg.kwargs), cfg.max_episode_steps)
    if cfg.family == "pettingzoo":
        from ppo_cli.envs.pettingzoo_env import PettingZooEnv

        return PettingZooEnv(cfg.id, dict(cfg.kwargs), cfg.state)
    raise ConfigError(f"env.family={cfg.family!r}: must be gymnasium or pettingzoo")


def make_vector_env(cfg: EnvConfig, num_envs: int | None = None) -> VectorEnv:
    n = num_envs or cfg.num_envs
    if cfg.vectorization == "native":
        if cfg.family != "gymnasium":
            raise ConfigError("env.vectorization='native': only for env.family=gymnasium")
        from ppo_cli.envs.gymnasium_env import GymnasiumNativeVectorEnv

        return GymnasiumNativeVectorEnv(cfg.id, dict(cfg.kwargs), n, cfg.max_episode_steps)
    if cfg.vectorization == "subprocess":
        make_env(cfg).close()  # fail here, in this process, with a clear error
        return SubprocVectorEnv(functools.partial(make_env, cfg), n, cfg.num_workers)
    return SyncVectorEnv([make_env(cfg) for _ in range(n)])


__all__ = ["AgentEnv", "SubprocVectorEnv", "SyncVectorEnv", "VectorEnv", "make_env",
           "make_vector_env"]
