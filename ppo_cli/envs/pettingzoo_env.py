"""PettingZoo adapter: a ParallelEnv (or a parallelizable AEC env) in array form.

Agents are ``env.possible_agents`` in a fixed order. An agent that is not in ``env.agents``
(it left the episode, or has not joined yet) gets a zero observation, zero reward and
``alive = False``, and the trainer masks it out of the loss.
"""

from __future__ import annotations

import functools
import logging
from collections import defaultdict
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from ppo_cli.envs.loading import construction_error, env_factory
from ppo_cli.envs.mpe2_fast import FastMpe2Env, raw_env_class
from ppo_cli.envs.spaces import (
    agent_spaces,
    check_mask_space,
    env_action_of,
    flatten_obs,
    split_obs,
)
from ppo_cli.envs.types import Step
from ppo_cli.envs.wrappers import resolve, wrapper_specs
from ppo_cli.errors import ConfigError

log = logging.getLogger(__name__)


def make_parallel(env_id: str, kwargs: dict[str, Any], wrappers: Sequence[Any] = (),
                  fast: bool = True) -> Any:
    """Build a ParallelEnv from a module path (``mpe2.simple_spread_v4``) or a factory path,
    inside ``env.wrappers`` (SuperSuit's); an mpe2 scenario without wrappers steps through
    :class:`~ppo_cli.envs.mpe2_fast.FastMpe2Env`, and an AEC env through
    :func:`aec_as_parallel`, each equal to its ``parallel_env()`` step for step."""
    try:
        from pettingzoo import AECEnv, ParallelEnv
    except ImportError as e:
        raise ConfigError(
            f"env.family='pettingzoo': {e}; install the extra: pip install 'ppo_cli[pettingzoo]'"
        ) from None

    if wrappers:
        # SuperSuit wraps PettingZoo's own env classes: not FastMpe2Env
        return apply_pettingzoo_wrappers(make_parallel(env_id, kwargs, fast=False), wrappers)
    raw = raw_env_class(env_id) if fast else None
    if raw is not None:  # an mpe2 scenario: its raw env, all agents stepped at once
        try:
            return FastMpe2Env(raw(**kwargs))
        except Exception as e:
            raise construction_error(env_id, kwargs, e) from None
    factory = env_factory(env_id, ("parallel_env", "env"), {"pettingzoo.sisl": "sisl"},
                          "not a PettingZoo env module (no parallel_env() or env())")
    try:
        env = factory(**kwargs)
    except Exception as e:
        raise construction_error(env_id, kwargs, e) from None
    if isinstance(env, AECEnv) or (
        not isinstance(env, ParallelEnv) and hasattr(env, "agent_iter")
    ):
        if not env.metadata.get("is_parallelizable", False):
            raise ConfigError(
                f"env.id={env_id!r}: a turn-based AEC env (agents move one at a time; "
                "metadata is_parallelizable is not set): use env=aec (env.family=aec)"
            )
    env = aec_as_parallel(env)  # an AEC env, or a parallel_env() that converts one
    if not (isinstance(env, ParallelEnv) or hasattr(env, "possible_agents")):
        raise ConfigError(f"env.id={env_id!r}: built {type(env).__name__}, not a PettingZoo env")
    return env


def is_pettingzoo_env(env: Any) -> bool:
    return all(hasattr(env, name) for name in ("possible_agents", "reset", "step"))


def apply_pettingzoo_wrappers(env: Any, specs: Sequence[Any]) -> Any:
    """A PettingZoo parallel env inside each wrapper of ``specs`` in order (SuperSuit's, or
    any callable ``wrapper(env, **kwargs)`` that returns a PettingZoo env); one line naming
    the entry where it is not callable, fails, or returns something else. SuperSuit's
    observation wrappers wrap the AEC env inside and convert back with PettingZoo's
    ``aec_to_parallel``: each result goes through :func:`aec_as_parallel` again."""
    for key, path, kwargs in wrapper_specs(specs):
        fn = resolve(path, key)
        if not callable(fn):
            raise ConfigError(f"{key}={path!r}: {fn!r} is not callable (a PettingZoo wrapper "
                              "such as supersuit.color_reduction_v0)")
        try:
            out = fn(env, **kwargs)
            parallel = aec_as_parallel(out) if is_pettingzoo_env(out) else None
        except Exception as e:
            what = f"{type(e).__name__}: {e}".splitlines()[0]
            raise ConfigError(f"{key}={path!r} with {kwargs!r}: the wrapper failed to "
                              f"build ({what})") from None
        if parallel is None:
            raise ConfigError(f"{key}={path!r}: returned {type(out).__name__}, not a "
                              "PettingZoo env")
        env = parallel
    return env


