"""PettingZoo envs inside SuperSuit's wrappers (``env.wrappers``), the AEC-to-parallel
conversion the adapter steps them through, and pistonball's images under MAPPO."""

from __future__ import annotations

import json
import pickle
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import supersuit
import torch
from pettingzoo.butterfly import pistonball_v6
from pettingzoo.sisl import multiwalker_v10

from ppo_cli.config import EnvConfig
from ppo_cli.envs import make_env
from ppo_cli.envs.pettingzoo_env import make_parallel
from ppo_cli.errors import ConfigError
from tests.conftest import run_cli

PISTONBALL = "pettingzoo.butterfly.pistonball_v6"
SMALL = {"n_pistons": 4, "continuous": False, "render_mode": "rgb_array", "max_cycles": 15}
FRAMES = [{"_target_": "supersuit.color_reduction_v0", "mode": "B"},
          {"_target_": "supersuit.resize_v1", "x_size": 16, "y_size": 16},
          {"_target_": "supersuit.frame_stack_v1", "stack_size": 2}]


def same_episodes(ours: Any, theirs: Any, steps: int, seed: int) -> int:
    """Step both with the same seeded random actions; every observation, reward and flag
    equal. Returns the episodes seen."""
    o1, _ = ours.reset(seed=seed)
    o2, _ = theirs.reset(seed=seed)
    rng, episodes = np.random.default_rng(seed), 1
    for t in range(steps):
        assert ours.agents == theirs.agents, t
        assert o1.keys() == o2.keys() and all(np.array_equal(o1[a], o2[a]) for a in o1), t
        if not ours.agents:
            o1, _ = ours.reset(seed=seed + t)
            o2, _ = theirs.reset(seed=seed + t)
            episodes += 1
            continue
        actions = {}
        for a in ours.agents:
            space = ours.action_space(a)
            actions[a] = (rng.uniform(space.low, space.high).astype(space.dtype)
                          if hasattr(space, "low") else int(rng.integers(space.n)))
        o1, r1, te1, tr1, _ = ours.step(actions)
        o2, r2, te2, tr2, _ = theirs.step(actions)
        assert dict(r1) == dict(r2) and te1 == te2 and tr1 == tr2, t
    return episodes


@pytest.mark.parametrize("env_id,make,kwargs", [
    (PISTONBALL, pistonball_v6.parallel_env, SMALL),
    ("pettingzoo.sisl.multiwalker_v10", multiwalker_v10.parallel_env, {"max_cycles": 60}),
])
def test_the_aec_conversion_equals_pettingzoos_step_for_step(env_id: str, make: Any,
                                                              kwargs: dict) -> None:
    """The adapter's AEC-to-parallel conversion (without PettingZoo's discarded ``last()``
    observation per agent and move) gives PettingZoo's episodes, across episode ends, and
    pickles into a process that has not built it yet (checkpoint.envs)."""
    ours = make_parallel(env_id, kwargs)
    assert type(ours).__name__ == "AecAsParallel"
    assert same_episodes(ours, make(**kwargs), 70, seed=3) >= 2
    copy = pickle.loads(pickle.dumps(ours))
    assert type(copy) is type(ours)


def test_supersuit_wrappers_apply_in_order_as_supersuit_does() -> None:
    """env.wrappers on a PettingZoo env: SuperSuit's wrappers with their kwargs, in order,
    equal to SuperSuit over PettingZoo's own parallel_env; the adapter sees their spaces."""
    ours = make_parallel(PISTONBALL, SMALL, FRAMES)
    theirs = supersuit.frame_stack_v1(supersuit.resize_v1(supersuit.color_reduction_v0(
        pistonball_v6.parallel_env(**SMALL), mode="B"), x_size=16, y_size=16), stack_size=2)
    same_episodes(ours, theirs, 40, seed=1)
    env = make_env(EnvConfig(family="pettingzoo", id=PISTONBALL, kwargs=SMALL, wrappers=FRAMES,
                             state="concat"))
    assert env.observation_spaces["piston_0"].shape == (16, 16, 2)
    obs, state, alive = env.reset(seed=0)
    assert obs.shape == (4, 16 * 16 * 2) and state.shape == (4 * 16 * 16 * 2,) and alive.all()
    assert obs.max() > 0  # pistonball draws its frames (render_mode is set)


