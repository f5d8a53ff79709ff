"""Gymnasium multi-agent envs with Tuple spaces (LBF, RWARE): the adapter against direct
rollouts, groups, and bad input."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from ppo_cli.envs import make_env, make_vector_env
from ppo_cli.envs.gymma_env import GymnasiumMultiAgentEnv
from ppo_cli.errors import ConfigError
from ppo_cli.groups import make_groups
from tests.conftest import compose_cfg, run_cli


@pytest.mark.slow
@pytest.mark.parametrize(("preset", "raw_id", "limit"), [
    ("lbf", "Foraging-8x8-2p-2f-coop-v3", 50),
    ("rware", "rware-tiny-2ag-v2", 500),
])
def test_the_adapter_equals_a_direct_rollout(preset: str, raw_id: str, limit: int) -> None:
    """The same seed and actions: each agent's row is its Tuple element, flattened; the
    reward list per agent; the episode ends at the env's end or at the time limit."""
    import lbforaging  # noqa: F401
    import rware  # noqa: F401

    cfg = compose_cfg([f"env={preset}"]).env
    env = make_env(cfg)
    raw = gym.wrappers.TimeLimit(gym.make(raw_id, disable_env_checker=True), limit)
    assert isinstance(env, GymnasiumMultiAgentEnv) and env.agents == ["agent_0", "agent_1"]
    rng = np.random.default_rng(0)
    obs, state, alive = env.reset(seed=5)
    ref, _ = raw.reset(seed=5)
    np.testing.assert_array_equal(obs, np.stack(ref))
    np.testing.assert_array_equal(state, np.concatenate(ref))
    assert alive.all()
    steps, ends, got_reward = 0, 0, False
    while ends < 2 and steps < 2 * limit + 10:
        actions = [rng.integers(sp.n) for sp in env.action_spaces.values()]
        step = env.step([np.asarray(a) for a in actions])
        ref, reward, term, trunc, _ = raw.step(tuple(int(a) for a in actions))
        steps += 1
        np.testing.assert_array_equal(step.obs, np.stack(ref))
        np.testing.assert_allclose(step.reward, np.asarray(reward, dtype=np.float32))
        got_reward |= bool(np.any(step.reward))
        assert step.terminated.tolist() == [bool(term)] * 2
        assert step.truncated.tolist() == [bool(trunc) and not term] * 2
        assert step.done == (term or trunc)
        if step.done:
            ends += 1
            seed = 100 + ends
            np.testing.assert_array_equal(env.reset(seed=seed)[0],
                                          np.stack(raw.reset(seed=seed)[0]))
    assert ends == 2
    env.close()
    raw.close()


def test_lbf_agents_are_one_group_and_step_as_a_vector_env() -> None:
    cfg = compose_cfg(["env=lbf", "env.num_envs=3"]).env
    venv = make_vector_env(cfg)
    try:
        groups = make_groups(venv.agents, venv.observation_spaces, venv.action_spaces, "group")
        assert [g.agents for g in groups] == [("agent_0", "agent_1")]
        obs, state, alive = venv.reset([0, 1, 2])
        assert obs.shape == (3, 2, 12) and state.shape == (3, 24) and alive.all()
        step = venv.step([np.zeros(3, dtype=np.int64)] * 2)
        assert step.reward.shape == (3, 2)
    finally:
        venv.close()


class Uneven(gym.Env):
    """Two agents whose observations differ in size; a scalar team reward."""

    def __init__(self, obs_tuple: bool = True) -> None:
        parts = (gym.spaces.Box(-1, 1, (3,)), gym.spaces.Box(-1, 1, (5,)))
        self.observation_space = (gym.spaces.Tuple(parts) if obs_tuple else parts[0])
        self.action_space = gym.spaces.Tuple((gym.spaces.Discrete(2), gym.spaces.Discrete(2)))
        self.t = 0

    def _obs(self) -> Any:
        if isinstance(self.observation_space, gym.spaces.Tuple):
            return (np.full(3, 0.1 * self.t, dtype=np.float32),
                    np.full(5, -0.1 * self.t, dtype=np.float32))
        return np.zeros(3, dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: Any = None) -> Any:
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def step(self, action: Any) -> Any:
        self.t += 1
        return self._obs(), float(sum(action)), self.t >= 3, False, {}


def test_uneven_agents_are_padded_and_a_scalar_reward_is_every_agents() -> None:
    env = GymnasiumMultiAgentEnv(Uneven(), "tests:Uneven", {})
    obs, state, _ = env.reset(seed=0)
    assert env.obs_dims == [3, 5] and obs.shape == (2, 5) and state.shape == (8,)
    step = env.step([np.asarray(1), np.asarray(0)])
    assert step.reward.tolist() == [1.0, 1.0]
    np.testing.assert_allclose(step.obs[0], [0.1, 0.1, 0.1, 0, 0], atol=1e-6)
    groups = make_groups(env.agents, env.observation_spaces, env.action_spaces, "group")
    assert [g.agents for g in groups] == [("agent_0",), ("agent_1",)]  # a network each
    with pytest.raises(ConfigError, match="agents 'agent_0' and 'agent_1' of group 'all' have "
                                          "different observation spaces"):
        make_groups(env.agents, env.observation_spaces, env.action_spaces, "all")


def test_a_tuple_action_space_without_a_tuple_observation_is_one_line() -> None:
    with pytest.raises(ConfigError, match="a Tuple action space of 2 agents needs a Tuple "
                                          "observation space of 2"):
        GymnasiumMultiAgentEnv(Uneven(obs_tuple=False), "tests:Uneven", {})


@pytest.mark.slow
def test_an_lbf_run_with_the_team_reward_from_the_command_line(tmp_path: Path) -> None:
    out = run_cli(["env=lbf", "algo=mappo", "algo.reward=sum", "total_timesteps=2000",
                   "env.num_envs=4", "algo.num_steps=50", "eval.final_episodes=4",
                   "progress=false", f"hydra.run.dir={tmp_path / 'run'}"], tmp_path)
    assert out.returncode == 0, out.stderr
    import json

    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["agents"] == ["agent_0", "agent_1"]
    assert summary["final_eval"]["episode_length_mean"] <= 50