def aec_as_parallel(env: Any) -> Any:
    """An AEC env as a ParallelEnv (PettingZoo's ``aec_to_parallel``), without reading each
    agent's observation once more per step than it returns: PettingZoo's conversion calls
    ``last()`` before each agent's move and drops its observation, which is half of the env
    time of an env whose ``observe()`` crops a rendered screen (pistonball). That is the same
    where ``observe()`` has no side effects; an env behind PettingZoo's
    ``TerminateIllegalWrapper`` (which keeps the observation ``last()`` read) keeps
    PettingZoo's conversion. A ParallelEnv that PettingZoo converted from an AEC env is
    converted again from that env; any other is returned as it is."""
    from pettingzoo import AECEnv
    from pettingzoo.utils.conversions import aec_to_parallel, aec_to_parallel_wrapper
    from pettingzoo.utils.wrappers import TerminateIllegalWrapper

    if type(env) is aec_to_parallel_wrapper:
        inner = env.aec_env
    elif isinstance(env, AECEnv):
        inner = env
    else:
        return env
    layer = inner
    while layer is not None:  # the wrappers down to the raw env
        if isinstance(layer, TerminateIllegalWrapper):
            return env if env is not inner else aec_to_parallel(inner)
        layer = getattr(layer, "env", None) if isinstance(layer, AECEnv) else None
    parallel = aec_to_parallel(inner)
    if type(parallel) is not aec_to_parallel_wrapper:  # a parallel env converted to AEC
        return parallel
    return _aec_as_parallel_class()(inner)


if not TYPE_CHECKING:
    def __getattr__(name: str) -> Any:
        # the class is built on first use (PettingZoo is an extra); pickle finds it by name
        if name == "AecAsParallel":
            return _aec_as_parallel_class()
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@functools.cache
def _aec_as_parallel_class() -> type:
    from pettingzoo.utils.conversions import aec_to_parallel_wrapper

    class AecAsParallel(aec_to_parallel_wrapper):
        """PettingZoo's conversion, stepping each agent without its ``last()``."""

        def step(self, actions: dict[str, Any]) -> Any:
            aec = self.aec_env
            rewards: defaultdict[str, float] = defaultdict(int)
            for agent in aec.agents:
                if agent != aec.agent_selection:
                    raise AssertionError(
                        f"expected agent {agent} got agent {aec.agent_selection}: the "
                        "parallel conversion expects agents to step in a cycle and to end "
                        "only at the end of one")
                aec.step(actions[agent])
                for a in aec.agents:
                    rewards[a] += aec.rewards[a]
            terminations, truncations = dict(aec.terminations), dict(aec.truncations)
            infos = dict(aec.infos)
            observations = {a: aec.observe(a) for a in aec.agents}
            while aec.agents and (aec.terminations[aec.agent_selection]
                                  or aec.truncations[aec.agent_selection]):
                aec.step(None)
            self.agents = aec.agents
            return observations, rewards, terminations, truncations, infos

    AecAsParallel.__module__, AecAsParallel.__qualname__ = __name__, "AecAsParallel"
    return AecAsParallel


@functools.cache
def note_no_state(env_id: str, why: str) -> None:
    """Once per env: ``env.state=auto`` took the concatenation because ``state()`` failed."""
    log.info(f"env.state=auto: {env_id} has no state() that gives an array{why}; the global "
             "state is the concatenation of all agents' observations")


