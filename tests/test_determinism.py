"""The same seed on CPU gives identical losses and returns."""

from __future__ import annotations

from pathlib import Path

import pytest

from ppo_cli.runs import read_scalars
from ppo_cli.train import train


@pytest.mark.parametrize("vectorization", ["sync", "native"])
@pytest.mark.slow
def test_same_seed_same_results(tmp_path: Path, tiny, vectorization: str) -> None:
    runs = []
    for name in ("a", "b"):
        cfg = tiny(**{"env.vectorization": vectorization, "seed": 5})
        summary = train(cfg, tmp_path / name)
        runs.append((summary, read_scalars(tmp_path / name)))
    (s1, sc1), (s2, sc2) = runs
    assert s1["final_eval"] == s2["final_eval"]
    assert s1["evals"] == s2["evals"]
    for tag in ("losses/policy_loss", "losses/value_loss", "losses/approx_kl",
                "charts/episode_return_sum"):
        assert sc1[tag] == sc2[tag], tag


@pytest.mark.slow
def test_different_seed_differs(tmp_path: Path, tiny) -> None:
    train(tiny(seed=1), tmp_path / "a")
    train(tiny(seed=2), tmp_path / "b")
    a, b = read_scalars(tmp_path / "a"), read_scalars(tmp_path / "b")
    assert a["losses/policy_loss"] != b["losses/policy_loss"]
