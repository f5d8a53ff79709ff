"""Small PettingZoo envs for tests: agents that leave early, no global state."""

from __future__ import annotations

import os
import signal
import threading
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv


class Episodic(ParallelEnv):
    """A test env's reset: reseed its rng, all agents back, step 0, then its ``_obs()``."""

    _rng: np.random.Generator

    def _obs(self) -> dict[str, Any]:
        raise NotImplementedError

    def reset(self, seed: int | None = None, options: Any = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.agents = list(self.possible_agents)
        self.t = 0
        return self._obs(), {a: {} for a in self.agents}


class LeavingAgents(Episodic):
    """3 agents; agent i terminates after 2 * (i + 1) steps unless the episode is truncated at
    ``max_steps`` first. Reward 1 when the action equals the observation's sign bit, else 0.
    There is no ``state()``."""

    metadata = {"name": "leaving_agents_v0"}

    def __init__(self, max_steps: int = 5):
        self.possible_agents = ["walker_0", "walker_1", "walker_2"]
        self.max_steps = max_steps
        self._rng = np.random.default_rng(0)

    def observation_space(self, agent: str) -> spaces.Box:
        return spaces.Box(-1.0, 1.0, (3,), np.float32)

    def action_space(self, agent: str) -> spaces.Discrete:
        return spaces.Discrete(2)

    def _obs(self) -> dict[str, np.ndarray]:
        self._signs = {a: int(self._rng.integers(2)) for a in self.agents}
        return {a: np.array([2.0 * self._signs[a] - 1.0, self.t / 10, i / 3], np.float32)
                for i, a in enumerate(self.possible_agents) if a in self.agents}

    def step(self, actions: dict[str, int]):
        self.t += 1
        rew = {a: float(actions[a] == self._signs[a]) for a in self.agents}
        term = {a: self.t >= 2 * (i + 1) for i, a in enumerate(self.possible_agents)
                if a in self.agents}
        trunc = {a: self.t >= self.max_steps and not term[a] for a in self.agents}
        self.agents = [a for a in self.agents if not (term[a] or trunc[a])]
        obs = self._obs()
        # PettingZoo returns the last observation of agents that just left as well
        for i, a in enumerate(self.possible_agents):
            if a in term and a not in obs:
                obs[a] = np.array([0.0, self.t / 10, i / 3], np.float32)
        return obs, rew, term, trunc, {a: {} for a in term}


def parallel_env(**kwargs: Any) -> LeavingAgents:
    return LeavingAgents(**kwargs)


class NotAnEnv:
    pass


def not_an_env() -> NotAnEnv:
    return NotAnEnv()


class ChainEnv(gym.Env):
    """A user's own gymnasium.Env: walk right along a chain of ``length`` cells."""

    def __init__(self, length: int = 4):
        self.length = length
        self.observation_space = spaces.Discrete(length)
        self.action_space = spaces.Discrete(2)

    def reset(self, *, seed: int | None = None, options: Any = None):
        super().reset(seed=seed)
        self.pos = 0
        return self.pos, {}

    def step(self, action: int):
        self.pos = max(0, self.pos + (1 if action == 1 else -1))
        done = self.pos == self.length - 1
        return self.pos, float(done), done, False, {}


class FailingChainEnv(ChainEnv):
    """ChainEnv whose ``fail_at``-th step (counted over all episodes of this copy) raises, as
    a user's own env with a bug would."""

    def __init__(self, fail_at: int = 100) -> None:
        super().__init__()
        self.fail_at, self.steps = fail_at, 0

    def step(self, action: int):
        self.steps += 1
        if self.steps == self.fail_at:
            raise ValueError(f"chain broke at its step {self.steps}")
        return super().step(action)


class DyingChainEnv(ChainEnv):
    """ChainEnv whose process is killed (SIGKILL) at the ``die_at``-th step of a copy, on the
    torchrun rank ``rank`` alone: a rank of a data-parallel run that dies."""

    def __init__(self, die_at: int = 100, rank: int = 1) -> None:
        super().__init__()
        self.die_at, self.rank, self.steps = die_at, rank, 0

    def step(self, action: int):
        self.steps += 1
        if self.steps == self.die_at and os.environ.get("RANK") == str(self.rank):
            os.kill(os.getpid(), signal.SIGKILL)
        return super().step(action)


class MultiBinaryActionEnv(ChainEnv):
    """Actions the trainer does not support yet."""

    def __init__(self) -> None:
        super().__init__()
        self.action_space = spaces.MultiBinary(3)


class PixelChainEnv(gym.Env):
    """A task seen only as an image: a 2 x ``length`` grid of one channel (uint8, channels
    last); the goal is a lit pixel at one end of the top row (which end is drawn at reset),
    the agent a lit pixel in the bottom row, starting in the middle. Each step costs 0.05;
    reaching the goal pays 1 and ends the episode, the other end ends it with nothing. A
    policy that cannot see walks one way: half its episodes reach the goal."""

    def __init__(self, length: int = 7):
        self.length = length
        self.observation_space = spaces.Box(0, 255, (3, length, 1), np.uint8)
        self.action_space = spaces.Discrete(2)

    def _image(self) -> np.ndarray:
        img = np.zeros((3, self.length, 1), dtype=np.uint8)
        img[0, self.goal, 0] = 255
        img[2, self.pos, 0] = 255
        return img

    def reset(self, *, seed: int | None = None, options: Any = None):
        super().reset(seed=seed)
        self.pos = self.length // 2
        self.goal = 0 if self.np_random.integers(2) else self.length - 1
        return self._image(), {}

    def step(self, action: int):
        self.pos = min(self.length - 1, max(0, self.pos + (1 if action == 1 else -1)))
        ended = self.pos in (0, self.length - 1)
        reward = (1.0 if self.pos == self.goal else 0.0) - 0.05
        return self._image(), reward, ended, False, {}


class DictPixelChainEnv(PixelChainEnv):
    """PixelChainEnv's image with the step count beside it: a Dict of an image and a vector."""

    def __init__(self, length: int = 7):
        super().__init__(length)
        self.observation_space = spaces.Dict({
            "image": spaces.Box(0, 255, (3, length, 1), np.uint8),
            "steps": spaces.Box(0.0, 100.0, (1,), np.float32)})

    def reset(self, *, seed: int | None = None, options: Any = None):
        image, info = super().reset(seed=seed)
        self.t = 0
        return {"image": image, "steps": np.zeros(1, np.float32)}, info

    def step(self, action: int):
        image, reward, ended, truncated, info = super().step(action)
        self.t += 1
        return ({"image": image, "steps": np.array([self.t], np.float32)}, reward, ended,
                truncated, info)


class MultiDiscreteChainEnv(ChainEnv):
    """ChainEnv driven by the first of two MultiDiscrete action dimensions."""

    def __init__(self) -> None:
        super().__init__()
        self.action_space = spaces.MultiDiscrete([2, 3])

    def step(self, action):  # type: ignore[override]
        return super().step(int(action[0]))


class MaskedChoice(Episodic):
    """2 agents, Discrete(4) actions of which 2 are legal each step (PettingZoo's Dict
    observation with ``action_mask``); an illegal action raises. 6 steps per episode."""

    metadata = {"name": "masked_choice_v0"}

    def __init__(self, free_agent: bool = False) -> None:
        # free_agent: add ``free_0``, unmasked, with more actions (Discrete(6), rewarded for 5)
        self.possible_agents = ["player_0", "player_1"] + (["free_0"] if free_agent else [])
        self._rng = np.random.default_rng(0)

    def observation_space(self, agent: str) -> gym.Space[Any]:
        if agent == "free_0":
            return spaces.Box(0.0, 1.0, (2,), np.float32)
        return spaces.Dict({"observation": spaces.Box(0.0, 1.0, (4,), np.float32),
                            "action_mask": spaces.MultiBinary(4)})

    def action_space(self, agent: str) -> spaces.Discrete:
        return spaces.Discrete(6 if agent == "free_0" else 4)

    def _obs(self) -> dict[str, dict[str, np.ndarray]]:
        self._masks = {}
        out = {}
        for a in self.agents:
            if a == "free_0":
                out[a] = np.array([self.t / 6, 1.0], np.float32)
                continue
            mask = np.zeros(4, np.int8)
            mask[self._rng.choice(4, 2, replace=False)] = 1
            self._masks[a] = mask
            out[a] = {"observation": mask.astype(np.float32), "action_mask": mask}
        return out

    def step(self, actions: dict[str, int]):
        for a, act in actions.items():
            if a in self._masks and not self._masks[a][act]:
                raise RuntimeError(f"illegal action {act} for {a}")
        self.t += 1
        rew = {a: float(actions[a] == (5 if a == "free_0" else
                                       int(np.flatnonzero(self._masks[a])[-1])))
               for a in self.agents}
        trunc = {a: self.t >= 6 for a in self.agents}
        term = {a: False for a in self.agents}
        obs = self._obs()
        if self.t >= 6:
            self.agents = []
        return obs, rew, term, trunc, {a: {} for a in trunc}


def masked_choice(**kwargs: Any) -> MaskedChoice:
    return MaskedChoice(**kwargs)


class LockedChainEnv(ChainEnv):
    """A ChainEnv holding a lock: it cannot be pickled, so a checkpoint keeps no envs."""

    def __init__(self, length: int = 4):
        super().__init__(length)
        self.lock = threading.Lock()


class InfoMaskEnv(ChainEnv):
    """A gymnasium env that gives its action mask in ``info``; action 0 is illegal."""

    def reset(self, *, seed: int | None = None, options: Any = None):
        obs, _ = super().reset(seed=seed)
        return obs, {"action_mask": np.array([0, 1], np.int8)}

    def step(self, action: int):
        if action == 0:
            raise RuntimeError("illegal action 0")
        obs, r, term, trunc, _ = super().step(action)
        return obs, r, term, trunc, {"action_mask": np.array([0, 1], np.int8)}


class MixedTeams(Episodic):
    """Agents of two kinds, 6 steps per episode. ``scout_0`` sees a one-hot target of 3 (and a
    constant 1) and is rewarded for naming it (Discrete(3)); ``carrier_0`` and ``carrier_1``
    see a point in [-1, 1]^2 and a step counter and are rewarded ``-|action - point|^2``
    (Box(-1, 1, (2,)))."""

    metadata = {"name": "mixed_teams_v0"}

    def __init__(self, scout_space: gym.Space[Any] | None = None):
        self.possible_agents = ["scout_0", "carrier_0", "carrier_1"]
        self._scout_space = scout_space or spaces.Box(0.0, 1.0, (4,), np.float32)
        self._rng = np.random.default_rng(0)

    def observation_space(self, agent: str) -> gym.Space[Any]:
        if agent == "scout_0":
            return self._scout_space
        return spaces.Box(-1.0, 1.0, (3,), np.float32)

    def action_space(self, agent: str) -> gym.Space[Any]:
        if agent == "scout_0":
            return spaces.Discrete(3)
        return spaces.Box(-1.0, 1.0, (2,), np.float32)

    def _obs(self) -> dict[str, np.ndarray]:
        self._target = int(self._rng.integers(3))
        self._points = self._rng.uniform(-1, 1, (2, 2)).astype(np.float32)
        obs = {"scout_0": np.append(np.eye(3, dtype=np.float32)[self._target], 1.0).astype(
            np.float32)}
        for i in range(2):
            obs[f"carrier_{i}"] = np.append(self._points[i], self.t / 6).astype(np.float32)
        return obs

    def step(self, actions: dict[str, Any]):
        self.t += 1
        rew = {"scout_0": float(int(actions["scout_0"]) == self._target)}
        for i in range(2):
            a = np.asarray(actions[f"carrier_{i}"])
            rew[f"carrier_{i}"] = -float(((a - self._points[i]) ** 2).sum())
        trunc = {a: self.t >= 6 for a in self.agents}
        term = {a: False for a in self.agents}
        if self.t >= 6:
            self.agents = []
        return self._obs(), rew, term, trunc, {a: {} for a in term}

    def state(self) -> np.ndarray:
        return np.concatenate([np.eye(3)[self._target], self._points.reshape(-1)]).astype(
            np.float32)


def mixed_teams(**kwargs: Any) -> MixedTeams:
    return MixedTeams(**kwargs)


def graph_scout() -> MixedTeams:
    """MixedTeams whose scout observes a Graph, a space the adapters do not flatten."""
    return MixedTeams(scout_space=spaces.Graph(spaces.Box(0, 1, (2,)), None))


def aec_simple(**kwargs: Any) -> Any:
    """mpe2's simple_v3 as its AEC env (``env()``), which declares itself parallelizable."""
    from mpe2 import simple_v3

    return simple_v3.env(**kwargs)


def aec_not_parallelizable(**kwargs: Any) -> Any:
    """The same AEC env, declaring that it cannot be run through the parallel API."""
    env = aec_simple(**kwargs)
    env.metadata = {**env.metadata, "is_parallelizable": False}
    return env


class NaNRewardChainEnv(ChainEnv):
    """ChainEnv whose rewards turn NaN from its ``nan_at``-th step on (a user's env with a
    numerical bug): the losses become NaN."""

    def __init__(self, nan_at: int = 100) -> None:
        super().__init__()
        self.nan_at, self.steps = nan_at, 0

    def step(self, action: int):
        self.steps += 1
        obs, reward, term, trunc, info = super().step(action)
        return obs, float("nan") if self.steps >= self.nan_at else reward, term, trunc, info


class CueEnv(gym.Env):
    """Memory: a cue (+1 or -1) is shown at the first of ``length`` steps only; at the last
    step, the action that matches it earns +1 and the other -1. A policy without memory
    scores 0 on average; one that remembers the cue scores 1."""

    def __init__(self, length: int = 4):
        self.length = length
        self.observation_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.action_space = spaces.Discrete(2)

    def _obs(self) -> np.ndarray:
        cue = (2.0 * self.cue - 1.0) if self.t == 0 else 0.0
        return np.array([cue, 1.0 if self.t == self.length - 1 else 0.0], np.float32)

    def reset(self, *, seed: int | None = None, options: Any = None):
        super().reset(seed=seed)
        self.t, self.cue = 0, int(self.np_random.integers(2))
        return self._obs(), {}

    def step(self, action: int):
        last = self.t == self.length - 1
        reward = (1.0 if int(action) == self.cue else -1.0) if last else 0.0
        self.t += 1
        return self._obs(), reward, last, False, {}