class PettingZooEnv:
    """One PettingZoo env copy. Agents may have different spaces: observation rows are padded
    to the widest agent's, and the trainer gives each group of agents its own networks."""

    # the fast paths' flags (below): an env copy pickled in an older run's checkpoint, which
    # a resume puts back as it was, has none and takes the general path
    _flat: dict[str, bool] = {}
    _by_rows = False
    _unpadded = False

    def __init__(self, env_id: str, kwargs: dict[str, Any], state: str = "auto",
                 wrappers: Sequence[Any] = ()):
        self.env = make_parallel(env_id, kwargs, wrappers)
        spaces = agent_spaces(self.env, env_id, kwargs)
        self.agents, self._index = spaces.agents, spaces.index
        self.observation_spaces, self.action_spaces = (spaces.observation_spaces,
                                                       spaces.action_spaces)
        self._inner_spaces, self._mask_in_obs = spaces.inner, spaces.mask_in_obs
        self.obs_dims = spaces.obs_dims
        self._flat = {a: isinstance(sp, gym.spaces.Box) and len(sp.shape) == 1
                      for a, sp in self._inner_spaces.items()}
        self.obs_dim = max(self.obs_dims)
        self.num_agents = len(self.agents)
        self._infos: dict[str, Any] = {}
        self.action_mask: np.ndarray | None = None
        self.has_action_mask = False
        self._n_actions = 1
        try:
            self.has_env_state, why = self._probe_state()
        except Exception as e:
            raise construction_error(env_id, kwargs, e) from None
        if state == "env" and not self.has_env_state:
            raise ConfigError(
                f"env.state='env': {env_id} has no state(){why}; use env.state=concat (the "
                "concatenation of all agents' observations) or auto"
            )
        if state == "auto" and why:
            note_no_state(env_id, why)
        self._use_env_state = self.has_env_state and state != "concat"
        self._env_id, self._state_key = env_id, state
        # the state's space where it is env.state() (an image is encoded by a CNN)
        self.state_space: gym.spaces.Box | None = None
        if self._use_env_state:
            probe = np.asarray(self.env.state())
            self.state_dim = int(probe.size)
            self.state_space = (gym.spaces.Box(0, 255, probe.shape, np.uint8)
                                if probe.dtype == np.uint8 else
                                gym.spaces.Box(-np.inf, np.inf, probe.shape, np.float32))
        else:
            self.state_dim = sum(self.obs_dims)
        self._live: list[str] = []
        # each agent's action as the env takes it (a Discrete index plus the space's start)
        self._to_env: dict[str, Any] = {a: env_action_of(sp) for a, sp in
                                        self.action_spaces.items()}
        self._to_env_rows = [self._to_env[a] for a in self.agents]
        masked = [a for a in self.agents if self._mask_in_obs[a] or (
            isinstance(self._infos.get(a), dict) and "action_mask" in self._infos[a])]
        self.has_action_mask = bool(masked)
        if self.has_action_mask:
            for a in masked:
                check_mask_space(self.action_spaces[a], f"env.id={env_id!r} agent {a!r}")
            # as wide as the largest Discrete space: unmasked agents' rows are all legal
            self._n_actions = max(int(sp.n) for sp in self.action_spaces.values()
                                  if isinstance(sp, gym.spaces.Discrete))
        # an mpe2 scenario of flat observations steps in lists (FastMpe2Env.step_rows)
        self._by_rows = (isinstance(self.env, FastMpe2Env) and not self.has_action_mask
                         and all(self._flat.values()))
        self._unpadded = all(d == self.obs_dim for d in self.obs_dims)

    def _probe_state(self) -> tuple[bool, str]:
        """Whether ``state()`` gives an array after a reset; where it gives none but exists,
        why (`` (TypeError: ...)``), else ``""``."""
        _, self._infos = self.env.reset(seed=0)
        try:
            np.asarray(self.env.state(), dtype=np.float32)
        except (NotImplementedError, AttributeError):  # no state()
            return False, ""
        # no array from it: classic's rps_v2 keeps its game state in a dict attribute named
        # state, which hides the method (TypeError: not callable)
        except (TypeError, ValueError) as e:
            return False, f" ({type(e).__name__}: {e})"
        return True, ""

    def _arrays(
        self, raw: dict[str, Any], keep: frozenset[str] = frozenset()
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Observations of live agents (and of ``keep``, truncated agents that just left)."""
        obs = np.zeros((self.num_agents, self.obs_dim), dtype=np.float32)
        alive = np.zeros(self.num_agents, dtype=bool)
        index = self._index
        for a in self.env.agents:
            alive[index[a]] = True
        # the env's masks, where it has any, split off the observations (or read from infos)
        mask = (np.ones((self.num_agents, self._n_actions), dtype=bool)
                if self.has_action_mask else None)
        spaces, dims, flat = self._inner_spaces, self.obs_dims, self._flat
        for a, o in raw.items():
            i = index[a]
            if alive[i] or a in keep:
                if mask is not None:
                    o, m = split_obs(o, self._infos.get(a), self._mask_in_obs[a])
                    if m is not None and alive[i]:
                        mask[i] = False
                        mask[i, :m.size] = m
                d = dims[i]
                if flat.get(a, False) and getattr(o, "shape", None) == (d,):
                    obs[i, :d] = o  # a flat Box's row, cast as flatten_obs casts it
                else:
                    obs[i, :d] = flatten_obs(spaces[a], o)
        self.action_mask = mask
        if self._use_env_state:
            state = self._env_state(bootstrap=bool(keep))
        else:  # each agent's own observation, without the padding
            state = self._concat(obs)
        return obs, state, alive

    def _env_state(self, bootstrap: bool) -> np.ndarray:
        try:
            return np.asarray(self.env.state(), dtype=np.float32).reshape(-1)
        except Exception as e:
            if not self.env.agents and not bootstrap:  # the episode is over: nothing reads it
                return np.zeros(self.state_dim, dtype=np.float32)
            what = f"{type(e).__name__}: {e}".splitlines()[0]
            raise ConfigError(f"env.state={self._state_key!r}: {self._env_id}'s state() failed "
                              f"during an episode ({what}); use env.state=concat") from None

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raw, self._infos = self.env.reset(seed=seed)
        self._live = list(self.env.agents)
        return self._arrays(raw)

    def step(self, actions: Sequence[np.ndarray]) -> Step:
        if self._by_rows:
            return self._step_rows(actions)
        live = self._live
        to_env, index = self._to_env, self._index
        raw, rew, term, trunc, self._infos = self.env.step(
            {a: to_env[a](actions[index[a]]) for a in live})
        reward = np.zeros(self.num_agents, dtype=np.float32)
        terminated = np.zeros(self.num_agents, dtype=bool)
        truncated = np.zeros(self.num_agents, dtype=bool)
        now_live = set(self.env.agents)
        for a in live:
            i = self._index[a]
            reward[i] = rew.get(a, 0.0)
            if term.get(a, False):
                terminated[i] = True
            elif trunc.get(a, False):
                truncated[i] = True
            elif a not in now_live:
                terminated[i] = True  # left without a signal: no future to bootstrap
        obs, state, alive = self._arrays(raw)
        self._live = list(self.env.agents)
        step = Step(obs, state, alive, reward, terminated, truncated, done=not self._live)
        # a truncated agent bootstraps from its last observation although it has left
        if truncated.any():
            keep = frozenset(a for a in live if truncated[self._index[a]])
            mask = self.action_mask
            step.final_obs, step.final_state, _ = self._arrays(raw, keep)
            self.action_mask = mask
        return step

    def _step_rows(self, actions: Sequence[np.ndarray]) -> Step:
        """:meth:`step` where every agent acts until the episode ends for all of them at once
        (mpe2): the same arrays, from lists rather than dicts."""
        rows, rewards, terminal, truncated = self.env.step_rows(
            [f(x) for f, x in zip(self._to_env_rows, actions, strict=True)])
        n, over = self.num_agents, terminal or truncated
        if self._unpadded:  # one cast of all rows, as each row's assignment casts it
            full = np.array(rows, dtype=np.float32)
        else:
            full = np.zeros((n, self.obs_dim), dtype=np.float32)
            for i, (o, d) in enumerate(zip(rows, self.obs_dims, strict=True)):
                full[i, :d] = o
        # mpe2's state() is its agents' observations one after another (FastMpe2Env.state),
        # so it is the concatenation of the rows; agents that have left observe zeros, and
        # truncated ones bootstrap from what they saw
        obs = np.zeros_like(full) if over else full
        step = Step(obs, self._concat(full if self._use_env_state else obs), np.full(n, not over),
                    np.asarray(rewards, dtype=np.float32), np.full(n, terminal),
                    np.full(n, truncated), done=over)
        if truncated:
            step.final_obs, step.final_state = full, self._concat(full)
        self._live = [] if over else list(self.agents)
        return step

    def _concat(self, obs: np.ndarray) -> np.ndarray:
        """Each agent's own observation, without the padding, one after another."""
        if self._unpadded:
            return obs.reshape(-1).copy()
        return np.concatenate([obs[i, :d] for i, d in enumerate(self.obs_dims)])

    def render(self) -> Any:
        return self.env.render()

    def close(self) -> None:
        self.env.close()
