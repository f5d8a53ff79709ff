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
from ppo_cli.networks import ActorCritic, ImageEncoder, ObsEncoder, image_layout, obs_segments
from tests.conftest import run_cli, run_tool

PIXELS = "tests.envs_for_tests:PixelChainEnv"


def box(*shape: int, dtype: type = np.uint8) -> gym.spaces.Box:
    return gym.spaces.Box(0, 255 if dtype == np.uint8 else 1, shape, dtype)


def test_layouts_channels_last_or_first_and_the_scale_of_uint8() -> None:
    assert image_layout(box(7, 7, 3)) == ((3, 7, 7), True, 1 / 255)
    assert image_layout(box(84, 84, 4)) == ((4, 84, 84), True, 1 / 255)
    assert image_layout(box(4, 84, 84, dtype=np.float32)) == ((4, 84, 84), False, 1.0)
    assert image_layout(box(1, 10, 10, dtype=np.float32)) == ((1, 10, 10), False, 1.0)
    # more than 4 channels first (8 stacked grey frames), and more than 4 last
    assert image_layout(box(8, 84, 84)) == ((8, 84, 84), False, 1 / 255)
    assert image_layout(box(84, 84, 8)) == ((8, 84, 84), True, 1 / 255)
    assert image_layout(box(6, 7, 2)) == ((2, 6, 7), True, 1 / 255)  # connect four's board
    # board planes that are not pixels keep the rule before: go's 5 x 5 x 17, chess 8 x 8 x 111
    assert image_layout(box(5, 5, 17, dtype=np.float32)) == ((17, 5, 5), True, 1.0)
    assert image_layout(box(8, 8, 111, dtype=np.float32)) == ((111, 8, 8), True, 1.0)
    for n in (3, 4):  # go's smallest boards: their sides are no more than 4
        assert image_layout(box(n, n, 17, dtype=np.float32)) == ((17, n, n), True, 1.0)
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
    with pytest.raises(ConfigError, match="model.encoder=cnn: the observation .* has no "
                                          "image"):
        ActorCritic(4, 4, 1, space, ModelConfig(encoder="cnn"),
                    obs_space=box(4, dtype=np.float32))
    with pytest.raises(ConfigError, match="too small for a convolution"):
        ActorCritic(4, 4, 1, space, ModelConfig(encoder="cnn"), obs_space=box(2, 2, 1))
    # agent ids go past the CNN into the MLP
    ids = ActorCritic(147, 147, 2, space, ModelConfig(), agent_id=True, obs_space=box(7, 7, 3))
    obs = torch.rand(4, 2, 147) * 255
    assert ids.dist(ids.actor_input(obs)).probs.shape == (4, 2, 2)


def test_images_far_larger_than_atari_frames_get_one_warning(caplog) -> None:
    """A full Butterfly screen (cooperative_pong's 280x480 colour frames) makes each step of
    the CNN 23 times an Atari frame's: one warning line, with the resize that fixes it; an
    Atari-sized frame and pistonball's resized ones get none."""
    from ppo_cli.networks import ATARI_FRAME_MACS, trace_convs, warn_large_image

    warn_large_image.cache_clear()
    atari = ImageEncoder((4, 84, 84), False, 1.0)
    assert trace_convs(atari.convs, (4, 84, 84)) == (atari.out_dim, ATARI_FRAME_MACS)
    with caplog.at_level("WARNING", logger="ppo_cli.networks"):
        ImageEncoder((3, 40, 40), True, 1.0)
        assert not caplog.records
        ImageEncoder((3, 280, 480), True, 1 / 255)
        ImageEncoder((3, 280, 480), True, 1 / 255)  # the critic's: not said again
    assert len(caplog.records) == 1
    line = caplog.records[0].getMessage()
    assert "280x480 images (3 channels) costs 23 times an 84x84 Atari frame" in line
    assert "resize_v1" in line


