"""What the core promises that mutation testing found unguarded: the statistics and values of
absent agents and normalized critics, GAE at every kind of episode end, network shapes and
state, the vector envs' array contract and the subprocess worker's protocol."""

from __future__ import annotations

import copy
import multiprocessing as mp
import threading
from typing import Any

import numpy as np
import pytest
import torch
from gymnasium import spaces

import ppo_cli.learner as learner_module
from ppo_cli.advantages import compute_gae
from ppo_cli.config import EnvConfig, ModelConfig, TrainConfig, validate
from ppo_cli.envs import make_env, make_vector_env
from ppo_cli.envs.types import Step
from ppo_cli.envs.vector import _ERROR, SyncVectorEnv, _worker
from ppo_cli.groups import Group
from ppo_cli.learner import GroupLearner
from ppo_cli.networks import ActorCritic

T, E, A, D = 5, 2, 3, 4


def learner(**algo: Any) -> GroupLearner:
    cfg = TrainConfig()
    cfg.env.num_envs, cfg.algo.num_steps, cfg.algo.num_minibatches = E, T, 1
    for key, value in algo.items():
        setattr(cfg.algo, key, value)
    validate(cfg)
    torch.manual_seed(0)
    group = Group("agent", tuple(f"agent_{i}" for i in range(A)), tuple(range(A)))
    return GroupLearner(group, D, A * D, spaces.Discrete(3), False, cfg, torch.device("cpu"))


@pytest.mark.slow
def test_observation_statistics_leave_out_absent_agents() -> None:
    g = learner(norm_obs=True)
    obs = np.ones((E, A, D), np.float32)
    alive = np.ones((E, A), bool)
    obs[0, 2], alive[0, 2] = 1e3, False  # an absent agent's row: whatever the adapter left
    g.receive(obs, obs.reshape(E, -1), alive, None)
    assert g.obs_norm is not None
    # the prior count of 1e-4 at mean 0 pulls the mean down by 2e-5; 1e3 rows would by 200
    torch.testing.assert_close(g.obs_norm.obs_rms.mean, torch.ones(D, dtype=torch.float64),
                               rtol=0, atol=1e-4)
    assert g.obs_norm.obs_rms.count == pytest.approx(5 + 1e-4)  # 5 present rows


def rollout(g: GroupLearner, seed: int = 1) -> None:
    rng = np.random.default_rng(seed)
    for t in range(T + 1):
        obs = rng.normal(size=(E, A, D)).astype(np.float32)
        g.receive(obs, obs.reshape(E, -1), np.ones((E, A), bool), None)
        if t < T:
            g.act(t)
    g.rollout_values()  # what update() computes first; tests read the values before it


def captured_batch(g: GroupLearner, monkeypatch, *flags: np.ndarray) -> Any:
    seen = {}

    def fake_update(agent, optimizer, batch, *args):
        seen["batch"] = copy.deepcopy(batch)
        return {"epochs": 0}

    monkeypatch.setattr(learner_module, "ppo_update", fake_update)
    g.update(*flags, lr=1e-3, clip_coef=0.2, generator=torch.Generator().manual_seed(0))
    return seen["batch"]


def test_values_and_gae_are_in_return_units_under_value_normalization(monkeypatch) -> None:
    """With value normalization the critic outputs normalized values; what GAE reads (the
    stored values and the last value it bootstraps from) is in return units."""
    g = learner(value_norm=True, critic="global", gamma=0.9, gae_lambda=0.8)
    assert g.value_norm is not None
    g.value_norm.load_state_dict({"mean": torch.tensor(10.0, dtype=torch.float64),
                                  "var": torch.tensor(9.0, dtype=torch.float64),
                                  "count": 1e6})
    rollout(g)
    with torch.no_grad():
        raw = g.agent.value(g.agent.critic_input(g.obs, g.state))
    torch.testing.assert_close(g.values, 10.0 + 3.0 * raw)
    rng = np.random.default_rng(2)
    rewards = rng.normal(size=(T, E, A)).astype(np.float32)
    term = np.zeros((T, E, A), bool)
    trunc = np.zeros((T, E, A), bool)
    done = np.zeros((T, E), bool)
    with torch.no_grad():
        last = 10.0 + 3.0 * g.agent.value(g.agent.critic_input(g.next_obs, g.next_state))
    want, _ = compute_gae(torch.as_tensor(rewards), g.values.clone(),
                          torch.cat([g.values[1:], last[None]]), torch.as_tensor(term),
                          torch.as_tensor(term), 0.9, 0.8)
    batch = captured_batch(g, monkeypatch, rewards, term, trunc, done)
    torch.testing.assert_close(batch.advantages, want.reshape(-1))


