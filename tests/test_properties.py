"""Property-based tests where an oracle exists: GAE against a plain loop, running statistics
and the reward scaler against numpy, the masked normalization of advantages."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from ppo_cli.advantages import compute_gae
from ppo_cli.normalization import ObsNormalizer, RewardScaler, RunningMeanStd
from ppo_cli.update import normalize
from tests.conftest import examples

floats = st.floats(-10.0, 10.0, allow_nan=False, width=32)


def gae_reference(rewards, values, next_values, terminated, episode_end, gamma, lam):
    """GAE by its definition, one trajectory cell at a time, in plain Python."""
    T = rewards.shape[0]
    adv = np.zeros_like(values, dtype=np.float64)
    for idx in np.ndindex(*rewards.shape[1:]):
        running = 0.0
        for t in reversed(range(T)):
            r, v, nv = (float(x[(t, *idx)]) for x in (rewards, values, next_values))
            bootstrap = 0.0 if terminated[(t, *idx)] else gamma * nv
            delta = r + bootstrap - v
            running = delta + (0.0 if episode_end[(t, *idx)] else gamma * lam * running)
            adv[(t, *idx)] = running
    return adv, adv + values


@st.composite
def rollouts(draw: st.DrawFn):
    T = draw(st.integers(1, 12))
    trailing = tuple(draw(st.lists(st.integers(1, 3), max_size=2)))
    shape = (T, *trailing)
    rewards = draw(arrays(np.float32, shape, elements=floats))
    values = draw(arrays(np.float32, shape, elements=floats))
    next_values = draw(arrays(np.float32, shape, elements=floats))
    terminated = draw(arrays(np.bool_, shape))
    truncated = draw(arrays(np.bool_, shape))
    episode_end = terminated | truncated  # a terminal step always ends the trajectory
    gamma = draw(st.floats(0.0, 1.0))
    lam = draw(st.floats(0.0, 1.0))
    return rewards, values, next_values, terminated, episode_end, gamma, lam


@settings(max_examples=examples(200), deadline=None)
@given(rollouts())
def test_gae_equals_the_reference_loop(rollout) -> None:
    rewards, values, next_values, terminated, episode_end, gamma, lam = rollout
    adv, ret = compute_gae(*(torch.as_tensor(x) for x in rollout[:5]), gamma, lam)
    ref_adv, ref_ret = gae_reference(*rollout)
    np.testing.assert_allclose(adv.numpy(), ref_adv, rtol=1e-4, atol=1e-3)
    np.testing.assert_allclose(ret.numpy(), ref_ret, rtol=1e-4, atol=1e-3)


batches = st.lists(arrays(np.float64, st.tuples(st.integers(0, 20), st.just(3)),
                          elements=st.floats(-100, 100)), min_size=1, max_size=5)


@settings(max_examples=examples(150), deadline=None)
@given(batches)
def test_running_mean_std_equals_numpy_over_all_batches(chunks: list[np.ndarray]) -> None:
    rms = RunningMeanStd((3,), epsilon=1e-4)
    for chunk in chunks:
        rms.update(torch.as_tensor(chunk))
    data = np.concatenate(chunks)
    # the prior: mean 0 and variance 1 with weight epsilon, then every row with weight 1
    n, eps = len(data), 1e-4
    if n == 0:
        np.testing.assert_allclose(rms.mean.numpy(), 0.0)
        np.testing.assert_allclose(rms.var.numpy(), 1.0)
        return
    mean = data.sum(0) / (n + eps)
    var = (eps * (1.0 + mean**2) + ((data - mean) ** 2).sum(0) + 0.0) / (n + eps)
    np.testing.assert_allclose(rms.mean.numpy(), mean, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(rms.var.numpy(), var, rtol=1e-6, atol=1e-5)
    assert rms.count == pytest.approx(n + eps)


@settings(max_examples=examples(100), deadline=None)
@given(st.lists(st.tuples(arrays(np.float32, (4, 2, 3), elements=floats),
                          arrays(np.bool_, (4, 2))), min_size=1, max_size=4))
def test_observation_statistics_leave_out_absent_rows(steps) -> None:
    norm = ObsNormalizer(3, 5, clip=5.0)
    seen = []
    for obs, alive in steps:
        norm.obs(torch.as_tensor(obs), torch.as_tensor(alive, dtype=torch.float32), update=True)
        seen.append(obs[alive])
    rows = np.concatenate(seen).astype(np.float64)
    reference = RunningMeanStd((3,))
    if len(rows):
        reference.update(torch.as_tensor(rows))
    np.testing.assert_allclose(norm.obs_rms.mean.numpy(), reference.mean.numpy(), atol=1e-6)
    np.testing.assert_allclose(norm.obs_rms.var.numpy(), reference.var.numpy(), atol=1e-5)
    x = torch.as_tensor(steps[0][0])
    out = norm.obs(x)
    std = reference.var.clamp(min=1e-8).sqrt().float()
    expected = ((x - reference.mean.float()) / std).clamp(-5, 5)
    torch.testing.assert_close(out, expected, rtol=1e-4, atol=1e-4)


@settings(max_examples=examples(100), deadline=None)
@given(st.integers(1, 30), st.floats(0.5, 0.999), st.integers(0, 2**31 - 1))
def test_reward_scaler_divides_by_the_std_of_discounted_returns(steps: int, gamma: float,
                                                                 seed: int) -> None:
    rng = np.random.default_rng(seed)
    scaler = RewardScaler((2,), gamma, clip=1e6)
    running = np.zeros(2)
    seen: list[float] = []
    for _ in range(steps):
        reward = rng.normal(size=2)
        alive = rng.random(2) < 0.8
        end = rng.random(2) < 0.2
        running = running * gamma + reward
        seen += list(running[alive])
        out = scaler(torch.as_tensor(reward, dtype=torch.float32), torch.as_tensor(alive),
                     torch.as_tensor(end)).numpy()
        reference = RunningMeanStd()
        if seen:
            reference.update(torch.as_tensor(np.array(seen)))
        std = max(float(reference.var), 1e-8) ** 0.5
        np.testing.assert_allclose(out, reward / std, rtol=1e-4, atol=1e-6)
        running[end] = 0.0


@settings(max_examples=examples(100), deadline=None)
@given(arrays(np.float32, st.integers(2, 40), elements=floats),
       st.integers(0, 2**31 - 1))
def test_masked_advantage_normalization_ignores_padding(x: np.ndarray, seed: int) -> None:
    rng = np.random.default_rng(seed)
    mask = rng.random(len(x)) < 0.7
    # near-constant advantages normalize to float32 round-off, whatever the padding
    assume(mask.sum() >= 2 and x[mask].std() > 1e-2)
    padded = x.copy()
    padded[~mask] = rng.normal(size=(~mask).sum()) * 1e3  # what absent rows may hold
    out = normalize(torch.as_tensor(padded), torch.as_tensor(mask, dtype=torch.float32))
    kept = x[mask].astype(np.float64)
    expected = (kept - kept.mean()) / (kept.std(ddof=1) + 1e-8)
    np.testing.assert_allclose(out.numpy()[mask], expected, rtol=1e-3, atol=1e-3)