def test_an_image_state_gives_the_critic_a_cnn_of_its_own() -> None:
    """env.state=env on pistonball: the state is the env's screen, an image space that the
    critic's encoder reads (the Nature CNN for the screen); concat: every piston's frames, one
    shared CNN for them."""
    import gymnasium as gym

    from ppo_cli.config import ModelConfig
    from ppo_cli.envs.spaces import state_space
    from ppo_cli.networks import ActorCritic

    screen = make_env(EnvConfig(family="pettingzoo", id=PISTONBALL, kwargs=SMALL,
                                wrappers=FRAMES, state="env"))
    space = state_space(screen)
    assert isinstance(space, gym.spaces.Box) and space.dtype == np.uint8
    assert space.shape == np.asarray(screen.env.state()).shape and len(space.shape) == 3
    concat = make_env(EnvConfig(family="pettingzoo", id=PISTONBALL, kwargs=SMALL,
                                wrappers=FRAMES, state="concat"))
    assert state_space(concat) == gym.spaces.Tuple([concat.observation_spaces[a]
                                                    for a in concat.agents])
    for env in (screen, concat):
        net = ActorCritic(env.obs_dim, env.state_dim, 4, gym.spaces.Discrete(3), ModelConfig(),
                          critic="global", obs_space=env.observation_spaces["piston_0"],
                          state_space=state_space(env))
        assert len(net.critic[0].encoder.parts) == 1
        _, state, _ = env.reset(seed=0)
        assert net.value(torch.as_tensor(state)[None]).shape == (1,)


@pytest.mark.parametrize("spec,message", [
    ("math.pi", "env.wrappers[0]='math.pi': 3.14159"),
    ("supersuit.no_such_v0", "module 'supersuit' has no attribute 'no_such_v0'"),
    ("supersuit.resize_v0", "module 'supersuit' has no attribute 'resize_v0' (resize_v0 is "
                            "now deprecated, use resize_v1 instead)"),
    ({"_target_": "supersuit.resize_v1", "size": 3},
     "env.wrappers[0]='supersuit.resize_v1' with {'size': 3}: the wrapper failed to build"),
    ("builtins.str", "env.wrappers[0]='builtins.str': returned str, not a PettingZoo env"),
])
def test_a_bad_pettingzoo_wrapper_is_one_line_naming_it(spec: object, message: str) -> None:
    with pytest.raises(ConfigError) as e:
        make_env(EnvConfig(family="pettingzoo", id=PISTONBALL, kwargs=SMALL, wrappers=[spec]))
    assert message in str(e.value) and "\n" not in str(e.value)


@pytest.mark.slow
def test_mappo_on_pistonball_frames_with_a_centralised_image_critic(tmp_path: Path) -> None:
    """env=pistonball (four pistons, short episodes) under algo=mappo: SuperSuit's frames,
    the CNN in the actor and in the centralised critic over every piston's frames, through
    training, checkpoints and the final evaluation."""
    run = tmp_path / "run"
    r = run_cli(["algo=mappo", "env=pistonball", "env.kwargs.n_pistons=4",
                 "env.kwargs.max_cycles=15", "env.vectorization=sync", "env.num_envs=2",
                 "algo.num_steps=15", "total_timesteps=60", "eval.final_episodes=2",
                 "eval.every=0", "eval.num_envs=2", f"hydra.run.dir={run}"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    summary = json.loads((run / "summary.json").read_text())
    assert summary["total_timesteps"] == 60 and np.isfinite(summary["final_eval"]["return_mean"])
    data = torch.load(run / "checkpoints" / "last.pt", map_location="cpu", weights_only=False)
    keys = " ".join(k for group in data["groups"].values() for k in group["model"])
    # one CNN in the actor, one shared by the critic over every piston's frames
    assert "actor_body.encoder.parts.0.convs" in keys and "critic.0.encoder.parts.0.convs" in keys
    assert "critic.0.encoder.parts.1" not in keys
