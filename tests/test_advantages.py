"""GAE against hand-computed values, with termination and truncation."""

import pytest
import torch

from ppo_cli.advantages import compute_gae


def test_gae_hand_computed_with_termination_and_truncation():
    g, lam = 0.9, 0.5
    # one env, 4 steps: step 1 terminates, step 2 is truncated (bootstraps from 5.0)
    rewards = torch.tensor([1.0, 2.0, 3.0, 4.0])
    values = torch.tensor([0.5, 1.0, 1.5, 2.0])
    next_values = torch.tensor([1.0, 99.0, 5.0, 3.0])  # 99 is ignored: terminal
    terminated = torch.tensor([0.0, 1.0, 0.0, 0.0])
    episode_end = torch.tensor([0.0, 1.0, 1.0, 0.0])
    adv, ret = compute_gae(rewards, values, next_values, terminated, episode_end, g, lam)
    d3 = 4.0 + g * 3.0 - 2.0  # 4.7, bootstraps from the last value
    d2 = 3.0 + g * 5.0 - 1.5  # 6.0, truncated: bootstraps from the final observation's value
    d1 = 2.0 - 1.0  # 1.0, terminated: no bootstrap
    d0 = 1.0 + g * 1.0 - 0.5  # 1.4
    a3 = d3
    a2 = d2  # the episode ended: nothing flows back from step 3
    a1 = d1
    a0 = d0 + g * lam * a1
    assert adv.tolist() == pytest.approx([a0, a1, a2, a3])
    assert ret.tolist() == pytest.approx([a0 + 0.5, a1 + 1.0, a2 + 1.5, a3 + 2.0])


def test_truncation_bootstrap_matches_infinite_horizon():
    """Reward 1 forever: with V = 1/(1-gamma) exact, a truncated episode has zero advantage
    everywhere, as an infinite-horizon one would; without the bootstrap it would not."""
    g = 0.98
    v = 1.0 / (1.0 - g)
    T = 10
    rewards = torch.ones(T, 3)
    values = torch.full((T, 3), v)
    next_values = torch.full((T, 3), v)
    terminated = torch.zeros(T, 3)
    episode_end = torch.zeros(T, 3)
    episode_end[4] = 1.0  # truncated at step 4
    adv, ret = compute_gae(rewards, values, next_values, terminated, episode_end, g, 0.95)
    assert torch.allclose(adv, torch.zeros_like(adv), atol=1e-4)
    assert torch.allclose(ret, values, atol=1e-4)
    # treating the truncation as a termination would be wrong by gamma * V at that step
    adv_wrong, _ = compute_gae(rewards, values, next_values, episode_end, episode_end, g, 0.95)
    assert adv_wrong[4, 0].item() == pytest.approx(1.0 - v)


def test_lambda_one_gives_discounted_return_minus_value():
    g = 0.5
    rewards = torch.tensor([1.0, 1.0, 1.0])
    values = torch.tensor([0.2, 0.1, 0.3])
    next_values = torch.tensor([0.1, 0.3, 0.0])
    terminated = torch.tensor([0.0, 0.0, 1.0])
    adv, ret = compute_gae(rewards, values, next_values, terminated, terminated, g, 1.0)
    assert ret.tolist() == pytest.approx([1 + 0.5 + 0.25, 1 + 0.5, 1.0])
