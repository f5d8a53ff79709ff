"""Parameter sharing: which agents share a network, and training with several groups."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from gymnasium import spaces

from ppo_cli import checkpoint
from ppo_cli import learner as learner_module
from ppo_cli import session as session_module
from ppo_cli.config import EnvConfig, ModelConfig
from ppo_cli.envs import make_env, make_vector_env
from ppo_cli.errors import ConfigError
from ppo_cli.evaluate import evaluate
from ppo_cli.groups import make_groups, name_prefix
from ppo_cli.learner import GroupLearner, team_reward
from ppo_cli.networks import ActorCritic
from ppo_cli.runs import read_scalars
from ppo_cli.train import train
from ppo_cli.update import Batch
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
    ("speaker", "speaker"), ("0", "agents"), ("12", "agents"),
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
    # alike agents named by numbers alone: one group too
    numbered = dict.fromkeys(["0", "1", "2"], BOX10)
    assert names(make_groups(list(numbered), numbered, dict.fromkeys(numbered, MOVE),
                             "group")) == {"agents": ["0", "1", "2"]}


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


@pytest.mark.slow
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


def do_nothing(obs: np.ndarray, masks: np.ndarray | None) -> list[np.ndarray]:
    """MixedTeams' do-nothing policy: the scout always names target 0, carriers act 0."""
    P = len(obs)
    return [np.zeros(P, dtype=np.int64), np.zeros((P, 2), np.float32),
            np.zeros((P, 2), np.float32)]


@pytest.mark.slow
def test_groups_learn_their_own_tasks(tmp_path: Path, tiny) -> None:
    """Both kinds of agents learn their task on MixedTeams within a few thousand steps.

    Baselines over these 50 evaluation episodes (group returns summed over its agents):
    scout (max 6): random 1.8-2.0, do-nothing 1.7, untrained greedy policy 0.0 / 2.1 / 4.3
    (seeds 2 / 1 / 3); carriers (max 0): random -16.3 to -16.6, do-nothing -8.3, untrained
    greedy -8.3 (its means start near 0). Trained at this budget, seeds 1-3: scout 6.0 each,
    carriers -0.23 / -0.06 / -0.12.
    """
    cfg = tiny(**{"env": MIXED, "algo.critic": "global", "algo.num_steps": 60,
                  "algo.update_epochs": 10, "algo.lr": 3e-3, "total_timesteps": 3600,
                  "eval.final_episodes": 50, "eval.every": 0})
    groups = train(cfg, tmp_path)["groups"]
    envs = [make_env(MIXED) for _ in range(5)]
    idle = evaluate(do_nothing, envs, 50, cfg.eval.seed)  # the same 50 seeded episodes
    scout_group, carrier_group = make_groups(envs[0].agents, envs[0].observation_spaces,
                                             envs[0].action_spaces, "group")
    idle_scout = idle.group_returns(scout_group)
    idle_carrier = idle.group_returns(carrier_group)
    scout, carrier = groups["scout"], groups["carrier"]
    assert idle_carrier["return_sum"] == pytest.approx(-8.3, abs=0.3)
    assert scout["random_return_sum"] < 3.0 and idle_scout["return_sum"] < 3.0
    assert carrier["random_return_sum"] < -12.0
    # bars: 1.2 above the best untrained scout (4.3), 5.8 above do-nothing carriers (-8.3)
    assert scout["return_sum"] > 5.5, groups
    assert carrier["return_sum"] > -2.5, groups
    assert carrier["return_sum"] > max(idle_carrier["return_sum"],
                                       carrier["random_return_sum"]) + 5.0


@pytest.mark.slow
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


@pytest.mark.slow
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
    walker = torch.load(tmp_path / "checkpoints" / "last.pt", weights_only=False)["groups"][
        "walker"]["model"]
    assert walker["actor_body.0.weight"].shape == (64, 31)  # each walker's observation
    assert walker["head.mean.weight"].shape == (4, 64)  # Box(4,) torques: a Gaussian head
    assert walker["critic.0.0.weight"].shape == (64, 93)  # the state: 3 observations
    for part in (summary["final_eval"], summary["random_policy"]):
        assert np.isfinite(part["return_mean"])
    losses = read_scalars(tmp_path)["losses/value_loss"]
    assert [s for s, _ in losses] == [80, 160] and all(np.isfinite(v) for _, v in losses)


