"""The PettingZoo adapter: arrays vs a direct rollout, global state, agents that leave."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mpe2 import simple_spread_v4

from ppo_cli.config import EnvConfig
from ppo_cli.envs import make_env, make_vector_env
from ppo_cli.errors import ConfigError
from ppo_cli.train import train

SPREAD = EnvConfig(name="simple_spread", family="pettingzoo", id="mpe2.simple_spread_v4",
                   kwargs={"N": 3, "max_cycles": 25, "continuous_actions": False})
LEAVING = EnvConfig(name="leaving", family="pettingzoo", id="tests.envs_for_tests",
                    kwargs={"max_steps": 5})


def test_arrays_match_direct_pettingzoo_rollout() -> None:
    env = make_env(SPREAD)
    direct = simple_spread_v4.parallel_env(N=3, max_cycles=25, continuous_actions=False)
    obs, state, alive = env.reset(seed=3)
    ref, _ = direct.reset(seed=3)
    agents = direct.possible_agents
    assert env.agents == agents
    assert np.array_equal(obs, np.stack([ref[a] for a in agents]))
    assert np.array_equal(state, direct.state()) and alive.all()
    rng = np.random.default_rng(0)
    for _ in range(25):
        actions = rng.integers(0, 5, size=3)
        s = env.step(actions)
        ref, rew, term, trunc, _ = direct.step({a: int(actions[i]) for i, a in enumerate(agents)})
        seen = s.obs if s.final_obs is None else s.final_obs  # the last step: all truncated
        assert np.array_equal(seen, np.stack([ref[a] for a in agents]))
        assert np.allclose(s.reward, [rew[a] for a in agents])
        assert np.array_equal(s.state, direct.state())
        assert s.truncated.tolist() == [trunc[a] for a in agents]
        assert not s.terminated.any()
    assert s.done and s.truncated.all() and not direct.agents


def test_global_state_sources() -> None:
    env_state = make_env(SPREAD)
    assert env_state.has_env_state and env_state.state_dim == 54
    concat = make_env(EnvConfig(**{**SPREAD.__dict__, "state": "concat"}))
    obs, state, _ = concat.reset(seed=0)
    assert np.array_equal(state, obs.reshape(-1))
    leaving = make_env(LEAVING)  # no state(): auto falls back to the concatenation
    obs, state, _ = leaving.reset(seed=0)
    assert not leaving.has_env_state and np.array_equal(state, obs.reshape(-1))
    with pytest.raises(ConfigError, match="env.state='env'"):
        make_env(EnvConfig(**{**LEAVING.__dict__, "state": "env"}))


def test_agents_that_leave_are_masked() -> None:
    env = make_env(LEAVING)
    obs, _, alive = env.reset(seed=0)
    assert alive.tolist() == [True, True, True]
    s1 = env.step(np.zeros(3, dtype=np.int64))
    assert s1.alive.tolist() == [True, True, True] and not s1.done
    s2 = env.step(np.zeros(3, dtype=np.int64))
    assert s2.terminated.tolist() == [True, False, False]
    assert s2.alive.tolist() == [False, True, True]
    assert np.all(s2.obs[0] == 0.0)
    s3 = env.step(np.zeros(3, dtype=np.int64))
    assert s3.reward[0] == 0.0 and not s3.terminated[0]
    env.step(np.zeros(3, dtype=np.int64))
    s5 = env.step(np.zeros(3, dtype=np.int64))
    # walker_1 terminated at 4; walker_2 is truncated at 5 and bootstraps from its last obs
    assert s5.done and s5.truncated.tolist() == [False, False, True]
    assert not s5.obs.any() and s5.final_obs is not None
    assert s5.final_obs[2].any() and not s5.final_obs[:2].any()
    assert s5.final_state is not None and np.array_equal(s5.final_state, s5.final_obs.reshape(-1))


def test_vector_episode_stats_with_leaving_agents() -> None:
    venv = make_vector_env(LEAVING, num_envs=2)
    venv.reset([0, 1])
    episodes = []
    for _ in range(5):
        episodes += venv.step([np.ones(2, dtype=np.int64)] * 3).episodes
    assert [e.length for e in episodes] == [5, 5]
    for e in episodes:
        assert e.return_mean == pytest.approx(e.return_sum / 3)


def test_training_with_leaving_agents_runs_and_masks(tmp_path: Path, tiny) -> None:
    cfg = tiny(**{"env": LEAVING, "algo.critic": "global", "algo.value_norm": True})
    summary = train(cfg, tmp_path / "run")
    assert summary["agents"] == ["walker_0", "walker_1", "walker_2"]
    assert summary["final_eval"]["episode_length_mean"] == 5.0


@pytest.mark.parametrize("env_id,kwargs,needle", [
    ("no_such_module_xyz", {}, "cannot import"),
    ("json", {}, "not a PettingZoo env"),
    ("tests.envs_for_tests:not_an_env", {}, "not a PettingZoo env"),
    ("mpe2.simple_spread_v4", {"no_such_kwarg": 1}, "env.kwargs"),
])
def test_bad_pettingzoo_envs(env_id: str, kwargs: dict, needle: str) -> None:
    with pytest.raises(ConfigError, match=needle):
        make_env(EnvConfig(family="pettingzoo", id=env_id, kwargs=kwargs))


def test_subprocess_vector_env_matches_sync() -> None:
    sub = EnvConfig(**{**SPREAD.__dict__, "vectorization": "subprocess", "num_workers": 2})
    a, b = make_vector_env(SPREAD, num_envs=3), make_vector_env(sub, num_envs=3)
    try:
        for x, y in zip(a.reset([0, 1, 2]), b.reset([0, 1, 2]), strict=True):
            assert np.array_equal(x, y)
        rng = np.random.default_rng(1)
        for _ in range(30):  # crosses an episode end (25 steps) and its autoreset
            actions = rng.integers(0, 5, size=(3, 3))
            s1, s2 = a.step(actions), b.step(actions)
            for name in ("obs", "state", "reward", "truncated", "done", "final_obs"):
                assert np.array_equal(getattr(s1, name), getattr(s2, name)), name
            assert [e.return_sum for e in s1.episodes] == [e.return_sum for e in s2.episodes]
    finally:
        a.close()
        b.close()
