"""mpe2 without PettingZoo's per-agent machinery: the raw env stepped for all agents at once.

``mpe2.<scenario>.parallel_env()`` is an AEC env (mpe2's ``SimpleEnv``) behind PettingZoo's
order-enforcing and bounds-checking wrappers and its AEC-to-parallel conversion, which steps the
AEC env once per agent, reads every agent's observation once more than it returns (``last()``)
and accumulates rewards per agent. A profile of MAPPO on simple_spread spent most of the env's
time there rather than in the world step. :class:`FastMpe2Env` sets all agents' actions and runs
the world step once, as the AEC env does when its last agent acts, and computes each observation
once; ``state()`` reuses those observations. ``tests/test_pettingzoo_env.py`` checks that it
equals ``parallel_env`` step for step (observations, rewards, flags, state) over many seeded
episodes. Other PettingZoo envs go through ``parallel_env`` as before.
"""

from __future__ import annotations

import importlib
from typing import Any

import numpy as np


def raw_env_class(env_id: str) -> Any | None:
    """mpe2's raw env class for a module id such as ``mpe2.simple_spread_v4``, or None where
    the id is not an mpe2 scenario module built on ``SimpleEnv``."""
    if ":" in env_id or not env_id.startswith("mpe2."):
        return None
    try:
        from mpe2._mpe_utils.simple_env import SimpleEnv

        module = importlib.import_module(env_id)
    except ImportError:
        return None
    raw = getattr(module, "raw_env", None)
    if isinstance(raw, type) and issubclass(raw, SimpleEnv) and hasattr(module, "parallel_env"):
        return raw
    return None


class FastMpe2Env:
    """The ParallelEnv interface PettingZooEnv uses, over mpe2's raw ``SimpleEnv``."""

    def __init__(self, raw: Any):
        self.raw = raw
        self.metadata = raw.metadata
        self.possible_agents = list(raw.possible_agents)
        self.agents: list[str] = []
        self._obs: dict[str, np.ndarray] = {}
        terminal = getattr(raw.scenario, "is_terminal", None)
        self._is_terminal = terminal if callable(terminal) else None

    @property
    def unwrapped(self) -> Any:
        """mpe2's raw env (what ``parallel_env().unwrapped`` is)."""
        return self.raw

    def observation_space(self, agent: str) -> Any:
        return self.raw.observation_space(agent)

    def action_space(self, agent: str) -> Any:
        return self.raw.action_space(agent)

    def _observe(self) -> dict[str, np.ndarray]:
        self._obs = {a: self.raw.observe(a) for a in self.agents}
        return dict(self._obs)

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        self.raw.reset(seed=seed, options=options)
        self.agents = list(self.raw.agents)
        return self._observe(), dict(self.raw.infos)

    def _advance(self, actions: list[Any]) -> tuple[bool, bool]:
        """The world step with every agent's action (``possible_agents`` order); whether the
        episode ended in success and whether it was cut off at ``max_cycles``."""
        raw = self.raw
        raw.current_actions = actions
        raw._execute_world_step()
        raw.steps += 1
        # as SimpleEnv.step: success first, so that the last cycle's success terminates
        terminal = bool(self._is_terminal(raw.world)) if self._is_terminal else False
        return terminal, not terminal and raw.steps >= raw.max_cycles

    def step(self, actions: dict[str, Any]) -> tuple[dict[str, np.ndarray], dict[str, float],
                                                     dict[str, bool], dict[str, bool],
                                                     dict[str, Any]]:
        raw = self.raw
        terminal, truncated = self._advance([actions[a] for a in self.possible_agents])
        live = self.agents
        rewards = {a: raw.rewards[a] for a in live}
        terminations = {a: terminal for a in live}
        truncations = {a: truncated for a in live}
        infos = {a: raw.infos[a] for a in live}
        obs = self._observe()
        self._end(terminal or truncated)
        return obs, rewards, terminations, truncations, infos

    def step_rows(self, actions: list[Any]) -> tuple[list[np.ndarray], list[float], bool, bool]:
        """:meth:`step` in lists, in ``possible_agents`` order, without its dicts: the
        observations, the rewards, and whether the episode terminated or was truncated (mpe2's
        agents all act until the episode ends, and it ends for all of them at once)."""
        raw = self.raw
        terminal, truncated = self._advance(actions)
        agents = self.possible_agents
        obs = [raw.observe(a) for a in agents]
        self._obs = dict(zip(agents, obs, strict=True))
        rewards = [raw.rewards[a] for a in agents]
        self._end(terminal or truncated)
        return obs, rewards, terminal, truncated

    def _end(self, over: bool) -> None:
        if over:
            self.agents = []
        if self.raw.render_mode == "human":  # as SimpleEnv.step does
            self.raw.render()

    def state(self) -> np.ndarray:
        """All agents' observations of the current world, one after another (mpe2's
        ``state()``), from the observations already computed for this step."""
        if len(self._obs) != len(self.possible_agents):  # an agent has left
            return np.asarray(self.raw.state())
        return np.concatenate([self._obs[a] for a in self.possible_agents], axis=None)

    def render(self) -> Any:
        return self.raw.render()

    def close(self) -> None:
        self.raw.close()