@pytest.mark.slow
def test_resume_with_several_groups(tmp_path: Path, tiny, monkeypatch) -> None:
    """A resumed run starts from the checkpoint's weights, optimizer state and value
    normalization, per group, and continues the run's progress."""
    common = {"env": MIXED, "algo.critic": "global", "algo.value_norm": True,
              "algo.norm_obs": True, "algo.num_steps": 24}
    train(tiny(**common, total_timesteps=192), tmp_path)
    data = checkpoint.load(tmp_path / "checkpoints" / "last.pt")
    assert data["iteration"] == 4  # MIXED: 2 env copies x 24 steps per iteration

    seen: dict[str, dict] = {}
    original = GroupLearner.update

    def update(self, *args, **kwargs):  # the state a group starts its first update from
        if self.group.name not in seen:
            seen[self.group.name] = copy.deepcopy(self.state_dict())
        return original(self, *args, **kwargs)

    monkeypatch.setattr(GroupLearner, "update", update)
    summary = train(tiny(**common, total_timesteps=384), tmp_path, copy.deepcopy(data))
    assert summary["total_timesteps"] == 384
    assert [e["step"] for e in summary["evals"]] == [96, 192, 288, 384]
    assert summary["evals"][:2] == data["progress"]["evals"]
    assert summary["random_policy"] == data["progress"]["random_policy"]
    after = checkpoint.load(tmp_path / "checkpoints" / "last.pt")
    assert set(seen) == {"scout", "carrier"}
    for name in ("scout", "carrier"):
        saved, start = data["groups"][name], seen[name]
        for key, tensor in saved["model"].items():
            assert torch.equal(start["model"][key], tensor), (name, key)
        adam_saved = saved["optimizer"]["state"]
        adam_start = start["optimizer"]["state"]
        assert adam_start.keys() == adam_saved.keys()
        for i in adam_saved:
            for k in ("step", "exp_avg", "exp_avg_sq"):
                assert torch.equal(adam_start[i][k], adam_saved[i][k]), (name, i, k)
        assert start["value_norm"]["count"] == saved["value_norm"]["count"]
        assert torch.equal(start["value_norm"]["mean"], saved["value_norm"]["mean"])
        # obs statistics: the checkpoint's, plus the first rollout step of the resumed run
        assert start["obs_norm"]["obs"]["count"] > saved["obs_norm"]["obs"]["count"]
        # and the resumed run trained on from there
        assert not torch.equal(saved["model"]["actor_body.0.weight"],
                               after["groups"][name]["model"]["actor_body.0.weight"])
        assert after["groups"][name]["value_norm"]["count"] > saved["value_norm"]["count"]


def test_team_reward() -> None:
    """algo.reward: each agent's own reward, or its group's reward summed or averaged over
    the group's present agents."""
    reward = torch.tensor([[1.0, 2.0, 0.0], [3.0, -1.0, 4.0]])
    alive = torch.tensor([[1.0, 1.0, 0.0], [1.0, 1.0, 1.0]])
    assert torch.equal(team_reward(reward, alive, "individual"), reward)
    assert torch.equal(team_reward(reward, alive, "sum"),
                       torch.tensor([[3.0, 3.0, 3.0], [6.0, 6.0, 6.0]]))
    assert torch.equal(team_reward(reward, alive, "mean"),
                       torch.tensor([[1.5, 1.5, 1.5], [2.0, 2.0, 2.0]]))
    # nobody present: no division by zero
    assert torch.equal(team_reward(torch.zeros(1, 2), torch.zeros(1, 2), "mean"),
                       torch.zeros(1, 2))


