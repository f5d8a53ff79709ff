"""Parameter sharing: which agents share a network, and training with several groups."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from gymnasium import spaces

from ppo_cli import checkpoint
from ppo_cli.config import EnvConfig
from ppo_cli.envs import make_env, make_vector_env
from ppo_cli.errors import ConfigError
from ppo_cli.groups import make_groups, name_prefix
from ppo_cli.runs import read_scalars
from ppo_cli.train import train
from tests.conftest import run_cli

BOX8, BOX10 = spaces.Box(-1, 1, (8,)), spaces.Box(-1, 1, (10,))
MOVE = spaces.Discrete(5)
ADVERSARY = ["adversary_0", "agent_0", "agent_1"]
ADV_OBS = {"adversary_0": BOX8, "agent_0": BOX10, "agent_1": BOX10}
ADV_ACT = dict.fromkeys(ADVERSARY, MOVE)
MIXED = EnvConfig(name="mixed", family="pettingzoo", id="tests.envs_for_tests:mixed_teams",
                  num_envs=2)


def names(groups) -> dict[str, list[str]]:
    return {g.name: list(g.agents) for g in groups}


@pytest.mark.parametrize("agent,prefix", [
    ("adversary_0", "adversary"), ("agent_12", "agent"), ("walker-3", "walker"),
    ("speaker", "speaker"), ("0", "0"),
])
def test_name_prefix(agent: str, prefix: str) -> None:
    assert name_prefix(agent) == prefix


def test_default_groups_split_by_spaces_and_prefix() -> None:
    groups = make_groups(ADVERSARY, ADV_OBS, ADV_ACT, "group")
    assert names(groups) == {"adversary": ["adversary_0"], "agent": ["agent_0", "agent_1"]}
    assert [g.indices for g in groups] == [(0,), (1, 2)]
    # same spaces, different prefixes: a group per prefix
    assert names(make_groups(ADVERSARY, dict.fromkeys(ADVERSARY, BOX10), ADV_ACT, "group")) == {
        "adversary": ["adversary_0"], "agent": ["agent_0", "agent_1"]}
    # same prefix, different spaces: two groups with distinct names
    obs = {"a_0": BOX8, "a_1": BOX10}
    assert names(make_groups(["a_0", "a_1"], obs, dict.fromkeys(obs, MOVE), "group")) == {
        "a": ["a_0"], "a_2": ["a_1"]}
    # alike agents: one group, as with parameter_sharing=all
    same = dict.fromkeys(["agent_0", "agent_1"], BOX10)
    assert names(make_groups(list(same), same, dict.fromkeys(same, MOVE), "group")) == {
        "agent": ["agent_0", "agent_1"]}


def test_all_and_none() -> None:
    same = dict.fromkeys(["agent_0", "agent_1"], BOX10)
    act = dict.fromkeys(same, MOVE)
    assert names(make_groups(list(same), same, act, "all")) == {"all": ["agent_0", "agent_1"]}
    assert names(make_groups(list(same), same, act, "none")) == {
        "agent_0": ["agent_0"], "agent_1": ["agent_1"]}
    with pytest.raises(ConfigError, match="parameter_sharing=all.*different observation spaces"
                                          ".*parameter_sharing=group"):
        make_groups(ADVERSARY, ADV_OBS, ADV_ACT, "all")


def test_explicit_groups() -> None:
    groups = make_groups(ADVERSARY, dict.fromkeys(ADVERSARY, BOX10), ADV_ACT, "group",
                         {"red": ["agent_1", "adversary_0"], "blue": ["agent_0"]})
    assert names(groups) == {"red": ["agent_1", "adversary_0"], "blue": ["agent_0"]}
    assert groups[0].indices == (2, 0)  # rows in the group's own agent order


@pytest.mark.parametrize("explicit,needle", [
    ({"a": ["adversary_0"], "b": ["agent_0", "agent_1", "ghost"]}, "'ghost' names no agent"),
    ({"a": ["adversary_0"], "b": ["agent_0"]}, "leaves out agent\\(s\\) agent_1"),
    ({"a": ["adversary_0", "agent_0"], "b": ["agent_0", "agent_1"]}, "already in group 'a'"),
    ({"a": [], "b": ADVERSARY}, "algo.groups.a=\\[\\]: must be a non-empty list"),
    ({"a": ["adversary_0", "agent_0"], "b": ["agent_1"]}, "different observation spaces"),
])
def test_bad_explicit_groups(explicit: dict, needle: str) -> None:
    with pytest.raises(ConfigError, match=needle):
        make_groups(ADVERSARY, ADV_OBS, ADV_ACT, "group", explicit)


def test_explicit_groups_need_sharing_group() -> None:
    with pytest.raises(ConfigError, match="algo.groups=.*only used with algo.parameter_sharing"):
        make_groups(ADVERSARY, ADV_OBS, ADV_ACT, "none", {"all": ADVERSARY})


def test_heterogeneous_adapter_pads_rows_and_concatenates_own_obs() -> None:
    env = make_env(EnvConfig(family="pettingzoo", id="mpe2.simple_speaker_listener_v4",
                             state="concat", kwargs={"max_cycles": 25}))
    assert env.agents == ["speaker_0", "listener_0"] and env.obs_dims == [3, 11]
    obs, state, alive = env.reset(seed=3)
    assert obs.shape == (2, 11) and state.shape == (14,)
    assert np.all(obs[0, 3:] == 0.0)  # the speaker's row is padded
    assert np.array_equal(state, np.concatenate([obs[0, :3], obs[1]]))
    s = env.step([np.int64(1), np.int64(4)])
    assert s.obs.shape == (2, 11) and s.reward.shape == (2,)


def test_unsupported_space_names_the_agent() -> None:
    with pytest.raises(ConfigError, match="agent 'scout_0': observation space Graph.* is not "
                                          "supported \\(supported: Box"):
        make_env(EnvConfig(family="pettingzoo", id="tests.envs_for_tests:graph_scout"))


def test_training_with_mixed_groups(tmp_path: Path, tiny) -> None:
    """Discrete and Box agents in one env, each group with its own networks and metrics."""
    cfg = tiny(**{"env": MIXED, "algo.critic": "global", "algo.value_norm": True,
                  "algo.norm_obs": True, "algo.num_steps": 24, "total_timesteps": 192})
    summary = train(cfg, tmp_path)
    assert set(summary["groups"]) == {"scout", "carrier"}
    assert summary["groups"]["carrier"]["agents"] == ["carrier_0", "carrier_1"]
    for g in summary["groups"].values():
        assert {"return_sum", "return_mean", "random_return_sum", "vs_random_return_sum"} <= set(g)
    # the groups' figures come from their own agents' rewards: the scout's lie in [0, 6], the
    # carriers' are never positive
    # MixedTeams' tasks are independent: a group's greedy return is the same whether the
    # others act by their policy or at random
    for g in summary["groups"].values():
        assert g["vs_random_return_sum"] == pytest.approx(g["return_sum"])
    for part in (summary["final_eval"], summary["random_policy"]):
        assert 0.0 <= part["groups"]["scout"]["return_sum"] <= 6.0
        assert part["groups"]["carrier"]["return_sum"] <= 0.0
    ckpt = torch.load(tmp_path / "checkpoints" / "last.pt", weights_only=False)
    scout, carrier = ckpt["groups"]["scout"], ckpt["groups"]["carrier"]
    assert scout["model"]["head.logits.weight"].shape == (3, 64)  # Discrete(3)
    assert carrier["model"]["head.mean.weight"].shape == (2, 64)  # Box (2,)
    assert carrier["obs_norm"] is not None and scout["value_norm"] is not None
    # each group reads its own observation width (scout 4, carriers 3; rows padded to 4)
    assert scout["model"]["actor_body.0.weight"].shape == (64, 4)
    assert carrier["model"]["actor_body.0.weight"].shape == (64, 3)
    assert carrier["obs_norm"]["obs"]["mean"].shape == (3,)
    # the global critic reads the env's state (one-hot target and both points: 7)
    assert carrier["model"]["critic.0.0.weight"].shape == (64, 7)
    tags = read_scalars(tmp_path)
    assert {"losses/scout/policy_loss", "losses/carrier/policy_loss",
            "eval/scout/episode_return_sum", "charts/carrier/episode_return_sum"} <= set(tags)


def test_groups_learn_their_own_tasks(tmp_path: Path, tiny) -> None:
    """Both kinds of agents improve over random on MixedTeams within a few thousand steps."""
    cfg = tiny(**{"env": MIXED, "algo.critic": "global", "algo.num_steps": 60,
                  "algo.update_epochs": 10, "algo.lr": 3e-3, "total_timesteps": 6000,
                  "eval.final_episodes": 50, "eval.every": 0})
    groups = train(cfg, tmp_path)["groups"]
    # random: the scout names the target 1/3 of the time (2 per 6 steps)
    assert groups["scout"]["random_return_sum"] < 3.0
    assert groups["scout"]["return_sum"] > 5.0
    assert groups["carrier"]["return_sum"] > groups["carrier"]["random_return_sum"] + 5.0


def test_cli_rejects_bad_groups(tmp_path: Path) -> None:
    common = ["env=simple_speaker_listener", "algo=mappo", "total_timesteps=800",
              "env.num_envs=2", "algo.num_steps=50", "progress=false"]
    for extra, needle in [
        (["algo.parameter_sharing=all"], "parameter_sharing=all: agents 'speaker_0' and "
                                         "'listener_0' of group 'all' have different"),
        (["algo.groups={s:[speaker_0]}"], "leaves out agent(s) listener_0"),
        (["algo.groups={s:[speaker_0],l:[listener_1]}"], "'listener_1' names no agent"),
    ]:
        out = run_cli([*common, *extra], cwd=tmp_path)
        assert out.returncode == 2, out.stderr
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and needle in lines[0], out.stderr
    # nothing is left behind: no run dir holds a file
    assert not [p for p in tmp_path.rglob("*") if p.is_file()]
    out = run_cli([*common, "algo.groups={s:[speaker_0],l:[listener_0]}"], cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "group s (speaker_0): return" in out.stdout and "acting at random" in out.stdout
    summary = json.loads(next((tmp_path / "outputs").rglob("summary.json")).read_text())
    assert summary["groups"]["l"]["agents"] == ["listener_0"]


def test_multiwalker_trains_a_few_steps(tmp_path: Path, tiny) -> None:
    """SISL multiwalker (continuous actions, state from the walkers' observations) runs."""
    pytest.importorskip("Box2D")
    env = EnvConfig(name="multiwalker", family="pettingzoo", id="pettingzoo.sisl.multiwalker_v10",
                    kwargs={"n_walkers": 3, "max_cycles": 40}, num_envs=2, state="concat")
    cfg = tiny(**{"env": env, "algo.critic": "global", "algo.num_steps": 40,
                  "total_timesteps": 160, "eval.final_episodes": 2})
    summary = train(cfg, tmp_path)
    assert summary["agents"] == ["walker_0", "walker_1", "walker_2"]
    assert list(summary["groups"]) == ["walker"]
    assert summary["final_eval"]["episode_length_mean"] <= 40


def test_resume_with_several_groups(tmp_path: Path, tiny) -> None:
    cfg = tiny(**{"env": MIXED, "algo.critic": "global", "algo.value_norm": True,
                  "algo.num_steps": 24, "total_timesteps": 192})
    train(cfg, tmp_path)
    data = checkpoint.load(tmp_path / "checkpoints" / "last.pt")
    longer = tiny(**{"env": MIXED, "algo.critic": "global", "algo.value_norm": True,
                     "algo.num_steps": 24, "total_timesteps": 384})
    summary = train(longer, tmp_path, data)
    assert summary["total_timesteps"] == 384
    after = checkpoint.load(tmp_path / "checkpoints" / "last.pt")
    for name in ("scout", "carrier"):
        before_w = data["groups"][name]["model"]["actor_body.0.weight"]
        assert not torch.equal(before_w, after["groups"][name]["model"]["actor_body.0.weight"])
        assert after["groups"][name]["value_norm"]["count"] > data["groups"][name][
            "value_norm"]["count"]


def test_subprocess_matches_sync_with_per_agent_actions() -> None:
    cfg = EnvConfig(family="pettingzoo", id="tests.envs_for_tests:mixed_teams", num_envs=3)
    sync = make_vector_env(cfg)
    sub = make_vector_env(EnvConfig(**{**cfg.__dict__, "vectorization": "subprocess",
                                       "num_workers": 2}))
    try:
        for venv in (sync, sub):
            venv.reset([0, 1, 2])
        rng = np.random.default_rng(0)
        for _ in range(8):  # across an episode boundary (6 steps)
            actions = [rng.integers(3, size=3), rng.uniform(-1, 1, (3, 2)),
                       rng.uniform(-1, 1, (3, 2))]
            a, b = sync.step(actions), sub.step(actions)
            for name in ("obs", "state", "reward", "truncated", "done"):
                assert np.array_equal(getattr(a, name), getattr(b, name)), name
    finally:
        sync.close()
        sub.close()
