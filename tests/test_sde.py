"""gSDE (model.sde): the head's Gaussian is the law of its noise, the rollout holds each row's
noise matrix for model.sde_sample_freq steps, and bad settings are one line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from gymnasium import spaces

from ppo_cli.config import ConfigError, TrainConfig, validate
from ppo_cli.groups import Group
from ppo_cli.learner import GroupLearner
from ppo_cli.networks import GaussianHead, SDEHead, StateDependentNormal, make_head

T, E, A, D = 8, 3, 2, 4


def test_the_heads_gaussian_is_the_law_of_features_times_noise() -> None:
    torch.manual_seed(0)
    head = SDEHead(5, 2, log_std_init=-0.5)
    with torch.no_grad():
        head.log_std.add_(torch.linspace(-0.4, 0.4, 10).reshape(5, 2))
    features = torch.randn(5)
    dist = head(features)
    assert isinstance(dist, StateDependentNormal)
    draws = torch.stack([dist.explore(head.noise(())) for _ in range(20000)])
    # the std of mean + latent @ noise is sqrt(sum_i latent_i^2 sigma_ij^2) in each dimension
    expected = (features.square() @ head.log_std.detach().exp().square()).sqrt()
    torch.testing.assert_close(dist.stddev, expected, rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(draws.std(0), expected, rtol=0.03, atol=0)
    torch.testing.assert_close(draws.mean(0), dist.mean, rtol=0, atol=0.03 * float(expected.max()))
    assert torch.isfinite(dist.log_prob(draws[:10])).all()


def test_the_noise_does_not_train_the_body_but_the_std_learns() -> None:
    head = SDEHead(3, 1)
    features = torch.randn(4, 3, requires_grad=True)
    dist = head(features)
    dist.log_prob(torch.zeros(4, 1)).sum().backward()
    assert head.log_std.grad is not None and head.log_std.grad.abs().sum() > 0
    # the features reach the loss through the mean only: with the mean's weights at zero,
    # nothing flows back into them
    features.grad = None
    with torch.no_grad():
        head.mean.weight.zero_()
    head(features).log_prob(torch.zeros(4, 1)).sum().backward()
    assert features.grad is not None and torch.count_nonzero(features.grad) == 0


def test_log_std_init_starts_either_head() -> None:
    box = spaces.Box(-1, 1, (2,))
    cfg = TrainConfig()
    cfg.model.log_std_init = -1.5
    gauss = make_head(box, 8, cfg.model)
    assert isinstance(gauss, GaussianHead) and torch.all(gauss.log_std == -1.5)
    cfg.model.sde = True
    sde = make_head(box, 8, cfg.model)
    assert isinstance(sde, SDEHead) and sde.log_std.shape == (8, 2)
    assert torch.all(sde.log_std == -1.5)


def learner(freq: int) -> GroupLearner:
    cfg = TrainConfig()
    cfg.env.num_envs, cfg.algo.num_steps, cfg.algo.num_minibatches = E, T, 1
    cfg.model.sde, cfg.model.sde_sample_freq = True, freq
    validate(cfg)
    torch.manual_seed(0)
    group = Group("agent", tuple(f"agent_{i}" for i in range(A)), tuple(range(A)))
    return GroupLearner(group, D, A * D, spaces.Box(-1, 1, (2,)), False, cfg,
                        torch.device("cpu"))


def noise_per_step(g: GroupLearner, rollouts: int = 2) -> list[torch.Tensor]:
    """The rollout's actions minus the means on one fixed observation: the noise of each step,
    which is the same wherever the noise matrix is."""
    obs = np.random.default_rng(0).normal(size=(E, A, D)).astype(np.float32)
    out = []
    for _ in range(rollouts):
        for t in range(T):
            g.receive(obs, obs.reshape(E, -1), np.ones((E, A), bool), None)
            action = g.act(t)
            mean = g.agent.dist(g.agent.actor_input(g.next_obs)).mean
            out.append(action - mean)
    return out


def test_the_noise_matrix_is_held_for_the_rollout_or_sde_sample_freq_steps() -> None:
    once = noise_per_step(learner(-1))
    assert all(torch.equal(n, once[0]) for n in once[1:T])  # one matrix for the rollout
    assert not torch.allclose(once[T], once[0])  # a new one at the next rollout's start
    assert not torch.allclose(once[0][0], once[0][1])  # each env copy its own
    assert not torch.allclose(once[0][:, 0], once[0][:, 1])  # each agent its own
    every = noise_per_step(learner(3), rollouts=1)
    for t in range(T):
        assert torch.equal(every[t], every[t - t % 3])  # held within each block of 3 steps
    for t in (3, 6):
        assert not torch.allclose(every[t], every[t - 1])  # drawn anew at each block


@pytest.mark.parametrize("freq", [0, -2])
def test_a_bad_sample_freq_is_one_line(freq: int) -> None:
    cfg = TrainConfig()
    cfg.model.sde_sample_freq = freq
    with pytest.raises(ConfigError, match=rf"model.sde_sample_freq={freq}: must be -1"):
        validate(cfg)


def test_sde_on_discrete_actions_is_one_line() -> None:
    cfg = TrainConfig()
    cfg.model.sde = True
    with pytest.raises(ConfigError, match=r"model.sde=true: needs a continuous .* Discrete\(3\)"):
        make_head(spaces.Discrete(3), 8, cfg.model)


@pytest.mark.parametrize("recurrent", [None, "gru"])
@pytest.mark.slow
def test_a_run_with_sde_trains_saves_and_evaluates(tmp_path: Path, recurrent: str | None) -> None:
    """Pendulum with gSDE through train(), also with a recurrent actor: the checkpoint holds
    the noise's log-std matrix, and the run ends with its evaluations."""
    from ppo_cli import runs
    from ppo_cli.train import train
    from tests.conftest import tiny_cartpole

    cfg = tiny_cartpole(**{"env.id": "Pendulum-v1", "env.name": "pendulum",
                           "model.sde": True, "model.sde_sample_freq": 4,
                           "model.recurrent": recurrent, "model.log_std_init": -1.0,
                           "total_timesteps": 512, "algo.num_steps": 32})
    summary = train(cfg, tmp_path / "run")
    assert np.isfinite(summary["final_eval_sampled"]["return_mean"])
    data = runs.load_checkpoint(runs.checkpoint_path(tmp_path / "run", "last"))
    (model,) = [g["model"] for g in data["groups"].values()]
    hidden = cfg.model.recurrent_hidden if recurrent else cfg.model.actor_hidden[-1]
    assert model["head.log_std"].shape == (hidden, 1)
    # the std learned from its start
    assert not torch.allclose(model["head.log_std"], torch.full((hidden, 1), -1.0))


def test_an_exploration_sample_is_the_mean_plus_features_times_its_rows_own_noise() -> None:
    """SB3's gSDE action: ``mean + latent @ noise`` with a noise matrix per row (each env
    copy and agent explores with its own)."""
    torch.manual_seed(1)
    head = SDEHead(4, 2, log_std_init=-0.3)
    features = torch.randn(3, 4)
    dist = head(features)
    noise = head.noise((3,))
    assert noise.shape == (3, 4, 2) and not torch.allclose(noise[0], noise[1])
    want = torch.stack([dist.mean[i] + features[i] @ noise[i] for i in range(3)])
    torch.testing.assert_close(dist.explore(noise), want)
