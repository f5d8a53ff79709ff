"""init_from: weights of one run into another (Simple -> Simple Spread, as in the paper)."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from ppo_cli.envs import make_env
from ppo_cli.errors import ConfigError
from ppo_cli.groups import make_groups
from ppo_cli.learner import GroupLearner, make_learners
from ppo_cli.train import train
from ppo_cli.transfer import initializer, parse_slice
from tests.conftest import compose_cfg, run_cli

TINY = ["progress=false", "eval.every=0", "eval.final_episodes=2", "eval.num_envs=2",
        "checkpoint.every=0"]
MAPS = ["transfer.obs_map.self_vel=self_vel", "transfer.obs_map.nearest_landmark=landmark",
        "transfer.state_map.agent_1_self_vel=self_vel"]


@pytest.fixture(scope="module")
def simple_run(tmp_path_factory) -> Path:
    run_dir = tmp_path_factory.mktemp("simple")
    train(compose_cfg(["env=simple", "total_timesteps=400", "env.num_envs=2",
                       "algo.num_steps=100", *TINY]), run_dir)
    return run_dir


def learners_for(cfg) -> list[GroupLearner]:
    torch.manual_seed(cfg.seed)
    env = make_env(cfg.env)
    groups = make_groups(env.agents, env.observation_spaces, env.action_spaces,
                         cfg.algo.parameter_sharing, cfg.algo.groups)
    out = make_learners(env, groups, cfg, torch.device("cpu"))
    env.close()
    return out


def spread_cfg(simple_run: Path, *extra: str):
    # without MAPPO's time column: the 18 observation and 54 state features the maps name
    return compose_cfg(["env=simple_spread", "algo=mappo", "total_timesteps=800",
                        "env.time_feature=false", f"init_from={simple_run}",
                        "transfer.checkpoint=last", *TINY, *extra])


def transferred(simple_run: Path, *extra: str
                ) -> tuple[dict, dict, dict, dict, list[GroupLearner]]:
    """A Simple Spread run's weights as initialised (fresh), after the transfer (got), the
    source's (src), the transfer's report, and the learners it went into."""
    cfg = spread_cfg(simple_run, *extra)
    fresh = learners_for(cfg)[0].agent.state_dict()
    learners = learners_for(cfg)
    report = initializer(cfg)(learners)
    got = learners[0].agent.state_dict()
    src = torch.load(simple_run / "checkpoints" / "last.pt",
                     weights_only=False)["groups"]["agent"]["model"]
    return fresh, got, src, report, learners


@pytest.mark.slow
def test_copies_exactly_the_mapped_weights_and_leaves_the_rest_fresh(simple_run: Path) -> None:
    fresh, got, src, report, learners = transferred(simple_run, *MAPS)
    w, sw, fw = got["actor_body.0.weight"], src["actor_body.0.weight"], fresh["actor_body.0.weight"]
    assert w.shape == (64, 18) and sw.shape == (64, 4)
    assert torch.equal(w[:, 0:2], sw[:, 0:2])  # self_vel <- self_vel
    assert torch.equal(w[:, 4:6], sw[:, 2:4])  # nearest_landmark <- landmark
    rest = [c for c in range(18) if c not in (0, 1, 4, 5)]
    assert torch.equal(w[:, rest], fw[:, rest])  # every other column as freshly initialised
    assert not torch.equal(w, fw)
    # the critic's first layer through state_map: agent 1's velocity columns (18:20)
    cw, csw, cfw = got["critic.0.0.weight"], src["critic.0.0.weight"], fresh["critic.0.0.weight"]
    assert cw.shape == (64, 54) and csw.shape == (64, 4)
    assert torch.equal(cw[:, 18:20], csw[:, 0:2])
    others = [c for c in range(54) if c not in (18, 19)]
    assert torch.equal(cw[:, others], cfw[:, others])
    for key in got:  # biases and every later layer: the source's (same shapes)
        if key not in ("actor_body.0.weight", "critic.0.0.weight"):
            assert torch.equal(got[key], src[key]), key
    assert report["mapped"]["agent/actor_body.0.weight"] == {"0:2": "0:2", "4:6": "2:4"}
    assert report["mapped"]["agent/critic.0.0.weight"] == {"18:20": "0:2"}
    assert report["fresh"] == [] and "agent/head.logits.weight" in report["copied"]
    # the optimizer starts fresh: no Adam state yet
    assert learners[0].optimizer.state_dict()["state"] == {}


@pytest.mark.slow
def test_critic_fresh_and_heads_that_differ_stay_fresh(simple_run: Path) -> None:
    cfg = spread_cfg(simple_run, *MAPS[:2], "transfer.critic=fresh",
                     "env.kwargs.continuous_actions=true")  # a Gaussian head: other keys
    fresh = learners_for(cfg)[0].agent.state_dict()
    learners = learners_for(cfg)
    report = initializer(cfg)(learners)
    got = learners[0].agent.state_dict()
    for key in got:
        if key.startswith(("critic.", "head.")):
            assert torch.equal(got[key], fresh[key]), key
            assert f"agent/{key}" in report["fresh"]
    assert not torch.equal(got["actor_body.2.weight"], fresh["actor_body.2.weight"])


def test_head_fresh_keeps_the_initial_head_and_copies_the_body(simple_run: Path) -> None:
    fresh, got, src, report, _ = transferred(simple_run, *MAPS, "transfer.head=fresh")
    heads = [k for k in got if k.startswith("head.")]
    assert heads == ["head.logits.weight", "head.logits.bias"]
    for key in heads:  # as initialised, not the source's
        assert torch.equal(got[key], fresh[key]) and not torch.equal(got[key], src[key])
        assert f"agent/{key}" in report["fresh"] and f"agent/{key}" not in report["copied"]
    assert torch.equal(got["actor_body.2.weight"], src["actor_body.2.weight"])
    assert torch.equal(got["actor_body.0.weight"][:, 4:6], src["actor_body.0.weight"][:, 2:4])


def test_head_share_starts_the_head_between_the_source_and_its_initialisation(
        simple_run: Path) -> None:
    fresh, got, src, report, learners = transferred(simple_run, *MAPS,
                                                    "transfer.head_share=0.25")
    for key in ("head.logits.weight", "head.logits.bias"):
        assert torch.allclose(got[key], 0.25 * src[key] + 0.75 * fresh[key], atol=1e-7), key
        assert not torch.allclose(got[key], src[key])
        assert report["mixed"][f"agent/{key}"] == 0.25
    # the body is copied as with the whole head
    assert torch.equal(got["actor_body.2.weight"], src["actor_body.2.weight"])
    # the same body with a flatter head: higher entropy on the same observations
    _, whole, _, report_whole, whole_learners = transferred(simple_run, *MAPS)
    obs = torch.randn(64, 3, 18)
    entropy = {name: ls[0].agent.dist(ls[0].agent.actor_input(obs)).entropy().mean().item()
               for name, ls in (("mixed", learners), ("whole", whole_learners))}
    assert entropy["mixed"] > entropy["whole"] + 0.05, entropy
    assert report_whole["mixed"] == {}
    assert torch.equal(whole["head.logits.weight"], src["head.logits.weight"])


@pytest.mark.slow
def test_head_share_mixes_a_gaussian_heads_log_std_toward_its_initialisation(
        tmp_path: Path) -> None:
    source = tmp_path / "simple_continuous"
    train(compose_cfg(["env=simple", "env.kwargs.continuous_actions=true",
                       "total_timesteps=400", "env.num_envs=2", "algo.num_steps=100", *TINY]),
          source)
    extra = [*MAPS[:2], "transfer.critic=fresh", "env.kwargs.continuous_actions=true",
             "transfer.head_share=0.5"]
    fresh, got, src, report, _ = transferred(source, *extra)
    heads = [k for k in got if k.startswith("head.")]
    assert "head.log_std" in heads
    assert not torch.allclose(src["head.log_std"], fresh["head.log_std"])  # it learned
    for key in heads:
        assert torch.allclose(got[key], 0.5 * src[key] + 0.5 * fresh[key], atol=1e-7), key
        assert report["mixed"][f"agent/{key}"] == 0.5


@pytest.mark.parametrize("extra,line", [
    (["transfer.head_share=1.5"], "transfer.head_share=1.5: must be in [0, 1]"),
    (["transfer.head_share=-0.1"], "transfer.head_share=-0.1: must be in [0, 1]"),
    (["transfer.head_share=0.5", "transfer.head=fresh"],
     "transfer.head_share=0.5: needs transfer.head=copy"),
    (["transfer.head_share=0.5", "transfer.layers=first"],
     "transfer.head_share=0.5: needs transfer.layers=all"),
])
def test_a_bad_head_share_is_one_line(simple_run: Path, extra, line) -> None:
    with pytest.raises(ConfigError) as e:
        spread_cfg(simple_run, *MAPS, *extra)
    assert str(e.value).startswith(line)


def test_layers_first_copies_the_first_layers_alone(simple_run: Path) -> None:
    fresh, got, src, report, _ = transferred(simple_run, *MAPS, "transfer.layers=first")
    assert torch.equal(got["actor_body.0.weight"][:, 4:6], src["actor_body.0.weight"][:, 2:4])
    assert torch.equal(got["actor_body.0.bias"], src["actor_body.0.bias"])
    assert torch.equal(got["critic.0.0.weight"][:, 18:20], src["critic.0.0.weight"][:, 0:2])
    later = [k for k in got if k not in ("actor_body.0.weight", "actor_body.0.bias",
                                         "critic.0.0.weight", "critic.0.0.bias")]
    assert "actor_body.2.weight" in later and "head.logits.weight" in later
    for key in later:  # every later layer of actor and critic as initialised
        assert torch.equal(got[key], fresh[key]), key
        assert f"agent/{key}" in report["fresh"]


def test_the_recommended_transfer_copies_the_actors_first_layer_alone(simple_run: Path) -> None:
    """docs/transfer.md's command: layers=first with a fresh critic maps the actor's first
    layer and leaves every other tensor, the critic's first layer included, as initialised."""
    fresh, got, src, report, _ = transferred(simple_run, *MAPS[:2], "transfer.layers=first",
                                             "transfer.critic=fresh")
    assert torch.equal(got["actor_body.0.weight"][:, 4:6], src["actor_body.0.weight"][:, 2:4])
    assert torch.equal(got["actor_body.0.bias"], src["actor_body.0.bias"])
    rest = [k for k in got if k not in ("actor_body.0.weight", "actor_body.0.bias")]
    assert "critic.0.0.weight" in rest and "head.logits.weight" in rest
    for key in rest:
        assert torch.equal(got[key], fresh[key]), key
        assert f"agent/{key}" in report["fresh"]


