"""Envs, laid out by role: :mod:`~ppo_cli.envs.types` (the interface and its step types),
:mod:`~ppo_cli.envs.spaces` (supported spaces and conversions), :mod:`~ppo_cli.envs.loading`
(ids, class paths, versions), :mod:`~ppo_cli.envs.vector` (copies side by side or in worker
processes), and one adapter file per family: :mod:`~ppo_cli.envs.gymnasium_env`,
:mod:`~ppo_cli.envs.pettingzoo_env` (with :mod:`~ppo_cli.envs.mpe2_fast`),
:mod:`~ppo_cli.envs.aec_env` (turn-based games) and
:mod:`~ppo_cli.envs.vmas_env`. This module builds them from an :class:`EnvConfig`."""

from __future__ import annotations

import functools
from typing import Any

from ppo_cli.config import EnvConfig, horizon_of
from ppo_cli.envs.types import AgentEnv, VectorEnv
from ppo_cli.envs.vector import SubprocVectorEnv, SyncVectorEnv
from ppo_cli.errors import ConfigError


def make_env(cfg: EnvConfig) -> AgentEnv:
    """One env copy of the configured family (with ``env.time_feature``, the time column
    added: :mod:`~ppo_cli.envs.time_feature`)."""
    env = _make_env(cfg)
    if not cfg.time_feature:
        return env
    from ppo_cli.envs.time_feature import TimeFeatureEnv

    horizon = horizon_of(cfg)
    assert horizon is not None  # config.validate refuses the feature without one
    return TimeFeatureEnv(env, horizon)  # type: ignore[return-value]


def _make_env(cfg: EnvConfig) -> AgentEnv:
    if cfg.family == "gymnasium":
        from ppo_cli.envs.gymnasium_env import make_gymnasium_env

        return make_gymnasium_env(cfg.id, dict(cfg.kwargs), cfg.max_episode_steps,
                                  cfg.wrappers)
    if cfg.family == "pettingzoo":
        from ppo_cli.envs.pettingzoo_env import PettingZooEnv

        return PettingZooEnv(cfg.id, dict(cfg.kwargs), cfg.state, cfg.wrappers)
    if cfg.family == "aec":
        from ppo_cli.envs.aec_env import TurnBasedEnv

        return TurnBasedEnv(cfg.id, dict(cfg.kwargs))
    if cfg.family == "vmas":
        from ppo_cli.envs.vmas_env import VmasEnv

        return VmasEnv(cfg.id, dict(cfg.kwargs), cfg.max_episode_steps)
    raise ConfigError(f"env.family={cfg.family!r}: must be gymnasium, pettingzoo, aec or vmas")


def is_batched(cfg: EnvConfig) -> bool:
    """The env family simulates its copies as one batch (VMAS): training and evaluation run
    on one batched env rather than on copies of a single env."""
    return cfg.family == "vmas"


def evaluates_in_batch(cfg: EnvConfig) -> bool:
    """Evaluation runs on one vector env whose copies step as one batch: a batched family
    (VMAS), or a Gymnasium env that trains on its own vectorized implementation
    (``env.vectorization=native``, e.g. CartPole's numpy ``CartPoleVectorEnv``), where one
    batched step costs about what one step of a single copy does."""
    return is_batched(cfg) or cfg.vectorization == "native"


def make_vector_env(cfg: EnvConfig, num_envs: int | None = None,
                    device: Any = "cpu") -> VectorEnv:
    """``num_envs`` (default ``env.num_envs``) copies of the configured env; a VMAS batch
    lives on ``device`` (the other families' arrays are numpy, on the CPU)."""
    n = num_envs or cfg.num_envs
    if cfg.family == "vmas":
        if cfg.vectorization not in ("sync", "native"):
            raise ConfigError(f"env.vectorization={cfg.vectorization!r}: a VMAS env is one "
                              "batch already; leave env.vectorization at sync")
        from ppo_cli.envs.vmas_env import VmasVectorEnv

        return VmasVectorEnv(cfg.id, dict(cfg.kwargs), n, cfg.max_episode_steps,
                             device)  # type: ignore[return-value]
    if cfg.vectorization == "native":
        if cfg.family != "gymnasium":
            raise ConfigError("env.vectorization='native': only for env.family=gymnasium")
        from ppo_cli.envs.gymnasium_env import GymnasiumNativeVectorEnv

        return GymnasiumNativeVectorEnv(cfg.id, dict(cfg.kwargs), n, cfg.max_episode_steps)
    if cfg.vectorization == "subprocess":
        make_env(cfg).close()  # fail here, in this process, with a clear error
        return SubprocVectorEnv(functools.partial(make_env, cfg), n, cfg.num_workers)
    return SyncVectorEnv([make_env(cfg) for _ in range(n)])


__all__ = ["AgentEnv", "SubprocVectorEnv", "SyncVectorEnv", "VectorEnv", "evaluates_in_batch",
           "is_batched", "make_env", "make_vector_env"]
