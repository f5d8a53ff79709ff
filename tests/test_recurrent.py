"""Recurrent policies (model.recurrent=gru|lstm): the state's resets, the sequence forward
against a step-by-step reference, the update's sequences, the truncation bootstrap, and a
memory task that only a recurrent policy solves."""

from __future__ import annotations

import dataclasses
import json
import signal
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from torch import nn

from ppo_cli.config import ModelConfig, TrainConfig
from ppo_cli.envs import make_vector_env
from ppo_cli.errors import ConfigError
from ppo_cli.groups import Group
from ppo_cli.learner import GroupLearner, Pieces
from ppo_cli.networks import ActorCritic, Memory
from tests.conftest import compose_cfg, run_cli, run_tool, signal_at_step, tiny_cartpole

CUE = "tests.envs_for_tests:CueEnv"


def reference(memory: Memory, x: torch.Tensor, state: torch.Tensor, starts: torch.Tensor
              ) -> torch.Tensor:
    """A GRU / LSTM cell with the layer's weights, one step at a time, the state zeroed
    before each step that starts an episode."""
    rnn = memory.rnn
    cell = (nn.LSTMCell if memory.kind == "lstm" else nn.GRUCell)(rnn.input_size, rnn.hidden_size)
    for name in ("weight_ih", "weight_hh", "bias_ih", "bias_hh"):
        getattr(cell, name).data.copy_(getattr(rnn, f"{name}_l0").data)
    h = state[:, 0].clone()
    c = state[:, 1].clone() if memory.kind == "lstm" else None
    out = []
    for t in range(x.shape[0]):
        keep = (~starts[t]).float()[:, None]
        h = h * keep
        if c is not None:
            c = c * keep
            h, c = cell(x[t], (h, c))
        else:
            h = cell(x[t], h)
        out.append(h)
    return torch.stack(out)


@pytest.mark.parametrize("kind", ["gru", "lstm"])
def test_the_sequence_forward_equals_a_step_by_step_cell(kind: str) -> None:
    torch.manual_seed(0)
    memory = Memory(kind, 5, 8)
    x, state = torch.randn(12, 6, 5), torch.randn(6, memory.parts, 8)
    starts = torch.rand(12, 6) < 0.25
    starts[0, 0] = starts[5, 3] = True
    y, last = memory(x, state, starts)
    want = reference(memory, x, state, starts)
    torch.testing.assert_close(y, want)
    torch.testing.assert_close(last[:, 0], want[-1])


@pytest.mark.parametrize("kind", ["gru", "lstm"])
def test_no_state_leaks_across_an_episode_start_or_across_rows(kind: str) -> None:
    """From the step where a row's episode starts, its outputs do not depend on anything
    before it, nor on the other rows."""
    torch.manual_seed(1)
    memory = Memory(kind, 3, 4)
    x = torch.randn(8, 2, 3)
    starts = torch.zeros(8, 2, dtype=torch.bool)
    starts[4, 0] = True
    y, _ = memory(x, torch.randn(2, memory.parts, 4), starts)
    other = x.clone()
    other[:4, 0] = torch.randn(4, 3)  # row 0's previous episode differs
    other[:, 1] = torch.randn(8, 3)  # and row 1 differs throughout
    y2, _ = memory(other, torch.randn(2, memory.parts, 4), starts)
    torch.testing.assert_close(y[4:, 0], y2[4:, 0])
    assert not torch.allclose(y[:4, 0], y2[:4, 0])


def learner_on(env_id: str, **overrides: object) -> tuple[GroupLearner, TrainConfig]:
    cfg = tiny_cartpole(**{"env.id": env_id, "model.recurrent": "gru", "algo.num_steps": 16,
                           "env.num_envs": 2, "algo.num_minibatches": 2, **overrides})
    envs = make_vector_env(cfg.env)
    learner = GroupLearner(Group("all", ("agent_0",), (0,)), envs.obs_dims[0], envs.state_dim,
                           envs.action_spaces["agent_0"], False, cfg, torch.device("cpu"))
    return learner, cfg


