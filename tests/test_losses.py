"""The clipped surrogate and value losses against hand-computed values."""

import copy
import math

import pytest
import torch

from ppo_cli.update import explained_variance, masked_mean, policy_loss, value_loss


def test_clipped_surrogate_hand_computed():
    ratios = torch.tensor([1.5, 0.5, 1.1, 0.7])
    adv = torch.tensor([1.0, 1.0, -2.0, -1.0])
    old = torch.zeros(4)
    new = ratios.log()
    mask = torch.ones(4)
    loss, kl, clipfrac = policy_loss(new, old, adv, 0.2, mask)
    # per row: -min(r A, clip(r) A)
    rows = [-min(1.5 * 1, 1.2 * 1), -min(0.5 * 1, 0.8 * 1), -min(1.1 * -2, 1.1 * -2),
            -min(0.7 * -1, 0.8 * -1)]
    assert loss.item() == pytest.approx(sum(rows) / 4)
    assert clipfrac.item() == pytest.approx(3 / 4)  # 1.5, 0.5 and 0.7 are outside [0.8, 1.2]
    expected_kl = sum((r - 1) - math.log(r) for r in [1.5, 0.5, 1.1, 0.7]) / 4
    assert kl.item() == pytest.approx(expected_kl, rel=1e-5)


def test_unclipped_loss_is_vanilla_policy_gradient():
    """clip_coef=None (A2C): at ratio 1 the gradient is that of -log pi * A."""
    logits = torch.tensor([0.3, -0.2, 0.5], requires_grad=True)
    logp = torch.log_softmax(logits, -1)
    adv = torch.tensor([2.0, -1.0, 0.5])
    loss, _, clipfrac = policy_loss(logp, logp.detach(), adv, None, torch.ones(3))
    (g1,) = torch.autograd.grad(loss, logits, retain_graph=True)
    (g2,) = torch.autograd.grad(-(logp * adv).mean(), logits)
    assert torch.allclose(g1, g2)
    assert clipfrac.item() == 0.0


def test_mask_drops_padding_rows():
    new = torch.tensor([0.1, 5.0])
    loss, _, _ = policy_loss(new, torch.zeros(2), torch.tensor([1.0, 100.0]), 0.2,
                             torch.tensor([1.0, 0.0]))
    assert loss.item() == pytest.approx(-math.exp(0.1))


def test_value_loss_hand_computed():
    new = torch.tensor([1.0, 3.0])
    old = torch.tensor([0.0, 2.0])
    ret = torch.tensor([2.0, 2.0])
    mask = torch.ones(2)
    assert value_loss(new, old, ret, None, mask).item() == pytest.approx(0.5 * (1 + 1) / 2)
    # clipped at 0.5: row 0 -> v_clip 0.5, (0.5-2)^2 = 2.25 > 1; row 1 -> 2.5, 0.25 < 1
    assert value_loss(new, old, ret, 0.5, mask).item() == pytest.approx(0.5 * (2.25 + 1) / 2)


def test_masked_mean_and_explained_variance():
    x = torch.tensor([1.0, 2.0, 100.0])
    m = torch.tensor([1.0, 1.0, 0.0])
    assert masked_mean(x, m).item() == pytest.approx(1.5)
    ret = torch.tensor([1.0, 2.0, 3.0, 7.0])
    assert explained_variance(ret, ret, torch.ones(4)) == pytest.approx(1.0)
    assert explained_variance(torch.zeros(4), ret, torch.ones(4)) < 0.0 + 1e-6


def test_normalize_over_masked_rows_matches_torch():
    from ppo_cli.update import normalize

    x = torch.tensor([1.0, 2.0, 4.0, 100.0])
    m = torch.tensor([1.0, 1.0, 1.0, 0.0])
    kept = x[:3]
    expected = (kept - kept.mean()) / (kept.std() + 1e-8)
    assert torch.allclose(normalize(x, m)[:3], expected)
    assert torch.allclose(normalize(kept, torch.ones(3)), expected)


def test_clip_grad_norm_is_torchs() -> None:
    """The four-op gradient clipping scales the gradients exactly as torch's own does, below,
    at and above the limit."""
    import torch
    from torch import nn

    from ppo_cli.update import clip_grad_norm

    for max_norm in (0.05, 1.0, 1e3):
        torch.manual_seed(0)
        a = nn.Sequential(nn.Linear(5, 7), nn.Tanh(), nn.Linear(7, 3))
        b = copy.deepcopy(a)
        x = torch.randn(11, 5)
        for net in (a, b):
            net(x).square().sum().backward()
        want = nn.utils.clip_grad_norm_(list(a.parameters()), max_norm)
        got = clip_grad_norm(list(b.parameters()), max_norm)
        torch.testing.assert_close(got, want, rtol=0, atol=0)
        for pa, pb in zip(a.parameters(), b.parameters(), strict=True):
            torch.testing.assert_close(pb.grad, pa.grad, rtol=0, atol=0)


def test_huber_is_quadratic_inside_delta_and_linear_beyond() -> None:
    from ppo_cli.update import huber

    e = torch.tensor([0.5, -0.5, 3.0, -3.0])
    torch.testing.assert_close(huber(e, 1.0), torch.tensor([0.125, 0.125, 2.5, 2.5]))


def test_gradient_clipping_without_gradients_is_a_zero_norm() -> None:
    from ppo_cli.update import clip_grad_norm

    p = torch.nn.Parameter(torch.ones(3))
    assert clip_grad_norm([p], 1.0).item() == 0.0 and p.grad is None
