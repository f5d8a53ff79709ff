"""Edge cases that mutation testing found unguarded: clipping bounds, statistics that must not
move at evaluation, an update stopped before its first step, worker errors, episode counters
across episodes, the observation a truncated agent bootstraps from."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from gymnasium import spaces

from ppo_cli.config import AlgoConfig, EnvConfig, ModelConfig
from ppo_cli.envs import make_vector_env
from ppo_cli.errors import RemoteError
from ppo_cli.networks import ActorCritic, make_head
from ppo_cli.normalization import ObsNormalizer, RewardScaler
from ppo_cli.update import Batch, explained_variance, normalize, ppo_update


def test_observation_and_state_are_clipped_on_both_sides_and_stay_put_at_evaluation() -> None:
    norm = ObsNormalizer(2, 2, clip=1.5)
    data = torch.tensor([[0.0, 1.0], [2.0, 3.0]])
    norm.state(data, update=True)
    norm.obs(data, update=True)
    before = norm.state_rms.state_dict(), norm.obs_rms.state_dict()
    far = torch.tensor([[-100.0, 100.0]])
    torch.testing.assert_close(norm.state(far), torch.tensor([[-1.5, 1.5]]))
    torch.testing.assert_close(norm.obs(far), torch.tensor([[-1.5, 1.5]]))
    after = norm.state_rms.state_dict(), norm.obs_rms.state_dict()
    for b, a in zip(before, after, strict=True):  # evaluation reads, never updates
        assert torch.equal(b["mean"], a["mean"]) and b["count"] == a["count"]


def test_scaled_rewards_are_clipped_on_both_sides() -> None:
    scaler = RewardScaler((2,), 0.99, clip=2.0)
    ends = torch.ones(2, dtype=torch.bool)
    for _ in range(20):  # small returns first: the running std is small
        scaler(torch.tensor([0.1, -0.1]), torch.ones(2), ends)
    out = scaler(torch.tensor([1e4, -1e4]), torch.ones(2), ends)
    assert out.tolist() == [2.0, -2.0]


def test_learner_updates_the_state_statistics_with_training_data() -> None:
    from ppo_cli.config import TrainConfig, validate
    from ppo_cli.groups import Group
    from ppo_cli.learner import GroupLearner

    cfg = TrainConfig()
    cfg.env.num_envs, cfg.algo.num_steps, cfg.algo.num_minibatches = 2, 4, 1
    cfg.algo.norm_obs, cfg.algo.critic = True, "global"
    validate(cfg)
    learner = GroupLearner(Group("a", ("a_0",), (0,)), 3, 3, spaces.Discrete(2), False, cfg,
                           torch.device("cpu"))
    obs = np.full((2, 1, 3), 4.0, np.float32)
    learner.receive(obs, obs.reshape(2, -1), np.ones((2, 1), bool), None)
    assert learner.obs_norm is not None
    assert learner.obs_norm.state_rms.count == pytest.approx(2 + 1e-4)
    assert learner.obs_norm.obs_rms.count == pytest.approx(2 + 1e-4)
    learner.policy.act(obs, None, True)  # evaluation: no update
    assert learner.obs_norm.obs_rms.count == pytest.approx(2 + 1e-4)


def test_explained_variance_of_constant_returns_is_nan() -> None:
    assert math.isnan(explained_variance(torch.arange(4.0), torch.full((4,), 2.0),
                                         torch.ones(4)))


def test_single_row_normalizes_to_zero() -> None:
    out = normalize(torch.tensor([5.0, 7.0]), torch.tensor([1.0, 0.0]))
    assert out[0].item() == 0.0


def test_update_stopped_before_its_first_step_reports_nan_and_no_epoch() -> None:
    torch.manual_seed(0)
    agent = ActorCritic(2, 2, 1, spaces.Discrete(2), ModelConfig())
    n = 32
    obs = torch.randn(n, 2)
    with torch.no_grad():
        actions = agent.dist(obs).sample()
    batch = Batch(actor_in=obs, critic_in=obs, actions=actions,
                  logprobs=torch.full((n,), -5.0),  # far from the policy: KL is large at once
                  advantages=torch.randn(n), returns=torch.randn(n), values=torch.zeros(n),
                  mask=torch.ones(n))
    before = [p.clone() for p in agent.parameters()]
    stats = ppo_update(agent, torch.optim.Adam(agent.parameters()), batch,
                       AlgoConfig(target_kl=0.01), 0.2, torch.Generator().manual_seed(0))
    assert stats["early_stop"] == 1.0 and stats["epochs"] == 0.0
    assert all(math.isnan(stats[k]) for k in ("policy_loss", "value_loss", "entropy"))
    assert all(torch.equal(p, q) for p, q in zip(before, agent.parameters(), strict=True))


def test_multidiscrete_of_two_dims_has_no_head() -> None:
    with pytest.raises(ValueError, match="no action head"):
        make_head(spaces.MultiDiscrete([[2, 2], [2, 2]]), 8)


@pytest.mark.slow
def test_subprocess_worker_errors_are_raised_in_the_trainer() -> None:
    cfg = EnvConfig(id="tests.envs_for_tests:FailingChainEnv", kwargs={"fail_at": 2},
                    num_envs=2, vectorization="subprocess", num_workers=2,
                    max_episode_steps=50)
    envs = make_vector_env(cfg)
    try:
        envs.reset([0, 1])
        envs.step([np.zeros(2, dtype=np.int64)])
        with pytest.raises(RemoteError, match="chain broke at its step 2") as e:
            envs.step([np.zeros(2, dtype=np.int64)])
        assert "Traceback in the worker process" in str(e.value)
    finally:
        envs.close()


def test_episode_counters_restart_at_zero_for_the_next_episode() -> None:
    cfg = EnvConfig(family="pettingzoo", id="tests.envs_for_tests:parallel_env",
                    kwargs={"max_steps": 5}, num_envs=1)
    envs = make_vector_env(cfg)
    envs.reset([0])
    episodes = []
    while len(episodes) < 3:
        episodes += envs.step([np.ones(1, dtype=np.int64)] * 3).episodes
    assert [e.length for e in episodes] == [5, 5, 5]
    assert all(0 <= e.return_sum <= 2 + 4 + 5 for e in episodes)
    for e in episodes:  # each episode's returns are its own: no carry-over from the last
        assert e.returns.max() <= 5


def test_truncated_agents_bootstrap_from_their_own_last_observation() -> None:
    """walker_2 is truncated at step 5: its final observation is its last one (t = 0.5), while
    the next observation row already holds the next episode."""
    cfg = EnvConfig(family="pettingzoo", id="tests.envs_for_tests:parallel_env",
                    kwargs={"max_steps": 5}, num_envs=1)
    envs = make_vector_env(cfg)
    envs.reset([0])
    for _ in range(4):
        step = envs.step([np.ones(1, dtype=np.int64)] * 3)
    step = envs.step([np.ones(1, dtype=np.int64)] * 3)
    assert step.truncated[0, 2] and step.done[0]
    assert step.final_obs[0, 2, 1] == pytest.approx(0.5)  # t / 10 at the truncating step
    assert step.obs[0, 2, 1] == pytest.approx(0.0)  # the next episode's first observation
