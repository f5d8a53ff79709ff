"""The Gymnasium adapters: truncation vs termination, autoreset, episode statistics."""

from __future__ import annotations

import numpy as np

from ppo_cli.config import EnvConfig
from ppo_cli.envs import make_vector_env


def test_sync_truncation_bootstraps_and_resets_same_step() -> None:
    venv = make_vector_env(EnvConfig(id="CartPole-v1", num_envs=2, max_episode_steps=5))
    obs, state, alive = venv.reset([0, 1])
    assert obs.shape == (2, 1, 4) and state.shape == (2, 4) and alive.all()
    for t in range(5):
        step = venv.step([np.array([t % 2, t % 2])])  # one array per agent: [E]
    assert step.done.all()
    assert step.truncated.all() and not step.terminated.any()
    assert not np.allclose(step.final_obs, step.obs)  # obs is already the next episode's
    assert [e.length for e in step.episodes] == [5, 5]
    assert [e.return_sum for e in step.episodes] == [5.0, 5.0]


def test_sync_termination_is_not_truncation() -> None:
    venv = make_vector_env(EnvConfig(id="CartPole-v1", num_envs=1))
    venv.reset([0])
    for _ in range(200):
        step = venv.step([np.array([1])])  # always push right: falls within ~10 steps
        if step.done.any():
            break
    assert step.terminated.all() and not step.truncated.any()
    assert step.episodes[0].length < 50


def test_native_next_step_autoreset_is_masked() -> None:
    venv = make_vector_env(EnvConfig(id="CartPole-v1", num_envs=3, vectorization="native",
                                     max_episode_steps=4))
    obs, _, alive = venv.reset([0, None, None])
    assert obs.shape == (3, 1, 4) and alive.all()
    steps = [venv.step([np.full(3, t % 2)]) for t in range(9)]
    # steps 0-3: an episode truncated at 4; step 4: the autoreset step, masked; 5-8: the next
    assert steps[3].truncated.all() and steps[3].done.all()
    assert not steps[3].alive.any()
    assert steps[4].reward.sum() == 0.0 and not steps[4].done.any() and steps[4].alive.all()
    assert steps[8].done.all()
    lengths = [e.length for s in steps for e in s.episodes]
    assert lengths == [4, 4, 4, 4, 4, 4]
    assert all(e.return_sum == 4.0 for s in steps for e in s.episodes)


def test_user_env_class_with_kwargs_trains(tmp_path, tiny) -> None:
    from ppo_cli.train import train

    env = EnvConfig(name="gym", id="tests.envs_for_tests:ChainEnv", kwargs={"length": 5},
                    max_episode_steps=20)
    summary = train(tiny(env=env), tmp_path / "run")
    assert summary["env"] == "tests.envs_for_tests:ChainEnv"
    assert summary["final_eval"]["episodes"] == 3
    venv = make_vector_env(env, num_envs=1)
    obs, _, _ = venv.reset([0])
    assert obs.shape == (1, 1, 5)  # a Discrete observation, one-hot by the adapter


def test_multidiscrete_actions_train(tmp_path, tiny) -> None:
    from ppo_cli.train import train

    env = EnvConfig(name="gym", id="tests.envs_for_tests:MultiDiscreteChainEnv",
                    max_episode_steps=20)
    summary = train(tiny(env=env), tmp_path / "run")
    assert summary["final_eval"]["episodes"] == 3
