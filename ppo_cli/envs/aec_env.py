"""Turn-based PettingZoo envs (the AEC API: one agent acts at a time) in array form.

Each :meth:`TurnBasedEnv.step` is one move: the agent whose turn it is (``alive``: the one
row that acts) plays its action, and every agent's reward of that move is returned, so that
the rewards an agent receives during its opponents' moves (the loser's -1 arrives on the
winner's move) are there for the turn-based GAE
(:func:`ppo_cli.advantages.compute_gae_turns`) to sum into the agent's own transition, from
its move to its next. The other rows hold each agent's current observation (what it would
see; it bootstraps from it at a rollout's end). Legal moves come from the observation's
``action_mask`` (or ``info["action_mask"]``); a move outside them is refused before it
reaches the env. Agents that are done take PettingZoo's dead step (``step(None)``) here.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ppo_cli.envs.loading import construction_error, env_factory
from ppo_cli.envs.spaces import (
    agent_spaces,
    check_mask_space,
    flatten_obs,
    split_obs,
    to_env_action,
)
from ppo_cli.envs.types import Step
from ppo_cli.errors import ConfigError


class IllegalAction(RuntimeError):
    """A move outside the legal moves the env offered (it never reaches the env)."""


def make_aec(env_id: str, kwargs: dict[str, Any]) -> Any:
    """A turn-based PettingZoo env from a module path (``pettingzoo.classic.tictactoe_v3``:
    its ``env()``) or a ``pkg.module:factory`` path returning an AEC env."""
    try:
        from pettingzoo import AECEnv
    except ImportError as e:
        raise ConfigError(
            f"env.family='aec': {e}; install the extra: pip install 'ppo_cli[classic]'"
        ) from None
    factory = env_factory(env_id, ("env",), {"pettingzoo.classic": "classic"},
                          "not a PettingZoo AEC env module (no env())")
    try:
        env = factory(**kwargs)
    except Exception as e:
        raise construction_error(env_id, kwargs, e) from None
    if not (isinstance(env, AECEnv) or hasattr(env, "agent_iter")):
        raise ConfigError(f"env.id={env_id!r}: built {type(env).__name__}, not a PettingZoo "
                          "AEC env (env.family=pettingzoo takes parallel envs)")
    if env.metadata.get("is_parallelizable", False):
        raise ConfigError(
            f"env.id={env_id!r}: its agents move simultaneously (metadata is_parallelizable); "
            "env.family=aec is for turn-based games: use env=pettingzoo"
        )
    return env


class TurnBasedEnv:
    """One turn-based PettingZoo env copy: each step is the move of the agent whose turn it
    is; the global state is every agent's observation, concatenated."""

    has_env_state = False

    def __init__(self, env_id: str, kwargs: dict[str, Any]):
        self.env = make_aec(env_id, kwargs)
        # the game's own state, read without the wrappers' attribute forwarding (moves and
        # observations still go through the wrappers)
        self._raw = self.env.unwrapped
        spaces = agent_spaces(self.env, env_id, kwargs)
        self.agents, self._index = spaces.agents, spaces.index
        self.num_agents = len(self.agents)
        self.observation_spaces, self.action_spaces = (spaces.observation_spaces,
                                                       spaces.action_spaces)
        self._inner, self._mask_in_obs = spaces.inner, spaces.mask_in_obs
        self.obs_dims = spaces.obs_dims
        self.obs_dim = max(self.obs_dims)
        self.state_dim = sum(self.obs_dims)
        try:
            self.env.reset(seed=0)
        except Exception as e:
            raise construction_error(env_id, kwargs, e) from None
        infos = self._raw.infos.get(self._raw.agent_selection, {})
        self.has_action_mask = any(self._mask_in_obs.values()) or (
            isinstance(infos, dict) and "action_mask" in infos)
        self._n_actions = 1
        if self.has_action_mask:  # as wide as the largest action count
            self._n_actions = max(check_mask_space(self.action_spaces[a],
                                                   f"env.id={env_id!r} agent {a!r}")
                                  for a in self.agents)
        self.action_mask: np.ndarray | None = None
        self._legal: np.ndarray | None = None  # the acting agent's legal moves

    def _skip_dead(self) -> None:
        """PettingZoo's dead steps: an agent that is done is stepped with None until an agent
        that can act has the turn, or none is left."""
        env, raw = self.env, self._raw
        while raw.agents and (raw.terminations.get(raw.agent_selection, False)
                              or raw.truncations.get(raw.agent_selection, False)):
            env.step(None)

    def _arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every agent's current observation, the concatenation as the state, and ``alive``:
        the agent whose turn it is."""
        env, raw = self.env, self._raw
        obs = np.zeros((self.num_agents, self.obs_dim), dtype=np.float32)
        alive = np.zeros(self.num_agents, dtype=bool)
        mask = np.ones((self.num_agents, self._n_actions), dtype=bool)
        self._legal = None
        acting = raw.agent_selection if raw.agents else None
        for a in raw.agents:
            i = self._index[a]
            o, m = split_obs(env.observe(a), raw.infos.get(a), self._mask_in_obs[a])
            obs[i, :self.obs_dims[i]] = flatten_obs(self._inner[a], o)
            if a == acting:
                alive[i] = True
                if m is not None:
                    mask[i] = False
                    mask[i, :m.size] = m
                    self._legal = m
        self.action_mask = mask if self.has_action_mask else None
        state = np.concatenate([obs[i, :d] for i, d in enumerate(self.obs_dims)])
        return obs, state, alive

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        self.env.reset(seed=seed)
        self._skip_dead()
        return self._arrays()

    def step(self, actions: Sequence[np.ndarray]) -> Step:
        """The acting agent's move (``actions[i]`` of the other agents are not used)."""
        env, raw = self.env, self._raw
        agent = raw.agent_selection
        i = self._index[agent]
        move = to_env_action(self.action_spaces[agent], actions[i])
        k = int(np.asarray(actions[i]))  # the mask's index: the action before any ``start``
        if self._legal is not None and not (0 <= k < self._legal.size and self._legal[k]):
            legal = (np.flatnonzero(self._legal)
                     + int(getattr(self.action_spaces[agent], "start", 0))).tolist()
            raise IllegalAction(f"agent {agent!r} chose move {move}, not a legal move here "
                                f"(legal: {legal}); it was not sent to the env")
        env.step(move)
        rewards, terms, truncs = raw.rewards, raw.terminations, raw.truncations
        reward = np.array([rewards.get(a, 0.0) for a in self.agents], dtype=np.float32)
        terminated = np.array([terms.get(a, False) for a in self.agents])
        truncated = np.array([truncs.get(a, False) for a in self.agents]) & ~terminated
        ended = terminated | truncated
        final = None
        if truncated.any():  # bootstrap from what the truncated agents see now
            final = self._arrays()
        self._skip_dead()
        obs, state, alive = self._arrays()
        step = Step(obs, state, alive, reward, terminated, truncated, done=not raw.agents)
        if final is not None:
            step.final_obs, step.final_state = final[0], final[1]
            step.final_obs[~ended] = obs[~ended]
        return step

    def render(self) -> Any:
        return self.env.render()

    def close(self) -> None:
        self.env.close()
