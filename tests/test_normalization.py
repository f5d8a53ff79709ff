"""Running statistics, observation normalization and reward scaling against numpy."""

import numpy as np
import pytest
import torch

from ppo_cli.normalization import ObsNormalizer, RewardScaler, RunningMeanStd

EPS = 1e-4  # RunningMeanStd's prior: mean 0, var 1, weight EPS


def pooled(x: np.ndarray, eps: float = EPS) -> tuple[np.ndarray, np.ndarray]:
    """Mean and variance of the rows of ``x`` pooled with the prior (mean 0, var 1, count
    ``eps``): what a stream of Chan updates from that prior must give."""
    n = x.shape[0]
    total = n + eps
    mean = x.sum(0) / total
    m2 = eps * 1.0 + eps * mean**2 + ((x - mean) ** 2).sum(0)
    return mean, m2 / total


def test_running_stats_match_whole_stream():
    rng = np.random.default_rng(0)
    data = rng.normal(3.0, 2.0, size=(1000, 4))
    rms = RunningMeanStd((4,), epsilon=0.0)
    for chunk in np.array_split(data, 7):
        rms.update(torch.as_tensor(chunk))
    assert np.allclose(rms.mean.numpy(), data.mean(0))
    assert np.allclose(rms.var.numpy(), data.var(0))
    x = torch.as_tensor(data[:5], dtype=torch.float32)
    assert torch.allclose(rms.denormalize(rms.normalize(x)), x, atol=1e-5)


def test_running_stats_with_prior_match_pooled_numpy():
    rng = np.random.default_rng(1)
    data = rng.normal(-2.0, 0.5, size=(37, 3))
    rms = RunningMeanStd((3,))
    for chunk in np.array_split(data, 5):
        rms.update(torch.as_tensor(chunk))
    mean, var = pooled(data)
    assert np.allclose(rms.mean.numpy(), mean, rtol=1e-12)
    assert np.allclose(rms.var.numpy(), var, rtol=1e-12)
    assert rms.count == pytest.approx(37 + EPS)
    x = torch.as_tensor(data[:4], dtype=torch.float32)
    expected = (data[:4] - mean) / np.sqrt(var)
    assert np.allclose(rms.normalize(x).numpy(), expected, atol=1e-5)


def test_float32_batches_accumulate_in_float64():
    """The trainer's batches are float32; the statistics are kept, and each batch's moments
    computed, in float64 (observations far from 0 would otherwise lose their variance)."""
    rng = np.random.default_rng(2)
    data = (1e4 + rng.normal(0.0, 0.01, size=(4000, 2))).astype(np.float32)
    rms = RunningMeanStd((2,), epsilon=0.0)
    assert rms.mean.dtype == rms.var.dtype == torch.float64
    for chunk in np.array_split(data, 4):
        rms.update(torch.as_tensor(chunk))
    exact = data.astype(np.float64)
    assert rms.mean.dtype == rms.var.dtype == torch.float64
    assert np.allclose(rms.mean.numpy(), exact.mean(0), rtol=1e-13, atol=0)
    assert np.allclose(rms.var.numpy(), exact.var(0), rtol=1e-9, atol=0)
    # a state saved in float32 (or as lists) goes on accumulating in float64
    other = RunningMeanStd((2,))
    other.load_state_dict({"mean": rms.mean.float(), "var": rms.var.tolist(), "count": 4000})
    assert other.mean.dtype == other.var.dtype == torch.float64


def test_scalar_stats_and_state_dict_round_trip():
    rms = RunningMeanStd()
    rms.update(torch.tensor([1.0, 2.0, 3.0]))
    other = RunningMeanStd()
    other.load_state_dict(rms.state_dict())
    x = torch.tensor([5.0])
    assert torch.equal(other.normalize(x), rms.normalize(x))


