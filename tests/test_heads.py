"""Action heads against torch.distributions; actions clipped to the bounds for the env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from torch.distributions import Categorical, Normal

from ppo_cli.envs.spaces import action_shape, check_action_space, to_env_action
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


@pytest.mark.parametrize("masked", [False, True])
def test_a_rollouts_categorical_draw_is_the_distributions_to_the_bit(masked: bool) -> None:
    """CategoricalHead.sample (the rollout's step, no distribution built) draws the actions
    that ``Categorical(logits).sample()`` draws from the same generator state, for ``[E, A]``
    rows, and gives their log-probabilities exactly; illegal actions are never drawn."""
    torch.manual_seed(0)
    head = CategoricalHead(8, 5)
    x = torch.randn(6, 3, 8) * 4
    mask = (torch.rand(6, 3, 5) < 0.5) if masked else None
    if mask is not None:
        mask[..., 1] = True
    for seed in range(5):
        torch.manual_seed(seed)
        want = head(x, mask)
        action = want.sample()
        torch.manual_seed(seed)
        got, logprob = head.sample(x, mask)
        assert torch.equal(got, action)
        assert torch.equal(logprob, want.log_prob(action))
        if mask is not None:
            assert mask.gather(-1, got.unsqueeze(-1)).all()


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
    # an integer Box: the nearest whole action within the bounds (a cast alone truncated
    # 9.99 to 9 and -0.6 to 0), and a sample far past a bound stays at it
    whole = gym.spaces.Box(0, 10, (4,), np.int64)
    out = to_env_action(whole, np.array([0.9, 9.99, -0.6, 1e30]))
    assert out.dtype == np.int64 and out.tolist() == [1, 10, 0, 10]
    with pytest.raises(ConfigError, match="not supported yet"):
        check_action_space(gym.spaces.Box(-np.inf, np.inf, (2,)), "env.id='x'")
    with pytest.raises(ConfigError, match="not supported yet"):
        check_action_space(gym.spaces.MultiBinary(3), "env.id='x'")


def test_multicategorical_head_sums_independent_categoricals() -> None:
    from ppo_cli.networks import MultiCategoricalHead

    torch.manual_seed(0)
    head = MultiCategoricalHead(6, [2, 3, 4])
    x = torch.randn(10, 6)
    dist = head(x)
    a = dist.sample()
    assert a.shape == (10, 3)
    assert (a[:, 0] < 2).all() and (a[:, 1] < 3).all() and (a[:, 2] < 4).all()
    parts = head.logits(x).split([2, 3, 4], dim=-1)
    refs = [Categorical(logits=p) for p in parts]
    assert torch.allclose(dist.log_prob(a), sum(r.log_prob(a[:, i]) for i, r in enumerate(refs)))
    assert torch.allclose(dist.entropy(), sum(r.entropy() for r in refs))
    assert torch.equal(head.mode(dist)[:, 1], refs[1].probs.argmax(-1))


def test_discrete_start_offsets_are_applied_for_the_env() -> None:
    from ppo_cli.envs.spaces import sample_action

    space = gym.spaces.Discrete(3, start=-1)
    assert to_env_action(space, np.array(0)) == -1
    md = gym.spaces.MultiDiscrete([2, 3], start=[1, 5])
    assert to_env_action(md, np.array([1, 2])).tolist() == [2, 7]
    md.seed(0)
    for _ in range(20):
        s = sample_action(md)
        assert 0 <= s[0] < 2 and 0 <= s[1] < 3


@pytest.mark.parametrize("space", [gym.spaces.Discrete(5), gym.spaces.MultiDiscrete([2, 3, 4]),
                                   gym.spaces.Box(-1, 1, (3,))])
def test_untrained_policy_is_near_uniform_or_centred(space: gym.Space) -> None:
    """The output layer starts with gain 0.01 (as in the official MAPPO and CleanRL code): the
    first policy is close to uniform, and a Gaussian's mean close to 0, whatever the input."""
    torch.manual_seed(0)
    head = make_head(space, 64)
    features = torch.randn(256, 64)
    dist = head(features)
    if isinstance(space, gym.spaces.Box):
        assert dist.mean.abs().max() < 0.05
    else:
        parts = [dist] if isinstance(space, gym.spaces.Discrete) else dist.dists
        for part in parts:
            n = part.probs.shape[-1]
            assert (part.probs - 1.0 / n).abs().max() < 0.02


def test_multicategorical_over_batch_dims() -> None:
    """Rows of a rollout ``[T, E, A]``: log-probs, entropies and greedy actions per row."""
    from ppo_cli.networks import MultiCategoricalHead

    torch.manual_seed(0)
    head = MultiCategoricalHead(6, [2, 3])
    x = torch.randn(4, 5, 2, 6) * 30  # far from uniform, so the greedy action is clear
    dist = head(x)
    a = dist.sample()
    assert a.shape == (4, 5, 2, 2)
    parts = [Categorical(logits=p) for p in head.logits(x).split([2, 3], dim=-1)]
    torch.testing.assert_close(dist.log_prob(a), parts[0].log_prob(a[..., 0])
                               + parts[1].log_prob(a[..., 1]))
    torch.testing.assert_close(dist.entropy(), parts[0].entropy() + parts[1].entropy())
    mode = head.mode(dist)
    assert mode.shape == (4, 5, 2, 2)
    assert torch.equal(mode[..., 1], parts[1].probs.argmax(-1))


@pytest.mark.parametrize("sde", [False, True])
def test_ortho_init_false_leaves_every_layer_as_pytorch_initialises_it(sde: bool) -> None:
    """model.ortho_init=false (Stable-Baselines3's ortho_init=False): no layer keeps the
    orthogonal weights and zero biases, and the log-std stays at model.log_std_init."""
    from ppo_cli.config import ModelConfig
    from ppo_cli.networks import ActorCritic

    def linears(ortho: bool) -> list[torch.nn.Linear]:
        model = ModelConfig(ortho_init=ortho, sde=sde, log_std_init=-2.0)
        torch.manual_seed(0)
        net = ActorCritic(4, 4, 1, gym.spaces.Box(-1, 1, (2,)), model)
        assert torch.all(net.head.log_std == -2.0)
        return [m for m in net.modules() if isinstance(m, torch.nn.Linear)]

    def orthogonal(w: torch.Tensor) -> bool:
        rows = w if w.shape[0] <= w.shape[1] else w.T  # the orthogonal rows or columns
        g = rows @ rows.T
        return torch.allclose(g, g[0, 0] * torch.eye(len(g)), atol=1e-5)

    ortho, default = linears(True), linears(False)
    assert len(ortho) == len(default) == 6  # two hidden layers each, the mean, the value
    assert all(orthogonal(m.weight) and torch.all(m.bias == 0) for m in ortho)
    for m in default:
        bound = 1 / m.in_features ** 0.5  # nn.Linear.reset_parameters: U(-bound, bound)
        assert torch.all(m.bias != 0)
        assert min(m.weight.shape) == 1 or not orthogonal(m.weight)  # one row: trivially so
        assert m.weight.abs().max() <= bound and m.bias.abs().max() <= bound


@pytest.mark.parametrize("space", [gym.spaces.Discrete(5), gym.spaces.MultiDiscrete([3, 4]),
                                   gym.spaces.Box(-1, 1, (3,)), "sde"])
def test_greedy_is_the_distributions_mode_masks_included(space: gym.Space | str) -> None:
    """The greedy action that evaluation takes without building a distribution is the mode of
    the head's distribution: argmax of the probabilities over the legal actions, the mean."""
    from ppo_cli.config import ModelConfig

    torch.manual_seed(3)
    sde = space == "sde"
    head = make_head(gym.spaces.Box(-1, 1, (3,)) if sde else space, 8, ModelConfig(sde=sde))
    x = torch.randn(64, 8) * 3
    mask = None
    if isinstance(space, gym.spaces.Discrete):
        mask = torch.rand(64, 5) < 0.5
        mask[:, 2] = True  # one legal action at least
        # the most likely action of every row is illegal: greedy has to skip it
        with torch.no_grad():
            best = head.logits(x).argmax(-1)
        mask[torch.arange(64), best] = False
        mask[best == 2, 0] = True
    greedy = head.greedy(x, mask)
    assert torch.equal(greedy, head.mode(head(x, mask)))
    if mask is not None:
        assert mask[torch.arange(64), greedy].all()


def test_a_gaussian_head_starts_at_std_one_and_a_near_zero_mean() -> None:
    """CleanRL's continuous actor: log-std 0, the mean's layer orthogonal with gain 0.01 (so
    every first action is a draw from about N(0, 1)); gSDE's head likewise."""
    from ppo_cli.networks import SDEHead

    for head in (GaussianHead(16, 3), SDEHead(16, 3)):
        torch.testing.assert_close(head.log_std.exp(), torch.ones_like(head.log_std))
        singular = torch.linalg.svdvals(head.mean.weight)
        torch.testing.assert_close(singular, torch.full_like(singular, 0.01))


def test_multi_discrete_greedy_is_each_dimensions_argmax_for_any_leading_rows() -> None:
    """``[E, A, F]`` features (env copies x agents, as a rollout's step has them) give
    ``[E, A, dims]`` actions, each the most likely value of its dimension: the distribution's
    mode."""
    from ppo_cli.networks import MultiCategoricalHead

    torch.manual_seed(0)
    head = MultiCategoricalHead(6, [2, 3, 4])
    features = torch.randn(5, 2, 6)
    greedy = head.greedy(features)
    assert greedy.shape == (5, 2, 3)
    assert torch.equal(greedy, MultiCategoricalHead.mode(head(features)))
