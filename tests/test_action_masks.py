"""Action masks: masked logits never sample an illegal action, in training or evaluation."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from ppo_cli.config import EnvConfig
from ppo_cli.envs import make_env, make_vector_env
from ppo_cli.networks import CategoricalHead
from ppo_cli.train import train

MASKED = EnvConfig(name="masked", family="pettingzoo", id="tests.envs_for_tests:masked_choice")


def test_masked_head_never_samples_masked_actions() -> None:
    torch.manual_seed(0)
    head = CategoricalHead(3, 5)
    with torch.no_grad():
        head.logits.bias.copy_(torch.tensor([5.0, 0.0, 0.0, 5.0, 0.0]))  # favour masked ones
    x = torch.randn(10_000, 3)
    legal = torch.tensor([False, True, True, False, True]).expand(10_000, 5)
    dist = head(x, legal)
    draws = dist.sample()
    assert not (draws == 0).any() and not (draws == 3).any()
    assert set(draws.unique().tolist()) == {1, 2, 4}
    assert torch.isfinite(dist.entropy()).all()
    assert (head.mode(dist) != 0).all() and (head.mode(dist) != 3).all()


@pytest.mark.slow
def test_adapters_expose_masks() -> None:
    env = make_env(MASKED)
    assert env.has_action_mask and env.obs_dim == 4
    obs, _, _ = env.reset(seed=1)
    assert env.action_mask is not None and env.action_mask.shape == (2, 4)
    assert (env.action_mask.sum(1) == 2).all()
    assert (obs == env.action_mask).all()  # this env shows its mask as the observation
    gym_env = make_env(EnvConfig(name="gym", id="tests.envs_for_tests:InfoMaskEnv"))
    gym_env.reset(seed=0)
    assert gym_env.has_action_mask and gym_env.action_mask.tolist() == [[False, True]]
    venv = make_vector_env(EnvConfig(**{**MASKED.__dict__, "vectorization": "subprocess",
                                        "num_workers": 2}), num_envs=3)
    try:
        venv.reset([0, 1, 2])
        assert venv.action_mask is not None and venv.action_mask.shape == (3, 2, 4)
    finally:
        venv.close()


@pytest.mark.slow
def test_training_and_evaluation_only_take_legal_actions(tmp_path: Path, tiny) -> None:
    # the env raises on an illegal action, so finishing is the check
    summary = train(tiny(env=MASKED), tmp_path / "masked")
    assert summary["random_policy"]["episode_length_mean"] == 6
    env = EnvConfig(name="gym", id="tests.envs_for_tests:InfoMaskEnv", max_episode_steps=20)
    train(tiny(env=env), tmp_path / "info")


@pytest.mark.slow
def test_masked_and_unmasked_groups_with_different_action_counts(tmp_path: Path, tiny) -> None:
    """A masked Discrete(4) group beside an unmasked Discrete(6) agent: the mask array is as
    wide as the larger space, the unmasked agent's row is all legal."""
    env_cfg = EnvConfig(name="masked", family="pettingzoo",
                        id="tests.envs_for_tests:masked_choice", kwargs={"free_agent": True})
    env = make_env(env_cfg)
    env.reset(seed=0)
    assert env.action_mask is not None and env.action_mask.shape == (3, 6)
    assert not env.action_mask[:2, 4:].any() and env.action_mask[2].all()
    summary = train(tiny(env=env_cfg), tmp_path)
    assert set(summary["groups"]) == {"player", "free"}
    assert summary["random_policy"]["episode_length_mean"] == 6


@pytest.mark.slow
def test_a_recurrent_policy_and_a_resumed_run_take_only_legal_actions(tmp_path: Path, tiny
                                                                      ) -> None:
    """The env raises on action 0 (illegal at every step): a recurrent policy masks its
    rollout's actions too, and a run resumed mid-episode acts first on the mask that came
    with the envs' snapshot."""
    from ppo_cli import checkpoint

    env = EnvConfig(name="gym", id="tests.envs_for_tests:InfoMaskEnv", max_episode_steps=20)
    train(tiny(env=env, total_timesteps=256, **{"model.recurrent": "gru"}), tmp_path / "gru")
    train(tiny(env=env, total_timesteps=256), tmp_path / "mlp")
    data = checkpoint.load(tmp_path / "mlp" / "checkpoints" / "last.pt")
    assert data["envs"] is not None  # 64 steps per copy: the 20-step episodes are in flight
    summary = train(tiny(env=env, total_timesteps=512), tmp_path / "mlp", data)
    assert summary["total_timesteps"] == 512