def test_obs_normalizer_uses_live_rows_only_and_clips():
    """ObsNormalizer: statistics of the live agents' rows only, (x - mean) / std, clipped;
    the state has its own statistics; no update outside training data."""
    rng = np.random.default_rng(2)
    T, E, A, D, S = 6, 3, 2, 4, 5
    obs = rng.normal(5.0, 3.0, size=(T, E, A, D)).astype(np.float32)
    alive = rng.random((T, E, A)) > 0.3
    obs[~alive] = 1e6  # an absent agent's row: must not enter the statistics
    state = rng.normal(-1.0, 0.2, size=(T, E, S)).astype(np.float32)
    norm = ObsNormalizer(D, S, clip=1.5)
    for t in range(T):
        out = norm.obs(torch.as_tensor(obs[t]), torch.as_tensor(alive[t]), update=True)
        st = norm.state(torch.as_tensor(state[t]), update=True)
    live = obs[alive].astype(np.float64)
    mean, var = pooled(live)
    assert np.allclose(norm.obs_rms.mean.numpy(), mean, rtol=1e-6)
    assert np.allclose(norm.obs_rms.var.numpy(), var, rtol=1e-5)
    s_mean, s_var = pooled(state.reshape(-1, S).astype(np.float64))
    assert np.allclose(norm.state_rms.mean.numpy(), s_mean, rtol=1e-6)
    assert np.allclose(norm.state_rms.var.numpy(), s_var, rtol=1e-5)
    # the last call's output: normalized with the statistics after its own update, clipped
    expected = np.clip((obs[-1] - mean) / np.sqrt(var), -1.5, 1.5)
    assert np.allclose(out.numpy(), expected, atol=1e-5)
    assert out.abs().max().item() == pytest.approx(1.5)  # the 1e6 rows hit the clip
    assert np.allclose(st.numpy(), np.clip((state[-1] - s_mean) / np.sqrt(s_var), -1.5, 1.5),
                       atol=1e-5)
    # evaluation: no update, same statistics
    before = norm.state_dict()
    norm.obs(torch.as_tensor(obs[0]))
    norm.state(torch.as_tensor(state[0]))
    assert torch.equal(norm.obs_rms.mean, before["obs"]["mean"])
    assert norm.obs_rms.count == before["obs"]["count"]
    # a checkpoint round trip gives the same outputs
    other = ObsNormalizer(D, S, clip=99.0)
    other.load_state_dict(norm.state_dict())
    x = torch.as_tensor(obs[2])
    assert torch.equal(other.obs(x), norm.obs(x)) and other.clip == 1.5


def reward_scaler_reference(rewards, alive, ends, gamma, clip):
    """SB3 VecNormalize-style scaling, in numpy: each agent's discounted return
    ``R = gamma * R + r``; the running variance of the live agents' R over the whole stream
    (pooled with the prior); ``r / std`` clipped; R reset to 0 where the trajectory ended."""
    ret = np.zeros(rewards.shape[1:])
    seen: list[float] = []
    out = []
    for r, a, end in zip(rewards, alive, ends, strict=True):
        ret = ret * gamma + r
        seen += ret[a].tolist()
        _, var = pooled(np.asarray(seen))
        out.append(np.clip(r / np.sqrt(max(var, 1e-8)), -clip, clip))
        ret[end] = 0.0
    return np.stack(out)


def test_reward_scaler_matches_numpy_reference():
    rng = np.random.default_rng(3)
    T, E, A = 40, 3, 2
    gamma, clip = 0.9, 2.0
    rewards = rng.normal(1.0, 2.0, size=(T, E, A)).astype(np.float32)
    alive = rng.random((T, E, A)) > 0.2
    rewards[~alive] = 0.0
    ends = rng.random((T, E, A)) > 0.85
    scaler = RewardScaler((E, A), gamma, clip)
    got = np.stack([
        scaler(torch.as_tensor(r), torch.as_tensor(a, dtype=torch.float32),
               torch.as_tensor(e)).numpy()
        for r, a, e in zip(rewards, alive, ends, strict=True)])
    expected = reward_scaler_reference(rewards.astype(np.float64), alive, ends, gamma, clip)
    assert np.allclose(got, expected, rtol=1e-5, atol=1e-6)
    assert (np.abs(got) == clip).any() and (np.abs(got) < clip).any()  # clipping engaged
    assert scaler.rms.count == pytest.approx(alive.sum() + EPS)


def test_reward_scaler_resets_returns_at_episode_end_and_keeps_them_only_for_saved_episodes():
    scaler = RewardScaler((1, 1), gamma=0.5, clip=10.0)
    one, live = torch.ones(1, 1), torch.ones(1, 1)
    scaler(one, live, torch.zeros(1, 1, dtype=torch.bool))
    scaler(one, live, torch.ones(1, 1, dtype=torch.bool))  # return 1.5, then the episode ends
    assert scaler.returns.item() == 0.0
    scaler(one, live, torch.zeros(1, 1, dtype=torch.bool))
    assert scaler.returns.item() == 1.0  # a new episode's return starts from its reward
    state = scaler.state_dict()
    assert set(state) == {"rms", "returns"}
    other = RewardScaler((1, 1), gamma=0.5, clip=10.0)
    other.returns += 7.0
    other.load_state_dict(state)  # new episodes: their returns start from zero
    assert other.returns.item() == 0.0 and other.rms.count == scaler.rms.count
    assert torch.equal(other.rms.var, scaler.rms.var)
    other.load_state_dict(state, episodes_continue=True)  # the saved envs' episodes go on
    assert other.returns.item() == 1.0