def test_clipped_value_loss_sees_old_values_and_targets_in_the_same_normalization(
        monkeypatch) -> None:
    """Under value normalization the old values that value clipping is centred on are
    normalized with the statistics the targets use (after this rollout's update), not the
    ones the critic had when it made them: otherwise the clip window sits beside the target."""
    g = learner(value_norm=True, clip_vloss=True, critic="global")
    assert g.value_norm is not None
    g.value_norm.load_state_dict({"mean": torch.tensor(0.0, dtype=torch.float64),
                                  "var": torch.tensor(1.0, dtype=torch.float64),
                                  "count": 10.0})
    rollout(g)
    stored = g.values.clone()  # in return units
    rng = np.random.default_rng(3)
    rewards = (rng.normal(size=(T, E, A)) * 5 + 20).astype(np.float32)  # moves the statistics
    flags = (np.zeros((T, E, A), bool), np.zeros((T, E, A), bool), np.zeros((T, E), bool))
    batch = captured_batch(g, monkeypatch, rewards, *flags)
    mean, std = g.value_norm.mean.float(), g.value_norm.var.float().sqrt()
    assert abs(float(mean)) > 1.0  # the update did move the statistics
    torch.testing.assert_close(batch.values * std + mean, stored.reshape(-1))


def test_gae_stops_at_an_episode_end_that_no_agent_flag_marks(monkeypatch) -> None:
    """``done`` alone (the env's episode is over) ends every agent's trajectory."""
    g = learner(gamma=0.9, gae_lambda=0.8)
    rollout(g)
    rewards = np.ones((T, E, A), np.float32)
    term = np.zeros((T, E, A), bool)
    trunc = np.zeros((T, E, A), bool)
    done = np.zeros((T, E), bool)
    done[2, 0] = True
    ends = torch.zeros(T, E, A, dtype=torch.bool)
    ends[2, 0] = True
    with torch.no_grad():
        last = g.agent.value(g.agent.critic_input(g.next_obs, g.next_state))
    want, _ = compute_gae(torch.as_tensor(rewards), g.values.clone(),
                          torch.cat([g.values[1:], last[None]]), torch.as_tensor(term), ends,
                          0.9, 0.8)
    batch = captured_batch(g, monkeypatch, rewards, term, trunc, done)
    torch.testing.assert_close(batch.advantages, want.reshape(-1))


def test_a_state_without_normalizers_leaves_the_learners_fresh() -> None:
    g = learner(value_norm=True, norm_obs=True)
    data = learner().state_dict()  # saved without normalization: value_norm / obs_norm None
    assert data["value_norm"] is None and data["obs_norm"] is None
    g.load_state_dict(data)
    assert g.value_norm is not None and g.value_norm.count == pytest.approx(1e-4)
    assert data["agents"] == ["agent_0", "agent_1", "agent_2"]


def test_hidden_layers_of_different_sizes() -> None:
    model = ModelConfig(actor_hidden=[32, 16, 8], critic_hidden=[24, 12, 6])
    agent = ActorCritic(D, A * D, A, spaces.Discrete(3), model, critic="global")
    obs, state = torch.randn(7, A, D), torch.randn(7, A * D)
    assert agent.dist(agent.actor_input(obs)).probs.shape == (7, A, 3)
    assert agent.value(agent.critic_input(obs, state)).shape == (7, A)
    with pytest.raises(ValueError, match="critic='central': must be local or global"):
        ActorCritic(D, D, A, spaces.Discrete(3), ModelConfig(), critic="central")
    assert not ActorCritic(D, D, A, spaces.Discrete(3), ModelConfig()).global_critic


def test_value_head_gain_one_and_no_buffers_in_the_state() -> None:
    """The value output layer is orthogonal with gain 1 (a 1 x H orthogonal row has norm 1);
    the state dict holds learned weights only, not the agent-id one-hot table."""
    agent = ActorCritic(D, D, A, spaces.Discrete(3), ModelConfig(), agent_id=True)
    out = agent.critic[-1]
    assert torch.linalg.vector_norm(out.weight).item() == pytest.approx(1.0, abs=1e-5)
    assert "eye" not in agent.state_dict()
    other = ActorCritic(D, D, A, spaces.Discrete(3), ModelConfig(), agent_id=True)
    other.load_state_dict(agent.state_dict())


# --- vector envs -----------------------------------------------------------------------------

def test_sync_vector_env_arrays_have_the_documented_dtypes() -> None:
    cfg = EnvConfig(family="pettingzoo", id="tests.envs_for_tests:parallel_env",
                    kwargs={"max_steps": 3}, num_envs=2)
    envs = make_vector_env(cfg)
    obs, state, alive = envs.reset([0, 1])
    assert (obs.dtype, state.dtype, alive.dtype) == (np.float32, np.float32, np.bool_)
    episodes = []
    for _ in range(3):
        step = envs.step([np.ones(2, dtype=np.int64)] * 3)
        episodes += step.episodes
        for name, dtype in (("reward", np.float32), ("alive", np.bool_),
                            ("terminated", np.bool_), ("truncated", np.bool_),
                            ("done", np.bool_), ("obs", np.float32)):
            assert getattr(step, name).dtype == dtype, name
    assert episodes and all(type(e.length) is int for e in episodes)
    assert all(e.length == 3 for e in episodes)
    envs.close()