def test_a_centralised_critic_encodes_each_agents_image_with_one_cnn_and_concatenates() -> None:
    """MAPPO over image observations: the state of every agent's image, concatenated, goes
    through one CNN per image layout (shared by the agents' views, one call for all of them),
    and the features in agent order into the critic's MLP; an image state (env.state()) gets
    its own CNN; a vector state an MLP."""
    torch.manual_seed(0)
    space = gym.spaces.Discrete(2)
    view = box(7, 7, 3)
    concat = gym.spaces.Tuple([view, view])
    net = ActorCritic(147, 294, 2, space, ModelConfig(), critic="global", obs_space=view,
                      state_space=concat)
    encoder = net.critic[0].encoder
    assert len(encoder.parts) == 1 and isinstance(encoder.parts[0], ImageEncoder)
    state = torch.randint(0, 256, (5, 294)).float()
    cnn, mlp = encoder.parts[0], net.critic[0].mlp
    want = net.critic[1](mlp(torch.cat([cnn(state[:, :147]), cnn(state[:, 147:])], -1)))
    torch.testing.assert_close(net.value(state), want.squeeze(-1))
    swapped = torch.cat([state[:, 147:], state[:, :147]], -1)  # order matters: not pooled
    assert not torch.allclose(net.value(swapped), net.value(state))
    # the actor's CNN is its own
    assert net.actor_body.encoder.parts[0] is not cnn
    # an env state that is an image: its own CNN (the Nature CNN at 40x40)
    screen = ActorCritic(147, 40 * 40 * 3, 2, space, ModelConfig(), critic="global",
                         obs_space=view, state_space=box(40, 40, 3))
    assert screen.critic[0].encoder.out_dim == 64
    # a vector state: the MLP, also under model.encoder=cnn
    vector = ActorCritic(147, 10, 2, space, ModelConfig(encoder="cnn"), critic="global",
                         obs_space=view, state_space=box(10, dtype=np.float32))
    assert isinstance(vector.critic[0], torch.nn.Sequential)
    assert vector.value(torch.rand(3, 10)).shape == (3,)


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


def test_a_dict_of_an_image_and_vectors_gets_a_cnn_on_the_image_only() -> None:
    """MiniGrid's shape of observation: the image, a direction and a vector. The flattened
    observation's parts keep gym.spaces.flatten's order; the CNN reads the image part, the
    others pass as they are."""
    space = gym.spaces.Dict({"image": box(7, 7, 3), "direction": gym.spaces.Discrete(4),
                             "pos": gym.spaces.Box(-1, 1, (2,), np.float32)})
    segments = obs_segments(space)
    assert segments == [(4, None), (147, ((3, 7, 7), True, 1 / 255)), (2, None)]
    torch.manual_seed(0)
    encoder = ObsEncoder(segments)
    sample = space.sample()
    flat = torch.as_tensor(gym.spaces.flatten(space, sample), dtype=torch.float32)[None]
    image = encoder.parts[1](torch.as_tensor(sample["image"], dtype=torch.float32).reshape(1, -1))
    want = torch.cat([torch.nn.functional.one_hot(torch.tensor([int(sample["direction"])]), 4),
                      image, torch.as_tensor(sample["pos"])[None]], dim=-1)
    torch.testing.assert_close(encoder(flat), want.float())
    net = ActorCritic(153, 153, 1, gym.spaces.Discrete(3), ModelConfig(), obs_space=space)
    assert net.image == segments
    # PettingZoo's {observation, action_mask}: the observation part is encoded
    masked = gym.spaces.Dict({"observation": box(7, 7, 3),
                              "action_mask": gym.spaces.MultiBinary(3)})
    assert ActorCritic(147, 147, 1, gym.spaces.Discrete(3), ModelConfig(),
                       obs_space=masked).image == [(147, ((3, 7, 7), True, 1 / 255))]