def roll(learner: GroupLearner, cfg: TrainConfig, seed: int = 0
         ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """One rollout of ``learner`` on fresh envs, as the trainer's Rollout steps it; returns the
    rewards, terminated, truncated and done flags."""
    envs = make_vector_env(cfg.env)
    obs, state, alive = envs.reset([seed + i for i in range(cfg.env.num_envs)])
    learner.receive(obs, state, alive, None)
    T, E = cfg.algo.num_steps, cfg.env.num_envs
    rew, term, trunc = (torch.zeros(T, E, 1), torch.zeros(T, E, 1, dtype=torch.bool),
                        torch.zeros(T, E, 1, dtype=torch.bool))
    done = torch.zeros(T, E, dtype=torch.bool)
    for t in range(T):
        action = learner.act(t)
        step = envs.step([action[:, 0].numpy()])
        rew[t], term[t] = torch.as_tensor(step.reward), torch.as_tensor(step.terminated)
        trunc[t], done[t] = torch.as_tensor(step.truncated), torch.as_tensor(step.done)
        if trunc[t].any():
            learner.bootstrap(t, step.final_obs, step.final_state)
        learner.receive(step.obs, step.state, step.alive, None,
                        term[t] | trunc[t] | done[t][:, None])
    envs.close()
    return rew, term, trunc, done


def test_the_state_starts_anew_after_each_episode_end() -> None:
    learner, cfg = learner_on(CUE, **{"env.kwargs": {"length": 5}})
    roll(learner, cfg)
    starts = learner.starts[:, :, 0]
    want = torch.zeros_like(starts)
    want[::5] = True  # the first step and each step after an episode's last
    assert torch.equal(starts, want)
    # what a step that starts an episode sees of the state: nothing (zeros after the reset)
    # while the steps inside an episode carry it
    assert learner.actor_states[1:4].abs().sum() > 0


def test_after_a_native_autoreset_step_the_new_episode_starts_from_a_fresh_state() -> None:
    """gymnasium's numpy vector env resets a copy on the step after its episode's last (that
    row is absent: its action is not taken). The first real step of the new episode starts
    the state anew, as the first step of the rollout does: not from what the absent row
    computed from the old episode's last observation."""
    learner, cfg = learner_on("CartPole-v1", **{"env.vectorization": "native",
                                                "algo.num_steps": 64})
    roll(learner, cfg)
    alive, starts = learner.alive[:, :, 0] > 0, learner.starts[:, :, 0]
    back = ~alive[:-1] & alive[1:]  # present again after the autoreset row
    assert back.sum() >= 2  # random CartPole episodes are far shorter than 64 steps
    assert starts[1:][back].all()  # the memory resets its state there (tested above)
    # inside an episode the state is carried
    inside = alive[1:] & alive[:-1]
    assert not starts[1:][inside].any()


def update_watching(learner: GroupLearner, watch: Callable[..., None]) -> None:
    """One update of ``learner``'s 16 x 2 rollout at lr 0 (the weights stay the rollout's),
    zero rewards, with ``watch(batch, agent, steps, idx, out)`` called on each
    ``Batch.policy_of`` and its output."""
    from ppo_cli.update import Batch

    real = Batch.policy_of

    def spy(batch: Batch, agent: ActorCritic, steps: torch.Tensor | None,
            idx: torch.Tensor | None, bounds: bool = False
            ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        out = real(batch, agent, steps, idx, bounds)
        watch(batch, agent, steps, idx, out)
        return out

    Batch.policy_of = spy  # type: ignore[method-assign]
    try:
        rew, term, trunc, done = (torch.zeros(16, 2, 1), torch.zeros(16, 2, 1, dtype=bool),
                                  torch.zeros(16, 2, 1, dtype=bool),
                                  torch.zeros(16, 2, dtype=bool))
        learner.update(rew, term, trunc, done, 0.0, 0.2, torch.Generator().manual_seed(0))
    finally:
        Batch.policy_of = real  # type: ignore[method-assign]


@pytest.mark.parametrize(("kind", "critic", "first"),
                         [("gru", "local", False), ("lstm", "global", False),
                          ("lstm", "local", True), ("gru", "global", True)])
def test_the_update_replays_the_rollouts_policy_and_values_from_the_stored_states(
        kind: str, critic: str, first: bool) -> None:
    """Before any gradient step, the sequences of the update (chunks of 8 from the stored
    states) give the rollout's own log-probabilities and values: the ratio is 1 and the
    clipped value loss sees the old values. A GRU on the observation, an LSTM (hidden and cell
    state) with a critic on the global state; each with the recurrent layer after the bodies
    and before them (model.recurrent_first)."""
    from ppo_cli.update import Batch

    for chunk in (8, None):
        # 5-step episodes: the second chunk starts inside one, from its stored state
        learner, cfg = learner_on(CUE, **{"algo.chunk_length": chunk, "algo.num_steps": 16,
                                          "model.recurrent": kind, "algo.critic": critic,
                                          "model.recurrent_first": first,
                                          "algo.num_minibatches": 2 if chunk else 1,
                                          "env.kwargs": {"length": 5}})
        roll(learner, cfg)
        seen: list[tuple[torch.Tensor, ...]] = []

        def watch(batch: Batch, agent: ActorCritic, steps: torch.Tensor | None,
                  idx: torch.Tensor | None, out: tuple[torch.Tensor, ...],
                  _seen: list[tuple[torch.Tensor, ...]] = seen,
                  calls: int = 2 if chunk else 1) -> None:
            if len(_seen) < calls:  # the first epoch, before any step
                rows = slice(None) if idx is None else idx
                real_rows = batch.mask[rows] > 0  # not the padding of the pieces
                _seen.append((out[0].detach()[real_rows], batch.logprobs[rows][real_rows],
                              batch.values_of(agent, steps).detach()[real_rows],
                              batch.values[rows][real_rows]))

        update_watching(learner, watch)
        for logprob, old, values, old_values in seen:
            torch.testing.assert_close(logprob, old)
            torch.testing.assert_close(values, old_values)


def test_pieces_cut_each_agents_steps_at_the_chunk_grid_and_at_episode_starts() -> None:
    """T=6 steps of E=1 copy and A=2 agents, chunks of 3: agent 0's episode starts at step 4,
    agent 1's at 0. Pieces: agent 0 [0..2] [3] [4..5], agent 1 [0..2] [3..5]; each padded."""
    starts = torch.zeros(6, 1, 2, dtype=torch.bool)
    starts[4, 0, 0] = starts[0, 0, 1] = True
    pieces = Pieces(starts, 3)
    x = torch.arange(6 * 2).reshape(6, 1, 2)  # the value t * 2 + agent
    rows = pieces.rows(x).reshape(-1, 3)
    valid = pieces.valid.reshape(-1, 3)
    got = [r[v].tolist() for r, v in zip(rows, valid, strict=True)]
    assert got == [[0, 2, 4], [6], [8, 10], [1, 3, 5], [7, 9, 11]]
    assert pieces.reset.tolist() == [False, False, True, True, False]
    states = torch.arange(6 * 2).reshape(6, 1, 2, 1, 1).float()
    assert pieces.first(states).flatten().tolist() == [0, 6, 8, 1, 7]


def test_the_truncation_bootstrap_uses_the_state_that_saw_the_episode() -> None:
    """CartPole cut at 5 steps: the bootstrap value of each truncated episode is the critic's
    value of its final observation from the state after the episode's 5 steps, not from a
    fresh state."""
    learner, cfg = learner_on("CartPole-v1", **{"env.max_episode_steps": 5,
                                                "algo.num_steps": 10})
    finals: list = []
    real = learner.bootstrap

    def keep(t: int, final_obs: np.ndarray, final_state: np.ndarray) -> None:
        finals.append((t, final_obs.copy(), final_state.copy()))
        real(t, final_obs, final_state)

    learner.bootstrap = keep  # type: ignore[method-assign]
    _, term, trunc, _ = roll(learner, cfg, seed=3)
    assert trunc[4].all() and not term[:5].any() and finals[0][0] == 4
    learner.rollout_values()
    agent, memory = learner.agent, learner.agent.critic_memory
    assert memory is not None
    obs, state = learner.inputs(finals[0][1], finals[0][2], None)
    seq_obs = torch.cat([learner.obs[:5], obs[None]])
    seq_state = torch.cat([learner.state[:5], state[None]])
    starts = torch.zeros(6, 2, 1, dtype=torch.bool)
    starts[0] = True
    values, _ = agent.value_sequence(agent.critic_input(seq_obs, seq_state),
                                     memory.initial(2, 1), starts)
    torch.testing.assert_close(learner.final_values[4], values[5])
    fresh, _ = agent.value_sequence(agent.critic_input(obs, state)[None], memory.initial(2, 1),
                                    starts[:1])
    assert not torch.allclose(learner.final_values[4], fresh[0])


def test_recurrent_config_errors_are_one_line() -> None:
    with pytest.raises(ConfigError, match=r"algo.chunk_length=7: must divide the rollout"):
        tiny_cartpole(**{"model.recurrent": "gru", "algo.chunk_length": 7})
    with pytest.raises(ConfigError, match=r"algo.num_minibatches=16: a recurrent policy"):
        tiny_cartpole(**{"model.recurrent": "gru", "algo.num_minibatches": 16,
                         "env.num_envs": 4, "algo.num_steps": 24, "algo.chunk_length": 12})
    with pytest.raises(ConfigError, match=r"algo.minibatch_by_step=true"):
        tiny_cartpole(**{"model.recurrent": "lstm", "algo.minibatch_by_step": True})
    # null (the presets that draw whole env steps) leaves a recurrent policy its sequences
    assert tiny_cartpole(**{"model.recurrent": "lstm", "algo.minibatch_by_step": None})
    with pytest.raises(ConfigError, match=r"model.recurrent='rnn': must be one of null, gru"):
        tiny_cartpole(**{"model.recurrent": "rnn"})


@pytest.mark.parametrize("env", ["simple_spread", "vmas_navigation"])
def test_a_preset_of_whole_step_minibatches_takes_a_recurrent_model(env: str) -> None:
    cfg = compose_cfg(["algo=mappo", f"env={env}", "model=gru"])
    assert cfg.algo.minibatch_by_step is None and cfg.model.recurrent == "gru"
    assert compose_cfg(["algo=mappo", f"env={env}"]).algo.minibatch_by_step is None


def test_rmappo_is_mappo_with_a_gru_on_chunks_of_10() -> None:
    cfg = compose_cfg(["algo=rmappo", "env=simple_spread"])
    mappo = compose_cfg(["algo=mappo", "env=simple_spread"])
    assert (cfg.model.recurrent, cfg.model.recurrent_hidden, cfg.algo.chunk_length) == (
        "gru", 64, 10)
    assert cfg.algo.critic == "global" and cfg.algo.name == "rmappo"
    for key in ("lr", "num_steps", "num_minibatches", "update_epochs", "ent_coef"):
        assert getattr(cfg.algo, key) == getattr(mappo.algo, key), key
    # the same env but for MAPPO's time column (rMAPPO's GRU was measured without it)
    assert not cfg.env.time_feature and mappo.env.time_feature
    assert cfg.env == dataclasses.replace(mappo.env, time_feature=False)
    assert cfg.total_timesteps == mappo.total_timesteps
    assert compose_cfg(["algo=rmappo", "env=simple_spread", "model=lstm"]).model.recurrent == (
        "lstm")


def test_cartpole_novel_hides_the_velocities() -> None:
    from ppo_cli.envs import make_env

    cfg = compose_cfg(["env=cartpole_novel"])
    assert cfg.model.recurrent == "lstm"
    env = make_env(cfg.env)
    plain = gym.make("CartPole-v1")
    obs = env.reset(seed=5)[0]
    full = plain.reset(seed=5)[0]
    np.testing.assert_array_equal(obs[0], full[[0, 2]])
    env.close()
    plain.close()


@pytest.mark.slow
def test_a_recurrent_policy_remembers_the_cue_an_mlp_cannot(tmp_path: Path) -> None:
    """CueEnv: the MLP's best is 0 on average (it cannot tell the cues apart at the last
    step); the GRU learns to answer the cue. Measured at 3072 env steps, seeds 0 / 1 / 2: the
    GRU 1.0 greedy on each (sampled 1.0 / 0.94 / 0.98), the MLP 0.22 / -0.22 / 0.22 (one
    answer for every cue: the share of one cue over the other in these 100 episodes)."""
    scores = {}
    for recurrent in ("gru", "null"):
        run = tmp_path / recurrent
        r = run_cli(["env=gym", f"env.id={CUE}", "env.num_envs=8", "algo.num_steps=16",
                     "algo.num_minibatches=2", "algo.lr=3e-3", "algo.ent_coef=0.01",
                     f"model.recurrent={recurrent}", "model.recurrent_hidden=16",
                     "total_timesteps=4096", "eval.every=0", "eval.final_episodes=100",
                     "seed=0", f"hydra.run.dir={run}"], cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        scores[recurrent] = json.loads((run / "summary.json").read_text())["final_eval"][
            "return_mean"]
    assert scores["gru"] >= 0.8, scores
    assert scores["null"] <= 0.3, scores


@pytest.mark.slow
def test_ppo_eval_and_a_resume_act_as_the_live_recurrent_run(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A recurrent run stopped mid-rollout (its states in flight) and resumed ends with the
    figures of the run never stopped; ppo-eval of its last.pt gives its final evaluation."""
    # 5-step episodes over 8-step rollouts: the stop leaves states in flight
    args = ["env=gym", f"env.id={CUE}", "+env.kwargs.length=5", "env.num_envs=4",
            "algo.num_steps=8",
            "algo.num_minibatches=2", "model.recurrent=lstm", "model.recurrent_hidden=8",
            "eval.every=2", "eval.episodes=4", "eval.final_episodes=10", "eval.best_episodes=6",
            "total_timesteps=256"]
    whole, split = tmp_path / "whole", tmp_path / "split"
    assert run_cli([*args, f"hydra.run.dir={whole}"], cwd=tmp_path).returncode == 0
    signal_at_step(monkeypatch, 140, signal.SIGINT)  # in iteration 5 (129 .. 160)
    assert run_cli([*args, f"hydra.run.dir={split}"], cwd=tmp_path).returncode == 130
    monkeypatch.undo()
    assert run_cli([f"resume={split}"], cwd=tmp_path).returncode == 0
    done, want = (json.loads((d / "summary.json").read_text()) for d in (split, whole))
    keys = ("final_eval", "final_eval_sampled", "best_eval", "best_final_eval", "evals")
    assert [done[k] for k in keys] == [want[k] for k in keys]
    # the same weights to the bit: every step after the resume saw the states it would have
    models = [torch.load(d / "checkpoints" / "last.pt", weights_only=False)["groups"]["agent"][
        "model"] for d in (split, whole)]
    for key, value in models[1].items():
        assert torch.equal(models[0][key], value), key
    r = run_tool("ppo-eval", [str(whole), "checkpoint=last", "episodes=10", "seed=0"],
                 cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    (path,) = (whole / "evals").glob("last_greedy_*.json")
    got = json.loads(path.read_text())["result"]["episode_return_sum"]
    final = want["final_eval"]
    assert (got["mean"], got["std"]) == pytest.approx((final["return_mean"], final["return_std"]))


def test_an_evaluation_copy_starts_each_episode_from_a_fresh_state() -> None:
    """GroupPolicy's memory: the copy told that its episode restarts acts as a new policy
    would, while the other copy keeps its state."""
    from ppo_cli.policy import GroupPolicy

    cfg = tiny_cartpole(**{"model.recurrent": "gru"})
    space = gym.spaces.Discrete(2)
    policy = GroupPolicy(Group("all", ("agent_0",), (0,)), 4, 4, space, cfg, torch.device("cpu"))
    fresh = GroupPolicy(Group("all", ("agent_0",), (0,)), 4, 4, space, cfg, torch.device("cpu"))
    fresh.agent.load_state_dict(policy.agent.state_dict())
    obs = np.random.default_rng(0).normal(size=(2, 1, 4)).astype(np.float32)
    policy.begin(2)
    policy.acting([0, 1])
    policy.act(obs, None, True)
    kept = policy.state.clone()  # type: ignore[union-attr]
    policy.restart([1])
    policy.act(obs, None, True)
    fresh.begin(1)
    fresh.act(obs[1:], None, True)
    torch.testing.assert_close(policy.state[1], fresh.state[0])  # type: ignore[index]
    assert not torch.allclose(policy.state[0], kept[0])  # type: ignore[index]
    assert not torch.allclose(policy.state[0], fresh.state[0])  # type: ignore[index]


class Recorder:
    """A policy with memory that records what the player of its episodes tells it."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, object]] = []

    def __call__(self, obs: np.ndarray, masks: np.ndarray | None) -> list[np.ndarray]:
        self.calls.append(("act", len(obs)))
        return [np.zeros(len(obs), dtype=np.int64)]

    def begin(self, copies: int) -> None:
        self.calls.append(("begin", copies))

    def restart(self, copies: list[int]) -> None:
        self.calls.append(("restart", list(copies)))

    def acting(self, copies: list[int]) -> None:
        self.calls.append(("acting", list(copies)))


def test_evaluate_tells_a_policy_with_memory_where_each_episode_starts() -> None:
    """Two copies, three 3-step episodes: copy 0 plays episodes 0 and 2, copy 1 episode 1.
    Each acting() names the copies of the next call; copy 0 restarts when episode 2 begins."""
    from ppo_cli.envs import make_env
    from ppo_cli.evaluate import evaluate

    cfg = tiny_cartpole(**{"env.id": CUE, "env.kwargs": {"length": 3}})
    envs = [make_env(cfg.env) for _ in range(2)]
    policy = Recorder()
    evaluate(policy, envs, episodes=3, seed=0)
    calls = policy.calls
    assert calls[0] == ("begin", 2)
    steps = [calls[i - 1][1] for i, c in enumerate(calls) if c[0] == "act"]
    assert steps == [[0, 1]] * 3 + [[0]] * 3
    assert [c for c in calls if c[0] == "restart"] == [("restart", [0])]
    assert calls.index(("restart", [0])) < calls.index(("acting", [0]))


def test_actor_critic_without_memory_has_no_recurrent_parameters() -> None:
    space = gym.spaces.Discrete(2)
    mlp = ActorCritic(3, 3, 1, space, ModelConfig())
    gru = ActorCritic(3, 3, 1, space, ModelConfig(recurrent="gru", recurrent_hidden=16))
    assert not mlp.recurrent and gru.recurrent
    n = sum(p.numel() for p in gru.parameters()) - sum(p.numel() for p in mlp.parameters())
    # two GRUs of 64 -> 16 minus the head and value layer's narrower inputs
    assert n == 2 * (3 * 16 * (64 + 16) + 6 * 16) - (64 - 16) * 2 - (64 - 16)


@pytest.mark.slow
def test_recurrent_runs_on_each_family_and_records_a_video(tmp_path: Path) -> None:
    """A few iterations of each family with a recurrent policy: Gymnasium (env=cartpole_novel,
    then ppo-eval with a video), PettingZoo (algo=rmappo on simple_spread, agents with their
    own states), VMAS (batched copies on torch tensors, continuous actions with the bounds
    loss)."""
    from tests.test_eval import assert_real_video

    runs = {
        "gym": ["env=cartpole_novel", "total_timesteps=512", "env.num_envs=4"],
        "mpe": ["algo=rmappo", "env=simple_spread", "total_timesteps=800", "env.num_envs=2",
                "algo.num_steps=40", "algo.num_minibatches=2"],
        "vmas": ["algo=mappo", "env=vmas", "env.id=navigation", "env.max_episode_steps=20",
                 "env.num_envs=8", "algo.num_steps=20", "total_timesteps=480",
                 "model=lstm", "algo.minibatch_by_step=false", "+env.kwargs.n_agents=2",
                 "env.kwargs.continuous_actions=true", "algo.bounds_coef=0.01"],
    }
    for name, args in runs.items():
        run = tmp_path / name
        r = run_cli([*args, "eval.every=2", "eval.episodes=2", "eval.final_episodes=3",
                     "eval.best_episodes=3", f"hydra.run.dir={run}"], cwd=tmp_path)
        assert r.returncode == 0, (name, r.stderr)
        summary = json.loads((run / "summary.json").read_text())
        assert summary["final_eval"]["episodes"] == 3, name
    gym_run = tmp_path / "gym"
    r = run_tool("ppo-eval", [str(gym_run), "episodes=2", "video=true", "video.episodes=1"],
                 cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    (video,) = (gym_run / "videos").glob("*")
    assert_real_video(video)


@pytest.mark.parametrize("kind", ["gru", "lstm"])
def test_the_recurrent_layer_starts_orthogonal_with_zero_biases(kind: str) -> None:
    """CleanRL's ppo_atari_lstm and the official MAPPO code: orthogonal weights of gain 1
    (every gate's block together), zero biases."""
    memory = Memory(kind, 6, 8)
    for name, param in memory.rnn.named_parameters():
        if "bias" in name:
            assert torch.count_nonzero(param) == 0, name
        else:  # [gates * H, in]: orthonormal columns
            torch.testing.assert_close(param.T @ param, torch.eye(param.shape[1]),
                                       atol=1e-5, rtol=0)


def test_an_unknown_recurrent_layer_is_named() -> None:
    with pytest.raises(ValueError, match="model.recurrent='rnn': must be gru or lstm"):
        Memory("rnn", 6, 8)


def test_a_recurrent_actor_critic_splits_its_parameters_and_masks_its_sequences() -> None:
    """The actor's and the critic's parameters (each recurrent layer with its own side: the
    gradient clip groups) cover the network once; a sequence's distributions take the action
    mask and its values are ``[L, rows]``."""
    torch.manual_seed(0)
    net = ActorCritic(3, 5, 1, gym.spaces.Discrete(4),
                      ModelConfig(recurrent="gru", recurrent_hidden=8), critic="global")
    actor, critic = net.actor_parameters(), net.critic_parameters()
    assert net.actor_memory is not None and net.critic_memory is not None
    assert {id(p) for p in net.actor_memory.parameters()} <= {id(p) for p in actor}
    assert {id(p) for p in net.critic_memory.parameters()} <= {id(p) for p in critic}
    assert sorted(map(id, actor + critic)) == sorted(map(id, net.parameters()))
    L, N = 6, 2
    starts = torch.zeros(L, N, dtype=torch.bool)
    mask = torch.ones(L, N, 4, dtype=torch.bool)
    mask[..., 1] = False
    dist, _ = net.dist_sequence(torch.randn(L, N, 3), net.actor_memory.initial(N), starts, mask)
    assert torch.all(dist.probs[..., 1] == 0) and torch.all(dist.probs[..., 0] > 0)
    values, _ = net.value_sequence(torch.randn(L, N, 5), net.critic_memory.initial(N), starts)
    assert values.shape == (L, N)


def test_the_recurrent_layer_takes_the_last_hidden_layers_width() -> None:
    """The memory sits between the body's last hidden layer and the head, whatever the body's
    depth and widths."""
    net = ActorCritic(3, 3, 1, gym.spaces.Discrete(2),
                      ModelConfig(recurrent="lstm", recurrent_hidden=8,
                                  actor_hidden=[32, 24, 16], critic_hidden=[20, 12, 10]))
    assert net.actor_memory is not None and net.critic_memory is not None
    assert net.actor_memory.rnn.input_size == 16 and net.critic_memory.rnn.input_size == 10
    dist, _ = net.dist_sequence(torch.randn(4, 2, 3), net.actor_memory.initial(2),
                                torch.zeros(4, 2, dtype=torch.bool))
    assert dist.sample().shape == (4, 2)


@pytest.mark.parametrize("critic", ["local", "global"])
def test_a_recurrent_layer_first_reads_the_input_and_the_bodies_read_its_outputs(
        critic: str) -> None:
    """model.recurrent_first (Stable-Baselines3's RecurrentPPO layout): the recurrent layer
    of the actor reads the observation (with the agent ids), the critic's the state, and
    each body and head read the layer's outputs: a sequence's logits and values equal body
    and head applied to the step-by-step cell over the inputs, resets included."""
    torch.manual_seed(0)
    net = ActorCritic(3, 5, 2, gym.spaces.Discrete(4),
                      ModelConfig(recurrent="lstm", recurrent_hidden=8, recurrent_first=True,
                                  actor_hidden=[16, 12], critic_hidden=[10]),
                      critic=critic, agent_id=True)
    assert net.actor_memory is not None and net.critic_memory is not None
    state_in = 5 if critic == "global" else 3
    assert net.actor_memory.rnn.input_size == 3 + 2
    assert net.critic_memory.rnn.input_size == state_in + 2
    L, E = 7, 3
    obs, state = torch.randn(L, E, 2, 3), torch.randn(L, E, 5)
    starts = torch.zeros(L, E, 2, dtype=torch.bool)
    starts[3, 1, 0] = starts[5, 2, 1] = True
    h0 = torch.randn(E, 2, 2, 8)
    actor_in, critic_in = net.actor_input(obs), net.critic_input(obs, state)
    dist, _ = net.dist_sequence(actor_in, h0, starts)
    values, _ = net.value_sequence(critic_in, h0, starts)
    flat = (L, E * 2, -1)
    y = reference(net.actor_memory, actor_in.reshape(flat), h0.reshape(E * 2, 2, 8),
                  starts.reshape(L, E * 2))
    want = net.head.logits(net.actor_body(y)).reshape(L, E, 2, 4)
    torch.testing.assert_close(dist.logits, torch.log_softmax(want, -1))
    y = reference(net.critic_memory, critic_in.reshape(flat), h0.reshape(E * 2, 2, 8),
                  starts.reshape(L, E * 2))
    torch.testing.assert_close(values, net.critic[1](net.critic[0](y)).reshape(L, E, 2))
    # the bodies read the layer's width, the head and the value layer the bodies' last
    assert net.actor_body[0].in_features == net.critic[0][0].in_features == 8
    assert net.head.logits.in_features == 12 and net.critic[1].in_features == 10


def test_a_recurrent_layer_first_is_refused_with_a_cnn_in_one_line() -> None:
    space = gym.spaces.Box(0, 255, (3, 12, 12), np.uint8)
    with pytest.raises(ConfigError, match=r"^model.recurrent_first=true: not with a CNN"):
        ActorCritic(space.shape[0] * 144, 1, 1, gym.spaces.Discrete(2),
                    ModelConfig(recurrent="gru", recurrent_first=True, encoder="cnn"),
                    obs_space=space)


def test_the_bounds_loss_on_sequences_reads_each_rows_own_mean() -> None:
    """A recurrent Gaussian policy on Pendulum (actions in [-2, 2]) with 5-step episodes, so
    that chunks of 8 cut them, its means pushed past the upper bound and a std of e^-12, so
    that each stored action is its row's mean: the bounds loss's per-row excess from the
    update's sequences equals the one computed from the row's own stored action."""
    from ppo_cli.update import Batch

    learner, cfg = learner_on("Pendulum-v1", **{"algo.chunk_length": 8, "algo.num_steps": 16,
                                                "env.max_episode_steps": 5,
                                                "model.log_std_init": -12.0,
                                                "algo.bounds_coef": 1.0})
    head = learner.policy.agent.head
    with torch.no_grad():
        head.mean.bias.fill_(3.0)
    roll(learner, cfg)
    seen: list[tuple[torch.Tensor, torch.Tensor]] = []

    def watch(batch: Batch, agent: ActorCritic, steps: torch.Tensor | None,
              idx: torch.Tensor | None, out: tuple[torch.Tensor, ...]) -> None:
        if not seen:
            rows = slice(None) if idx is None else idx
            real_rows = batch.mask[rows] > 0
            mine = (batch.actions[rows] - 2.0).clamp(min=0).square().sum(-1)
            assert out[2] is not None
            seen.append((out[2].detach()[real_rows], mine[real_rows]))

    update_watching(learner, watch)
    ((excess, mine),) = seen
    assert excess.numel() > 0 and (mine > 0.5).all()  # every mean past the bound
    torch.testing.assert_close(excess, mine, rtol=1e-3, atol=1e-3)


def test_an_agent_present_again_after_a_step_absent_starts_its_state_anew_in_evaluation(
        ) -> None:
    """As in training: evaluate() tells the memory which agents of a copy are back after a
    step absent, and the policy starts their state anew there, the others' kept."""
    from ppo_cli.envs.types import Step
    from ppo_cli.evaluate import evaluate
    from ppo_cli.policy import GroupPolicy

    class Blinking:  # agent b is absent after the first step and back after the second
        agents, obs_dim, has_action_mask, action_mask = ["a", "b"], 4, False, None

        def reset(self, seed: int | None = None) -> tuple:
            self.t = 0
            return np.ones((2, 4), np.float32), np.ones(8, np.float32), np.ones(2, bool)

        def step(self, actions: list) -> Step:
            self.t += 1
            alive = np.array([True, self.t != 1])
            zeros = np.zeros(2, bool)
            return Step(np.full((2, 4), self.t, np.float32), np.ones(8, np.float32), alive,
                        np.zeros(2, np.float32), zeros, zeros, done=self.t == 3)

    class Told(Recorder):
        def back(self, copy: int, agents: np.ndarray) -> None:
            self.calls.append(("back", (copy, agents.tolist())))

    told = Told()
    evaluate(told, [Blinking()], episodes=1, seed=0)
    assert [c for c in told.calls if c[0] == "back"] == [("back", (0, [False, True]))]

    cfg = tiny_cartpole(**{"model.recurrent": "gru"})
    space = gym.spaces.Discrete(2)
    policy = GroupPolicy(Group("ab", ("a", "b"), (0, 1)), 4, 8, space, cfg, torch.device("cpu"))
    obs = np.random.default_rng(0).normal(size=(1, 2, 4)).astype(np.float32)
    policy.begin(1)
    policy.acting([0])
    policy.act(obs, None, True)
    once = policy.state.clone()  # type: ignore[union-attr]
    policy.back(0, np.array([False, True]))
    policy.act(obs, None, True)
    state = policy.state  # type: ignore[union-attr]
    torch.testing.assert_close(state[0, 1], once[0, 1])  # b: from a fresh state, as at first
    assert not torch.allclose(state[0, 0], once[0, 0])  # a: carried on
