"""Image observations: the CNN encoder's layouts and scaling, when it is chosen, and a run on
an image env from end to end."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from ppo_cli.config import ModelConfig
from ppo_cli.errors import ConfigError
from ppo_cli.networks import ActorCritic, ImageEncoder, image_layout
from tests.conftest import run_cli, run_tool

PIXELS = "tests.envs_for_tests:PixelChainEnv"


def box(*shape: int, dtype: type = np.uint8) -> gym.spaces.Box:
    return gym.spaces.Box(0, 255 if dtype == np.uint8 else 1, shape, dtype)


def test_layouts_channels_last_or_first_and_the_scale_of_uint8() -> None:
    assert image_layout(box(7, 7, 3)) == ((3, 7, 7), True, 1 / 255)
    assert image_layout(box(84, 84, 4)) == ((4, 84, 84), True, 1 / 255)
    assert image_layout(box(4, 84, 84, dtype=np.float32)) == ((4, 84, 84), False, 1.0)
    assert image_layout(box(1, 10, 10, dtype=np.float32)) == ((1, 10, 10), False, 1.0)
    assert image_layout(box(10, 10, dtype=np.float32)) is None
    assert image_layout(gym.spaces.Discrete(3)) is None


@pytest.mark.parametrize("size", [7, 84])
def test_the_same_image_gives_the_same_features_in_either_layout(size: int) -> None:
    torch.manual_seed(0)
    last = ImageEncoder((3, size, size), True, 1 / 255)
    first = ImageEncoder((3, size, size), False, 1 / 255)
    first.load_state_dict(last.state_dict())
    img = torch.randint(0, 256, (5, size, size, 3)).float()  # [N, H, W, C]
    a = last(img.reshape(5, -1))
    b = first(img.permute(0, 3, 1, 2).reshape(5, -1))
    torch.testing.assert_close(a, b)
    # uint8 pixels are scaled once: the same as a float encoder on pixels / 255
    floats = ImageEncoder((3, size, size), True, 1.0)
    floats.load_state_dict(last.state_dict())
    torch.testing.assert_close(floats(img.reshape(5, -1) / 255), a)
    # the Nature CNN for frames, the padded 3x3 stack for grids
    assert a.shape == (5, 3136 if size == 84 else 32 * 7 * 7)


def test_the_encoder_is_chosen_for_images_and_refused_where_it_cannot_serve() -> None:
    space = gym.spaces.Discrete(2)
    auto = ActorCritic(147, 147, 1, space, ModelConfig(), obs_space=box(7, 7, 3))
    assert auto.image is not None
    assert ActorCritic(147, 147, 1, space, ModelConfig(encoder="mlp"),
                       obs_space=box(7, 7, 3)).image is None
    assert ActorCritic(4, 4, 1, space, ModelConfig(), obs_space=box(4, dtype=np.float32)
                       ).image is None
    with pytest.raises(ConfigError, match="model.encoder=cnn: the observation .* is not an "
                                          "image"):
        ActorCritic(4, 4, 1, space, ModelConfig(encoder="cnn"),
                    obs_space=box(4, dtype=np.float32))
    with pytest.raises(ConfigError, match="too small for a convolution"):
        ActorCritic(4, 4, 1, space, ModelConfig(encoder="cnn"), obs_space=box(2, 2, 1))
    with pytest.raises(ConfigError, match="algo.critic=global with image observations"):
        ActorCritic(147, 294, 2, space, ModelConfig(), critic="global", obs_space=box(7, 7, 3))
    # agent ids go past the CNN into the MLP
    ids = ActorCritic(147, 147, 2, space, ModelConfig(), agent_id=True, obs_space=box(7, 7, 3))
    obs = torch.rand(4, 2, 147) * 255
    assert ids.dist(ids.actor_input(obs)).probs.shape == (4, 2, 2)


@pytest.mark.slow
def test_a_cnn_run_on_an_image_env_trains_evaluates_and_beats_random(tmp_path: Path) -> None:
    """PixelChainEnv (7 cells; the goal at one end, drawn at reset, seen only in the image):
    walking to the goal pays 1 - 3 x 0.05 = 0.85. Measured over the 100 evaluation episodes:
    the random policy 0.16, a CNN that sees a blank image (its input zeroed) 0.46, the CNN
    policy after 4k env steps 0.85. The bar: above 0.7."""
    run = tmp_path / "run"
    r = run_cli(["env=gym", f"env.id={PIXELS}", "env.max_episode_steps=20", "env.num_envs=8",
                 "algo.num_steps=32", "algo.lr=1e-3", "total_timesteps=4096",
                 "eval.every=0", "eval.final_episodes=100", f"hydra.run.dir={run}"],
                cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    summary = json.loads((run / "summary.json").read_text())
    assert summary["random_policy"]["return_mean"] < 0.2
    assert summary["final_eval"]["return_mean"] > 0.7
    r = run_tool("ppo-eval", [str(run), "episodes=100", "seed=0"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    (path,) = (run / "evals").glob("last_greedy_*.json")
    got = json.loads(path.read_text())["result"]["episode_return_sum"]["mean"]
    assert got == pytest.approx(summary["final_eval"]["return_mean"])
