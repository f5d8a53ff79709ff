"""env.time_feature: t / T after each agent's own observation columns and at the end of the
global state, the rest of the env untouched; bad settings refused with one line."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ppo_cli.config import EnvConfig, TrainConfig, validate
from ppo_cli.envs import make_env
from ppo_cli.errors import ConfigError
from tests.conftest import compose_cfg


def actions_for(env, rng: np.random.Generator) -> list[np.ndarray]:
    return [np.int64(rng.integers(env.action_spaces[a].n)) for a in env.agents]


@pytest.mark.parametrize("preset", ["simple_spread", "simple_speaker_listener"])
def test_each_agent_sees_the_steps_used_so_far_beside_the_envs_own_observation(preset: str
                                                                               ) -> None:
    """Step for step against the same env without the feature (same seed, same actions): each
    agent's own columns, the state and every flag are the same, and the extra column after
    an agent's own columns (speaker and listener differ in width) is t / 25, reset to 0 with
    each episode; the observation the truncation bootstraps from says 25 / 25."""
    cfg = compose_cfg([f"env={preset}", "algo=mappo"]).env
    plain = make_env(dataclasses.replace(cfg, time_feature=False))
    timed = make_env(dataclasses.replace(cfg, time_feature=True))
    assert timed.obs_dims == [d + 1 for d in plain.obs_dims]
    assert timed.state_dim == plain.state_dim + 1
    rng = np.random.default_rng(0)
    for episode in range(2):
        (o1, s1, _), (o2, s2, _) = plain.reset(seed=episode), timed.reset(seed=episode)
        t = 0
        while True:
            for i, d in enumerate(plain.obs_dims):
                np.testing.assert_array_equal(o2[i, :d], o1[i, :d])
                assert o2[i, d] == np.float32(t / 25)
            np.testing.assert_array_equal(s2[:-1], s1)
            assert s2[-1] == np.float32(t / 25)
            act = actions_for(plain, rng)
            a, b = plain.step(act), timed.step(act)
            t += 1
            for key in ("reward", "terminated", "truncated", "alive"):
                np.testing.assert_array_equal(getattr(b, key), getattr(a, key))
            assert a.done == b.done
            if a.done:
                assert t == 25 and b.truncated.all()
                final = b.obs if b.final_obs is None else b.final_obs
                assert [final[i, d] for i, d in enumerate(plain.obs_dims)] == [1.0] * len(
                    plain.agents)
                assert (b.state if b.final_state is None else b.final_state)[-1] == 1.0
                break
            o1, s1, o2, s2 = a.obs, a.state, b.obs, b.state


def test_a_gymnasium_env_divides_by_env_max_episode_steps() -> None:
    env = make_env(EnvConfig(id="CartPole-v1", max_episode_steps=8, time_feature=True))
    obs, _, _ = env.reset(seed=0)
    assert env.obs_dims == [5] and env.observation_spaces["agent_0"].shape == (5,)
    assert obs[0, 4] == 0.0
    for t in range(1, 4):
        step = env.step([np.int64(t % 2)])
        assert step.obs[0, 4] == np.float32(t / 8)


@pytest.mark.parametrize("env, needle", [
    (dict(family="vmas", id="navigation", max_episode_steps=100),
     "for env.family gymnasium or pettingzoo, not vmas"),
    (dict(family="aec", id="pettingzoo.classic.tictactoe_v3"),
     "for env.family gymnasium or pettingzoo, not aec"),
    (dict(id="CartPole-v1", vectorization="native", max_episode_steps=50),
     "not with env.vectorization=native"),
    (dict(id="CartPole-v1"), "needs the episode's step limit; set env.max_episode_steps"),
])
def test_settings_the_feature_cannot_serve_are_one_line(env: dict, needle: str) -> None:
    cfg = TrainConfig(env=EnvConfig(time_feature=True, **env))
    with pytest.raises(ConfigError) as e:
        validate(cfg)
    assert str(e.value).startswith("env.time_feature=true: ") and needle in str(e.value)
    assert "\n" not in str(e.value)


def test_image_observations_are_refused_with_the_agent_and_its_space() -> None:
    with pytest.raises(ConfigError, match=r"^env.time_feature=true: needs flat \(1-D Box\) "
                                          r"observations; agent_0's is Box\(0, 255"):
        make_env(EnvConfig(id="tests.envs_for_tests:PixelChainEnv", max_episode_steps=20,
                           time_feature=True))


def test_a_tuple_space_envs_truncated_agents_bootstrap_from_the_time_they_ended_at() -> None:
    """LBF (Tuple spaces, no final observation of its own) cut off at 5 steps: the
    observation its truncated agents bootstrap from says 5 / 5, as the global state does,
    not the 0 of an agent no longer present."""
    pytest.importorskip("lbforaging")
    cfg = compose_cfg(["env=lbf", "algo=ippo"]).env
    env = make_env(dataclasses.replace(cfg, time_feature=True, max_episode_steps=5))
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for t in range(1, 6):
        s = env.step(actions_for(env, rng))
        assert s.done == (t == 5)
    assert s.truncated.all()
    final = s.obs if s.final_obs is None else s.final_obs
    assert [final[i, d - 1] for i, d in enumerate(env.obs_dims)] == [1.0] * len(env.agents)
    assert (s.state if s.final_state is None else s.final_state)[-1] == 1.0