class _FinalStateEnv:
    """One agent truncated while the episode goes on: its final state differs from the
    state of the next observation."""

    agents = ["a"]
    obs_dim, obs_dims, state_dim = 1, [1], 2
    observation_spaces = {"a": spaces.Box(-1, 1, (1,))}
    action_spaces = {"a": spaces.Discrete(2)}
    has_env_state, has_action_mask, action_mask = True, False, None

    def reset(self, seed: int | None = None):
        return np.zeros((1, 1), np.float32), np.zeros(2, np.float32), np.ones(1, bool)

    def step(self, actions):
        return Step(obs=np.zeros((1, 1), np.float32), state=np.full(2, 1.0, np.float32),
                    alive=np.zeros(1, bool), reward=np.zeros(1, np.float32),
                    terminated=np.zeros(1, bool), truncated=np.ones(1, bool), done=False,
                    final_obs=np.full((1, 1), 0.5, np.float32),
                    final_state=np.full(2, 7.0, np.float32))

    def render(self) -> None:
        return None

    def close(self) -> None:
        pass


def test_final_state_of_an_agent_truncated_mid_episode() -> None:
    envs = SyncVectorEnv([_FinalStateEnv()])
    envs.reset([0])
    step = envs.step([np.zeros(1, dtype=np.int64)])
    assert step.final_state[0].tolist() == [7.0, 7.0] and step.state[0].tolist() == [1.0, 1.0]
    assert step.final_obs[0, 0, 0] == 0.5


@pytest.mark.slow
def test_subprocess_env_count_and_clean_shutdown() -> None:
    cfg = EnvConfig(id="CartPole-v1", num_envs=3, vectorization="subprocess", num_workers=2)
    envs = make_vector_env(cfg)
    assert envs.num_envs == 3
    procs = envs._procs  # type: ignore[attr-defined]
    # daemon workers: a trainer that dies without close() leaves no worker behind
    assert len(procs) == 2 and all(p.daemon for p in procs)
    envs.reset([0, 1, 2])
    envs.close()
    assert [p.exitcode for p in procs] == [0, 0]


@pytest.mark.slow
def test_subprocess_workers_default_to_one_per_core() -> None:
    import os

    cfg = EnvConfig(id="CartPole-v1", num_envs=8, vectorization="subprocess")
    envs = make_vector_env(cfg)
    try:
        assert len(envs._procs) == min(8, os.cpu_count() or 1)  # type: ignore[attr-defined]
    finally:
        envs.close()


def _make_cartpole():
    return make_env(EnvConfig(id="CartPole-v1"))


def test_worker_protocol_in_process() -> None:
    """The worker loop, run in a thread: its handshake, reset and step answers (those of a
    SyncVectorEnv over the same copies), an error sent back, and close."""
    parent, child = mp.Pipe()
    thread = threading.Thread(target=_worker, args=(child, _make_cartpole, 2), daemon=True)
    thread.start()

    def answer() -> Any:
        assert parent.poll(30), "the worker did not answer"
        return parent.recv()

    agents, obs_dim, obs_dims, state_dim, state, obs_spaces, act_spaces, masked = answer()
    assert (agents, obs_dim, obs_dims, state_dim, state, masked) == (
        ["agent_0"], 4, [4], 4, None, False)
    assert act_spaces == {"agent_0": spaces.Discrete(2)}
    assert obs_spaces["agent_0"].shape == (4,)
    ref = SyncVectorEnv([_make_cartpole(), _make_cartpole()])
    parent.send(("reset", [3, 4]))
    (obs, state, alive), mask = answer()
    want = ref.reset([3, 4])
    np.testing.assert_array_equal(obs, want[0])
    np.testing.assert_array_equal(state, want[1])
    assert mask is None and alive.all()
    actions = [np.array([0, 1])]
    for _ in range(30):  # across an episode end of both copies
        parent.send(("step", actions))
        got, _ = answer()
        exp = ref.step(actions)
        for name in ("obs", "reward", "terminated", "truncated", "done", "final_obs"):
            np.testing.assert_array_equal(getattr(got, name), getattr(exp, name), name)
        assert [e.length for e in got.episodes] == [e.length for e in exp.episodes]
    parent.send(("step", [np.array([0])]))  # one action for two copies: the env raises
    marker, (line, tb) = answer()
    assert marker == _ERROR and "Error" in line.split(":")[0] and "Traceback" in tb
    parent.send(("resets", [0, 1]))
    marker, (line, _) = answer()
    assert marker == _ERROR and line == "ValueError: unknown worker command 'resets'"
    parent.send(("close", None))
    thread.join(timeout=10)
    assert not thread.is_alive()
    with pytest.raises(EOFError):
        parent.recv()