@pytest.mark.slow
def test_a_dict_image_env_trains_a_few_steps(tmp_path: Path) -> None:
    run = tmp_path / "run"
    r = run_cli(["env=gym", "env.id=tests.envs_for_tests:DictPixelChainEnv",
                 "env.max_episode_steps=20", "env.num_envs=2", "algo.num_steps=16",
                 "total_timesteps=64", "eval.every=0", "eval.final_episodes=2",
                 f"hydra.run.dir={run}"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    model = torch.load(run / "checkpoints" / "last.pt", weights_only=False)["groups"]["agent"][
        "model"]
    assert any(k.startswith("actor_body.encoder.parts.0.convs") for k in model)  # "image"


@pytest.mark.slow
def test_a_short_minigrid_run_beats_random(tmp_path: Path) -> None:
    """env=minigrid_doorkey's wrapper and the small CNN (the preset's MLP and normalization
    off) on MiniGrid-Empty-5x5-v0 (reach the goal), 4k env steps. Measured over the 50
    evaluation episodes: the random policy 0.20, a policy that does nothing 0.0 (it never
    reaches the goal), the trained policy sampled 0.47 (greedy 0.00: the argmax policy turns
    in place, as the CNN did on DoorKey's seeds 1 and 2). The bar: sampled above 0.35."""
    pytest.importorskip("minigrid")
    run = tmp_path / "run"
    r = run_cli(["env=minigrid_doorkey", "env.id=minigrid:MiniGrid-Empty-5x5-v0",
                 "model.encoder=cnn", "algo.norm_obs=false", "algo.norm_reward=false",
                 "total_timesteps=4096", "algo.lr=1e-3", "algo.num_steps=32",
                 "algo.num_minibatches=4", "algo.update_epochs=4", "eval.every=0",
                 "eval.final_episodes=50", f"hydra.run.dir={run}"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    summary = json.loads((run / "summary.json").read_text())
    assert summary["random_policy"]["return_mean"] < 0.25
    assert summary["final_eval_sampled"]["return_mean"] > 0.35


@pytest.mark.parametrize(("side", "kernel", "out_dim"), [(36, 8, 64), (35, 3, 32 * 35 * 35)])
def test_the_nature_cnn_from_36_pixels_a_side_both_with_cleanrls_initialisation(
        side: int, kernel: int, out_dim: int) -> None:
    """Frames of 36 pixels a side or more get the Nature CNN (8x8/4, 4x4/2, 3x3/1: one 64-channel
    cell at 36), smaller ones the padded 3x3 pair; every convolution orthogonal with gain
    sqrt(2) and zero biases (CleanRL's ppo_atari)."""
    encoder = ImageEncoder((3, side, side), False, 1.0)
    convs = [m for m in encoder.convs if isinstance(m, torch.nn.Conv2d)]
    assert convs[0].kernel_size == (kernel, kernel) and encoder.out_dim == out_dim
    for conv in convs:
        assert conv.bias is not None and torch.count_nonzero(conv.bias) == 0
        w = conv.weight.flatten(1)  # [out, in * k * k]: orthogonal rows or columns
        gram = w @ w.T if w.shape[0] <= w.shape[1] else w.T @ w
        torch.testing.assert_close(gram, 2.0 * torch.eye(len(gram)), atol=1e-4, rtol=0)


def test_an_image_too_small_for_a_convolution_points_to_the_mlp() -> None:
    with pytest.raises(ConfigError, match=r"the image 2x5 \(channels 3\) is too small .*; use "
                                          r"model.encoder=mlp$"):
        ImageEncoder((3, 2, 5), False, 1.0)


def test_a_shared_encoder_over_images_and_vectors_passes_the_vectors_as_they_are() -> None:
    """A centralised critic's state of every agent's Dict observation (image, vector): one CNN
    for both agents' images, their vectors passed through, in the state's order."""
    torch.manual_seed(0)
    view = image_layout(box(7, 7, 3))
    encoder = ObsEncoder([(147, view), (4, None), (147, view), (4, None)], shared=True)
    assert len(encoder.parts) == 1
    cnn = encoder.parts[0]
    assert encoder.out_dim == 2 * cnn.out_dim + 8
    x = torch.rand(5, 302)
    want = torch.cat([cnn(x[:, :147]), x[:, 147:151], cnn(x[:, 151:298]), x[:, 298:]], -1)
    torch.testing.assert_close(encoder(x), want)