def capture_trained_rewards(monkeypatch) -> list[tuple[str, np.ndarray, torch.Tensor]]:
    """Per update, the group's name, the rollout's env rewards it got and the rewards its GAE
    read (what the group trains on)."""
    captured: list[tuple[str, np.ndarray, torch.Tensor]] = []
    original_update, original_gae = GroupLearner.update, learner_module.compute_gae

    def update(self, rewards, *args, **kwargs):
        captured.append((self.group.name, rewards.numpy().copy(), torch.empty(0)))
        return original_update(self, rewards, *args, **kwargs)

    def gae(rewards, *args, **kwargs):
        name, env_rewards, _ = captured[-1]
        captured[-1] = (name, env_rewards, rewards.clone())
        return original_gae(rewards, *args, **kwargs)

    monkeypatch.setattr(GroupLearner, "update", update)
    monkeypatch.setattr(learner_module, "compute_gae", gae)
    return captured


@pytest.mark.parametrize("mode", ["individual", "sum", "mean"])
@pytest.mark.slow
def test_groups_train_on_their_team_reward(tmp_path: Path, tiny, monkeypatch, mode) -> None:
    """The rewards a group's GAE sees: with algo.reward=sum|mean, its own agents' rewards
    summed (averaged) over the group, the other groups' rewards left out."""
    captured = capture_trained_rewards(monkeypatch)
    train(tiny(**{"env": MIXED, "algo.reward": mode, "algo.num_steps": 12,
                  "total_timesteps": 48, "eval.every": 0}), tmp_path)
    assert [name for name, _, _ in captured] == ["scout", "carrier"] * 2
    for name, env_rewards, trained_on in captured:
        rows = env_rewards[:, :, [0]] if name == "scout" else env_rewards[:, :, [1, 2]]
        assert rows.any()
        if mode == "individual":
            expected = rows
        else:  # every agent of MixedTeams is present at every step
            team = rows.sum(-1, keepdims=True) / (rows.shape[-1] if mode == "mean" else 1)
            expected = np.broadcast_to(team, rows.shape)
        assert np.allclose(trained_on.numpy(), expected, atol=1e-6), (name, mode)


@pytest.mark.parametrize("mode", ["sum", "mean"])
@pytest.mark.slow
def test_a_network_per_agent_trains_on_the_team_reward_of_the_agents_alike(
        tmp_path: Path, tiny, monkeypatch, mode) -> None:
    """algo.parameter_sharing=none makes each agent a group of its own; its team reward is
    over the agents alike to it (those ``group`` sharing would put together, as EPyMARL's
    common reward without parameter sharing): each carrier trains on both carriers'
    rewards, the scout on its own."""
    captured = capture_trained_rewards(monkeypatch)
    train(tiny(**{"env": MIXED, "algo.reward": mode, "algo.parameter_sharing": "none",
                  "algo.num_steps": 12, "total_timesteps": 48, "eval.every": 0}), tmp_path)
    assert [name for name, _, _ in captured] == ["scout_0", "carrier_0", "carrier_1"] * 2
    for name, env_rewards, trained_on in captured:
        team = env_rewards[:, :, [0]] if name == "scout_0" else env_rewards[:, :, [1, 2]]
        # every agent of MixedTeams is present at every step
        want = team.sum(-1, keepdims=True) / (team.shape[-1] if mode == "mean" else 1)
        assert trained_on.shape[-1] == 1
        assert np.allclose(trained_on.numpy(), want, atol=1e-6), (name, mode)
    carrier = [r for n, _, r in captured if n == "carrier_0"][0]
    assert not np.allclose(carrier.numpy(), captured[1][1][:, :, [1]])  # not its own alone