@pytest.mark.slow
def test_summary_records_the_transfer(simple_run: Path, tmp_path: Path) -> None:
    """train() given a config with init_from (and no init of its own) transfers, as the CLI
    and ppo_cli.run do."""
    summary = train(spread_cfg(simple_run, *MAPS), tmp_path)
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert saved["init_from"] == summary["init_from"]
    assert saved["init_from"]["checkpoint"] == str((simple_run / "checkpoints" /
                                                    "last.pt").resolve())
    assert saved["init_from"]["groups"] == {"agent": "agent"}


@pytest.mark.parametrize("extra,needle", [
    ([], "layer actor_body.0.weight: the source reads 4 input features, this run 18; give "
         "transfer.obs_map"),
    (["transfer.obs_map.nope=self_vel"], "'nope' is neither a named feature"),
    (["transfer.obs_map.self_vel=landmark_9"], "(source): 'landmark_9'"),
    (["transfer.obs_map.landmarks=self_vel"], "6 features here, 2 in the source"),
    ({"17:19": "self_vel"}, "17:19 is outside the 18 input features"),
    ([*MAPS[:2], "model.actor_hidden=[32,32]"], "the source has 64 units, this run 32"),
    ([*MAPS[:2], "transfer.critic=copy"], "layer critic.0.0.weight: the source reads 4 input "
                                          "features, this run 54; give transfer.state_map"),
    ([*MAPS, "transfer.groups.agent=adversary"], "the source has no group 'adversary'"),
    ([*MAPS, "transfer.groups.blue=agent"], "transfer.groups.blue: no group 'blue'"),
    # the observations go into the GRU there: the maps would write into the layer after it
    ([*MAPS, "model=gru", "model.recurrent_first=true"],
     "transfer.obs_map: not with model.recurrent_first=true in this run"),
    (["model=gru", "model.recurrent_first=true", "transfer.critic=fresh"],
     "model.recurrent_first=true: the source was trained with model.recurrent_first=false"),
])
@pytest.mark.slow
def test_transfers_that_cannot_be_done_name_the_layer_or_feature(simple_run: Path, extra,
                                                                 needle) -> None:
    if isinstance(extra, dict):  # slices as keys: YAML only (Hydra's override keys are names)
        cfg = spread_cfg(simple_run)
        cfg.transfer.obs_map = extra
    else:
        cfg = spread_cfg(simple_run, *extra)
    with pytest.raises(ConfigError) as e:
        initializer(cfg)(learners_for(cfg))
    assert needle in str(e.value)


