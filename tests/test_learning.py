"""Short learning tests: the default presets learn within CI-sized budgets."""

from __future__ import annotations

from pathlib import Path

from ppo_cli.train import train
from tests.conftest import compose_cfg


def test_default_cartpole_v1_reaches_475(tmp_path: Path) -> None:
    cfg = compose_cfg(["env=cartpole", "algo=ppo", "progress=false"])
    cfg.eval.final_episodes = 20
    summary = train(cfg, tmp_path / "run")
    assert summary["final_eval"]["episodes"] == 20
    assert summary["final_eval"]["return_mean"] >= 475, summary["final_eval"]
    assert summary["random_policy"]["return_mean"] < 50


def test_mappo_simple_spread_improves_over_random(tmp_path: Path) -> None:
    cfg = compose_cfg(["env=simple_spread", "algo=mappo", "total_timesteps=30000",
                       "progress=false", "eval.every=0"])
    summary = train(cfg, tmp_path / "run")
    final, rand = summary["final_eval"], summary["random_policy"]
    assert final["episodes"] == rand["episodes"] == 100
    assert final["episode_length_mean"] == 25
    # random is about -84 on these 100 episodes; a policy that has learned to approach the
    # landmarks is clearly above it
    assert final["return_mean"] > rand["return_mean"] + 12, (final, rand)


def test_pendulum_improves_over_random(tmp_path: Path) -> None:
    cfg = compose_cfg(["env=pendulum", "algo=ppo", "total_timesteps=40960", "progress=false",
                       "eval.every=0", "eval.final_episodes=20"])
    summary = train(cfg, tmp_path / "run")
    final, rand = summary["final_eval"], summary["random_policy"]
    # random is about -1200; the default preset is near -250 after 40k steps
    assert final["return_mean"] > rand["return_mean"] + 500, (final, rand)
    assert final["return_mean"] > -700


def test_mappo_speaker_listener_groups_improve_over_random(tmp_path: Path) -> None:
    """Two agents with different spaces, one network each, a shared reward."""
    cfg = compose_cfg(["env=simple_speaker_listener", "algo=mappo", "total_timesteps=20000",
                       "progress=false", "eval.every=0", "eval.final_episodes=50"])
    summary = train(cfg, tmp_path / "run")
    groups = summary["groups"]
    assert list(groups) == ["speaker", "listener"]
    # random is about -42 per agent; 30k steps gave about -18
    for g in groups.values():
        assert g["return_sum"] > g["random_return_sum"] + 12, groups