def test_agent_id_one_hot_on_the_inputs_of_each_group(tmp_path: Path, tiny,
                                                     monkeypatch) -> None:
    """algo.agent_id: a one-hot id of the agent within its group, appended to the actor's
    and the critic's inputs."""
    net = ActorCritic(3, 7, 2, spaces.Box(-1, 1, (2,)), ModelConfig(), critic="global",
                      agent_id=True)
    obs = torch.arange(2 * 2 * 3, dtype=torch.float32).reshape(2, 2, 3)  # [E=2, A=2, D=3]
    state = torch.ones(2, 7)
    actor_in = net.actor_input(obs)
    assert actor_in.shape == (2, 2, 5)
    assert torch.equal(actor_in[..., :3], obs)
    assert torch.equal(actor_in[..., 3:], torch.eye(2).expand(2, 2, 2))
    critic_in = net.critic_input(obs, state)
    assert critic_in.shape == (2, 2, 9)
    assert torch.equal(critic_in[..., :7], state[:, None].expand(2, 2, 7))
    assert torch.equal(critic_in[..., 7:], torch.eye(2).expand(2, 2, 2))
    # without agent_id the inputs are the observation and the state as they are
    plain = ActorCritic(3, 7, 2, spaces.Box(-1, 1, (2,)), ModelConfig(), critic="global")
    assert torch.equal(plain.actor_input(obs), obs)
    assert torch.equal(plain.critic_input(obs, state), state[:, None].expand(2, 2, 7))

    # in training: ids within each group (2 carriers, 1 scout) on the rows the update reads
    batches: dict[int, Batch] = {}
    original = learner_module.ppo_update

    def ppo_update(agent, optimizer, batch, *args, **kwargs):
        batches.setdefault(batch.critic_in.shape[1], batch)  # state 7 + the group's size
        return original(agent, optimizer, batch, *args, **kwargs)

    monkeypatch.setattr(learner_module, "ppo_update", ppo_update)
    train(tiny(**{"env": MIXED, "algo.agent_id": True, "algo.critic": "global",
                  "algo.num_steps": 12, "total_timesteps": 48, "eval.every": 0}), tmp_path)
    ckpt = torch.load(tmp_path / "checkpoints" / "last.pt", weights_only=False)["groups"]
    assert ckpt["carrier"]["model"]["actor_body.0.weight"].shape == (64, 3 + 2)
    assert ckpt["carrier"]["model"]["critic.0.0.weight"].shape == (64, 7 + 2)
    assert ckpt["scout"]["model"]["actor_body.0.weight"].shape == (64, 4 + 1)
    assert ckpt["scout"]["model"]["critic.0.0.weight"].shape == (64, 7 + 1)
    carrier, scout = batches[9], batches[8]
    ids = carrier.actor_in[:, 3:].reshape(-1, 2, 2)  # rows [T, E, A] flattened
    assert len(ids) == 12 * 2 and torch.equal(ids, torch.eye(2).expand_as(ids))  # T x E
    assert torch.equal(carrier.critic_in[:, 7:].reshape(-1, 2, 2), ids)
    assert torch.equal(scout.actor_in[:, 4:], torch.ones(12 * 2, 1))
    assert torch.equal(scout.critic_in[:, 7:], torch.ones(12 * 2, 1))


@pytest.mark.slow
def test_training_through_subprocess_vectorization_matches_sync(tmp_path: Path, tiny,
                                                               monkeypatch) -> None:
    """env.vectorization=subprocess trains end to end, and its env arrays are those of sync
    copies, so the same seed gives the same run."""
    built = []

    def make(cfg, *args, **kwargs):
        venv = make_vector_env(cfg, *args, **kwargs)
        built.append(type(venv).__name__)
        return venv

    monkeypatch.setattr(session_module, "make_vector_env", make)
    runs = []
    for vec in ("sync", "subprocess"):
        env = EnvConfig(**{**MIXED.__dict__, "num_envs": 3, "vectorization": vec,
                           "num_workers": 2})
        cfg = tiny(**{"env": env, "algo.critic": "global", "algo.num_steps": 12,
                      "total_timesteps": 144, "eval.every": 2})
        runs.append((train(cfg, tmp_path / vec), read_scalars(tmp_path / vec)))
    assert built == ["SyncVectorEnv", "SubprocVectorEnv"]
    (sync, sync_tags), (sub, sub_tags) = runs
    assert sub["total_timesteps"] == 144
    assert sub["final_eval"] == sync["final_eval"] and sub["evals"] == sync["evals"]
    for tag in ("losses/scout/policy_loss", "losses/carrier/value_loss",
                "charts/carrier/episode_return_sum", "charts/episode_length"):
        assert sub_tags[tag] == sync_tags[tag], tag
    assert len(sub_tags["charts/episode_length"]) == 4  # episodes ended in every iteration


@pytest.mark.slow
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