@pytest.mark.slow
def test_a_group_without_counterpart(simple_run: Path, tmp_path: Path) -> None:
    """A source with two groups: a target group of another name has no counterpart."""
    src = tmp_path / "sl"
    train(compose_cfg(["env=simple_speaker_listener", "algo=mappo", "total_timesteps=100",
                       "env.num_envs=1", "algo.num_steps=100", *TINY]), src)
    cfg = spread_cfg(src, *MAPS[:2])
    with pytest.raises(ConfigError, match="group 'agent' has no counterpart in the source "
                                          r"\(groups: speaker, listener\); give "
                                          "transfer.groups.agent="):
        initializer(cfg)(learners_for(cfg))


def test_parse_slice() -> None:
    assert parse_slice("a", {"a": "1:3"}, 4, "w") == slice(1, 3)
    assert parse_slice("0:4", {}, 4, "w") == slice(0, 4)
    for bad in ("3:1", "x", "0:5"):
        with pytest.raises(ConfigError):
            parse_slice(bad, {}, 4, "w")


@pytest.mark.slow
def test_cli_refuses_a_source_that_is_not_a_run(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    for source, needle in ((tmp_path / "missing", "no such run dir or checkpoint file"),
                           (tmp_path / "empty", "not a ppo-train run dir")):
        out = tmp_path / "out"
        p = run_cli(["env=simple_spread", "algo=mappo", f"init_from={source}",
                     f"hydra.run.dir={out}", "progress=false"], tmp_path)
        assert p.returncode == 2, p.stderr
        assert p.stderr.strip().splitlines() == [f"ppo-train: error: init_from='{source}': "
                                                 f"{needle}"]
        assert not out.exists()


@pytest.mark.slow
def test_cli_refuses_a_map_before_training(simple_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    p = run_cli(["env=simple_spread", "algo=mappo", f"init_from={simple_run}",
                 "transfer.checkpoint=last", f"hydra.run.dir={out}", "progress=false"], tmp_path)
    assert p.returncode == 2
    assert "give transfer.obs_map" in p.stderr and len(p.stderr.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.slow
def test_transfer_keeps_source_untouched(simple_run: Path) -> None:
    before = copy.deepcopy(torch.load(simple_run / "checkpoints" / "last.pt",
                                      weights_only=False)["groups"]["agent"]["model"])
    cfg = spread_cfg(simple_run, *MAPS)
    initializer(cfg)(learners_for(cfg))
    after = torch.load(simple_run / "checkpoints" / "last.pt",
                       weights_only=False)["groups"]["agent"]["model"]
    assert all(torch.equal(before[k], after[k]) for k in before)


def test_simple_spreads_feature_names_take_overrides_and_more_names() -> None:
    """The names follow env.kwargs.N and stay a plain mapping: a key may be changed or
    added on the command line, as under any other preset; an agent past N is outside the
    state, which a map naming it is told."""
    cfg = compose_cfg(["env=simple_spread", "algo=mappo", "env.obs_features.self_vel=0:1",
                       "+env.obs_features.mine=0:4", "env.kwargs.N=4"]).env
    assert cfg.obs_features["self_vel"] == "0:1" and cfg.obs_features["mine"] == "0:4"
    assert cfg.obs_features["comm"] == "18:24" and cfg.state_features["agent_3"] == "72:96"
    three = compose_cfg(["env=simple_spread", "algo=mappo"]).env
    with pytest.raises(ConfigError, match="'agent_3' = 54:72 is outside the 55 input"):
        parse_slice("agent_3", three.state_features, 55, "transfer.state_map (this run)")


def test_preset_feature_names_match_the_mpe_observations() -> None:
    """env.obs_features / state_features of the MPE presets name what mpe2 puts there, for
    simple_spread's N=4 too (the names follow env.kwargs.N)."""
    for preset, extra in (("simple", []), ("simple_spread", []),
                          ("simple_spread", ["env.kwargs.N=4"])):
        cfg = compose_cfg([f"env={preset}", *extra]).env
        env = make_env(cfg)
        obs, state, _ = env.reset(seed=3)
        world = env.env.unwrapped.world  # type: ignore[attr-defined]
        for i, agent in enumerate(world.agents):
            f = {k: parse_slice(k, cfg.obs_features, env.obs_dim, "t") for k in cfg.obs_features}
            np.testing.assert_allclose(obs[i, f["self_vel"]], agent.state.p_vel, atol=1e-6)
            # simple_spread's agents see the landmarks nearest first
            offsets = [lm.state.p_pos - agent.state.p_pos for lm in world.landmarks]
            nearest = min(offsets, key=lambda d: float(np.linalg.norm(d)))
            first = "landmark" if preset == "simple" else "nearest_landmark"
            np.testing.assert_allclose(obs[i, f[first]], nearest, atol=1e-6)
            if preset == "simple_spread":
                np.testing.assert_allclose(obs[i, f["self_pos"]], agent.state.p_pos, atol=1e-6)
                dists = np.linalg.norm(obs[i, f["landmarks"]].reshape(-1, 2), axis=1)
                assert np.all(np.diff(dists) >= 0)
                others = np.linalg.norm(obs[i, f["other_agents"]].reshape(-1, 2), axis=1)
                assert np.all(np.diff(others) >= 0) and np.all(others > 0)
                assert f["comm"].stop == obs.shape[1] == 6 * len(world.agents)
                for k in ("agent", "agent_self_vel", "agent_nearest_landmark"):
                    name = k.replace("agent", f"agent_{i}", 1)
                    s = parse_slice(name, cfg.state_features, env.state_dim, "s")
                    local = k.removeprefix("agent").removeprefix("_") or None
                    want = obs[i] if local is None else obs[i, f[local]]
                    np.testing.assert_array_equal(state[s], want)
        env.close()


@pytest.mark.slow
def test_recurrent_layers_are_copied_from_a_recurrent_source_and_fresh_from_an_mlp(
        simple_run: Path, tmp_path: Path) -> None:
    """Into an rMAPPO run: from the MLP run the GRUs stay fresh (reported), the rest as
    before; from a recurrent Simple run the GRUs are the source's."""
    cfg = spread_cfg(simple_run, *MAPS, "model=gru")
    learners = learners_for(cfg)
    report = initializer(cfg)(learners)
    memory = [k for k in learners[0].agent.state_dict() if "_memory." in k]
    assert memory and sorted(report["fresh"]) == sorted(f"agent/{k}" for k in memory)
    recurrent_src = tmp_path / "simple_gru"
    train(compose_cfg(["env=simple", "total_timesteps=400", "env.num_envs=2",
                       "algo.num_steps=100", "algo.num_minibatches=2", "model=gru", *TINY]),
          recurrent_src)
    cfg = spread_cfg(recurrent_src, *MAPS, "model=gru")
    learners = learners_for(cfg)
    report = initializer(cfg)(learners)
    got = learners[0].agent.state_dict()
    src = torch.load(recurrent_src / "checkpoints" / "last.pt",
                     weights_only=False)["groups"]["agent"]["model"]
    assert report["fresh"] == []
    for key in memory:
        assert torch.equal(got[key], src[key]), key


@pytest.mark.slow
def test_recurrent_first_without_a_recurrent_layer_is_an_mlp_to_transfer_into(
        simple_run: Path) -> None:
    """model.recurrent_first means nothing without model.recurrent (the cartpole_novel
    preset sets it): such an MLP run takes the maps as any MLP does."""
    cfg = spread_cfg(simple_run, *MAPS, "model.recurrent_first=true")
    assert cfg.model.recurrent is None
    report = initializer(cfg)(learners_for(cfg))
    assert "agent/actor_body.0.weight" in report["mapped"]


@pytest.mark.slow
def test_transfers_the_first_layer_cannot_reach_are_one_line(tmp_path: Path) -> None:
    """A CNN's first Linear layer reads the encoder's features: transfer.layers=first (as
    the maps) would copy it without the convolutions, so it is refused, as is a transfer
    between a CNN and an MLP run (once a KeyError). With model.recurrent_first the inputs go
    into the recurrent layer: runs whose input widths differ there are refused too (their
    recurrent layers were left fresh without a word)."""
    pixels = ["env=gym", "env.id=tests.envs_for_tests:PixelChainEnv", "model.encoder=cnn"]
    cnn = tmp_path / "cnn"
    train(compose_cfg([*pixels, "total_timesteps=256", "env.num_envs=2", "algo.num_steps=64",
                       *TINY]), cnn)
    for extra, needle in ((["model.encoder=cnn", "transfer.layers=first"],
                           "transfer.layers=first reach the first Linear layer, which reads "
                           "a CNN encoder's features"),
                          (["model.encoder=mlp"], "the source's network reads its inputs "
                           "through a CNN encoder, this run's with an MLP")):
        cfg = compose_cfg([*pixels[:2], *extra, f"init_from={cnn}", "transfer.checkpoint=last",
                           *TINY])
        with pytest.raises(ConfigError, match=needle):
            initializer(cfg)(learners_for(cfg))
    cnn_to_cnn = compose_cfg([*pixels, f"init_from={cnn}", "transfer.checkpoint=last", *TINY])
    assert initializer(cnn_to_cnn)(learners_for(cnn_to_cnn))["fresh"] == []

    novel = tmp_path / "novel"  # CartPole's 2 positions, into a GRU first
    gru_first = ["model=gru", "model.recurrent_first=true", "algo.num_minibatches=2"]
    train(compose_cfg(["env=cartpole_novel", *gru_first, "total_timesteps=256",
                       "env.num_envs=2", "algo.num_steps=64", *TINY]), novel)
    cfg = compose_cfg(["env=cartpole", *gru_first, f"init_from={novel}",
                       "transfer.checkpoint=last", *TINY])
    with pytest.raises(ConfigError, match=r"actor_memory.rnn.weight_ih_l0: the source reads "
                                          r"2 input features, this run 4"):
        initializer(cfg)(learners_for(cfg))
