"""Running statistics against numpy over the whole stream."""

import numpy as np
import torch

from ppo_cli.normalization import RunningMeanStd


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


def test_scalar_stats_and_state_dict_round_trip():
    rms = RunningMeanStd()
    rms.update(torch.tensor([1.0, 2.0, 3.0]))
    other = RunningMeanStd()
    other.load_state_dict(rms.state_dict())
    x = torch.tensor([5.0])
    assert torch.equal(other.normalize(x), rms.normalize(x))
