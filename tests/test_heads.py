"""Action heads against torch.distributions; actions clipped to the bounds for the env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from torch.distributions import Categorical, Normal

from ppo_cli.envs.base import action_shape, check_action_space, to_env_action
from ppo_cli.errors import ConfigError
from ppo_cli.networks import CategoricalHead, GaussianHead, make_head


def test_categorical_head_matches_torch() -> None:
    torch.manual_seed(0)
    head = CategoricalHead(8, 5)
    x = torch.randn(16, 8)
    dist = head(x)
    ref = Categorical(logits=head.logits(x))
    a = dist.sample()
    assert torch.allclose(dist.log_prob(a), ref.log_prob(a))
    assert torch.allclose(dist.entropy(), ref.entropy())
    assert torch.equal(head.mode(dist), ref.probs.argmax(-1))


def test_gaussian_head_matches_torch() -> None:
    torch.manual_seed(0)
    head = GaussianHead(8, 3)
    with torch.no_grad():
        head.log_std.copy_(torch.tensor([-0.5, 0.0, 0.3]))
    x = torch.randn(16, 8)
    dist = head(x)
    ref = Normal(head.mean(x), head.log_std.exp())
    a = dist.sample()
    assert a.shape == (16, 3)
    assert torch.allclose(dist.log_prob(a), ref.log_prob(a).sum(-1))
    assert torch.allclose(dist.entropy(), ref.entropy().sum(-1))
    assert torch.equal(head.mode(dist), head.mean(x))


def test_make_head_by_space() -> None:
    assert isinstance(make_head(gym.spaces.Discrete(3), 4), CategoricalHead)
    assert isinstance(make_head(gym.spaces.Box(-1, 1, (2,)), 4), GaussianHead)
    with pytest.raises(ValueError):
        make_head(gym.spaces.Box(-1, 1, (2, 2)), 4)


def test_box_actions_are_clipped_for_the_env_only() -> None:
    space = gym.spaces.Box(-2.0, 2.0, (2,), np.float32)
    assert action_shape(space) == (2,) and action_shape(gym.spaces.Discrete(2)) == ()
    out = to_env_action(space, np.array([3.5, -0.5]))
    assert out.dtype == np.float32 and out.tolist() == [2.0, -0.5]
    assert to_env_action(gym.spaces.Discrete(4), np.array(3)) == 3
    with pytest.raises(ConfigError, match="not supported yet"):
        check_action_space(gym.spaces.Box(-np.inf, np.inf, (2,)), "env.id='x'")
    with pytest.raises(ConfigError, match="not supported yet"):
        check_action_space(gym.spaces.MultiBinary(3), "env.id='x'")
