"""The PettingZoo adapter: arrays vs a direct rollout, global state, agents that leave."""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from mpe2 import simple_spread_v4
from pettingzoo.utils.conversions import aec_to_parallel_wrapper

from ppo_cli import learner as learner_module
from ppo_cli.config import EnvConfig
from ppo_cli.envs import make_env, make_vector_env
from ppo_cli.envs.spaces import sample_action
from ppo_cli.errors import ConfigError
from ppo_cli.networks import ActorCritic
from ppo_cli.train import train
from ppo_cli.update import Batch
from tests.conftest import run_cli

SPREAD = EnvConfig(name="simple_spread", family="pettingzoo", id="mpe2.simple_spread_v4",
                   kwargs={"N": 3, "max_cycles": 25, "continuous_actions": False})
LEAVING = EnvConfig(name="leaving", family="pettingzoo", id="tests.envs_for_tests",
                    kwargs={"max_steps": 5})


def test_arrays_match_direct_pettingzoo_rollout() -> None:
    env = make_env(SPREAD)
    direct = simple_spread_v4.parallel_env(N=3, max_cycles=25, continuous_actions=False)
    obs, state, alive = env.reset(seed=3)
    ref, _ = direct.reset(seed=3)
    agents = direct.possible_agents
    assert env.agents == agents
    assert np.array_equal(obs, np.stack([ref[a] for a in agents]))
    assert np.array_equal(state, direct.state()) and alive.all()
    rng = np.random.default_rng(0)
    for _ in range(25):
        actions = rng.integers(0, 5, size=3)
        s = env.step(actions)
        ref, rew, term, trunc, _ = direct.step({a: int(actions[i]) for i, a in enumerate(agents)})
        seen = s.obs if s.final_obs is None else s.final_obs  # the last step: all truncated
        assert np.array_equal(seen, np.stack([ref[a] for a in agents]))
        assert np.allclose(s.reward, [rew[a] for a in agents])
        assert np.array_equal(s.state, direct.state())
        assert s.truncated.tolist() == [trunc[a] for a in agents]
        assert not s.terminated.any()
    assert s.done and s.truncated.all() and not direct.agents


def test_global_state_sources() -> None:
    env_state = make_env(SPREAD)
    assert env_state.has_env_state and env_state.state_dim == 54
    concat = make_env(EnvConfig(**{**SPREAD.__dict__, "state": "concat"}))
    obs, state, _ = concat.reset(seed=0)
    assert np.array_equal(state, obs.reshape(-1))
    leaving = make_env(LEAVING)  # no state(): auto falls back to the concatenation
    obs, state, _ = leaving.reset(seed=0)
    assert not leaving.has_env_state and np.array_equal(state, obs.reshape(-1))
    with pytest.raises(ConfigError, match="env.state='env'"):
        make_env(EnvConfig(**{**LEAVING.__dict__, "state": "env"}))
    # classic's rps_v2 keeps its game state in a dict attribute named state, which hides the
    # method: auto takes the concatenation there too, rather than failing to build the env
    rps = make_env(EnvConfig(family="pettingzoo", id="pettingzoo.classic.rps_v2"))
    obs, state, _ = rps.reset(seed=0)
    assert not rps.has_env_state and np.array_equal(state, obs.reshape(-1))
    with pytest.raises(ConfigError) as e:  # env.state=env says why
        make_env(EnvConfig(family="pettingzoo", id="pettingzoo.classic.rps_v2", state="env"))
    assert "has no state() (TypeError: 'dict' object is not callable)" in str(e.value)


def test_agents_that_leave_are_masked() -> None:
    env = make_env(LEAVING)
    obs, _, alive = env.reset(seed=0)
    assert alive.tolist() == [True, True, True]
    s1 = env.step(np.zeros(3, dtype=np.int64))
    assert s1.alive.tolist() == [True, True, True] and not s1.done
    s2 = env.step(np.zeros(3, dtype=np.int64))
    assert s2.terminated.tolist() == [True, False, False]
    assert s2.alive.tolist() == [False, True, True]
    assert np.all(s2.obs[0] == 0.0)
    s3 = env.step(np.zeros(3, dtype=np.int64))
    assert s3.reward[0] == 0.0 and not s3.terminated[0]
    env.step(np.zeros(3, dtype=np.int64))
    s5 = env.step(np.zeros(3, dtype=np.int64))
    # walker_1 terminated at 4; walker_2 is truncated at 5 and bootstraps from its last obs
    assert s5.done and s5.truncated.tolist() == [False, False, True]
    assert not s5.obs.any() and s5.final_obs is not None
    assert s5.final_obs[2].any() and not s5.final_obs[:2].any()
    assert s5.final_state is not None and np.array_equal(s5.final_state, s5.final_obs.reshape(-1))


def test_vector_episode_stats_with_leaving_agents() -> None:
    venv = make_vector_env(LEAVING, num_envs=2)
    venv.reset([0, 1])
    episodes = []
    for _ in range(5):
        episodes += venv.step([np.ones(2, dtype=np.int64)] * 3).episodes
    assert [e.length for e in episodes] == [5, 5]
    for e in episodes:
        assert e.return_mean == pytest.approx(e.return_sum / 3)


@pytest.mark.slow
def test_training_with_leaving_agents_runs_and_masks(tmp_path: Path, tiny,
                                                    monkeypatch) -> None:
    """Death masking: the rows of agents that have left are zero observations and are masked
    out of the update, so whatever they hold does not change it."""
    seen: list[tuple[ActorCritic, torch.optim.Optimizer, Batch]] = []
    original = learner_module.ppo_update

    def ppo_update(agent, optimizer, batch, algo, clip_coef, generator, check=None,
                   world=None, loss_fn=None):
        if not seen:  # the state before the first update, to replay it below (the batch's
            # tensors are views of the rollout storage, which later rollouts overwrite)
            seen.append((copy.deepcopy(agent), copy.deepcopy(optimizer), copy.deepcopy(batch)))
        return original(agent, optimizer, batch, algo, clip_coef, generator)

    monkeypatch.setattr(learner_module, "ppo_update", ppo_update)
    cfg = tiny(**{"env": LEAVING, "algo.critic": "global", "algo.value_norm": True})
    summary = train(cfg, tmp_path / "run")
    assert summary["agents"] == ["walker_0", "walker_1", "walker_2"]
    # walker_i is present for the first 2, 4, 5 steps of each 5-step episode; episodes start
    # together, so step t of the first rollout is step t % 5 of an episode
    T, E = cfg.algo.num_steps, cfg.env.num_envs
    position = np.arange(T)[:, None, None] % 5
    present = np.broadcast_to(position < np.array([2, 4, 5]), (T, E, 3))
    agent, optimizer, batch = seen[0]
    assert np.array_equal(batch.mask.numpy().reshape(T, E, 3), present.astype(np.float32))
    obs = batch.actor_in.numpy().reshape(T, E, 3, -1)
    assert not obs[~present].any() and obs[present][:, 0].all()  # zeros; live: the sign +-1
    # the update ignores the masked rows: replace everything they hold, get the same weights
    rng = np.random.default_rng(0)
    gone = torch.as_tensor(~present.reshape(-1))

    def scramble(x: torch.Tensor) -> torch.Tensor:
        x = x.clone()
        x[gone] = torch.as_tensor(rng.normal(0, 3, size=x[gone].shape), dtype=x.dtype)
        return x

    # a global critic reads one state row per step, which present agents share (critic_shared)
    rows = ("actor_in", "logprobs", "advantages", "returns", "values") + (
        ("critic_in",) if batch.critic_shared == 1 else ())
    noisy = Batch(**{**batch.__dict__, **{k: scramble(getattr(batch, k)) for k in rows}})
    noisy.actions = batch.actions.clone()
    noisy.actions[gone] = 1 - noisy.actions[gone]
    results = []
    for b in (batch, noisy):
        a, opt = copy.deepcopy(agent), copy.deepcopy(optimizer)
        opt.param_groups[0]["params"] = list(a.parameters())
        original(a, opt, b, cfg.algo, cfg.algo.clip_coef, torch.Generator().manual_seed(0))
        results.append(a.state_dict())
    assert all(torch.allclose(results[0][k], results[1][k], atol=1e-6) for k in results[0])
    assert not torch.equal(results[0]["actor_body.0.weight"], agent.actor_body[0].weight)
    # only present agents are rewarded (1 per step for the right sign): at most 2 + 4 + 5;
    # random 6.0 / 7.0 / 6.3 on seeds 1-3, the trained greedy policy 11.0 on each
    assert summary["random_policy"]["return_mean"] < 8.0
    assert summary["final_eval"]["return_mean"] == 11.0


@pytest.mark.slow
def test_subprocess_action_masks_match_sync() -> None:
    """The masks a subprocess vector env hands on are its copies' own: those of sync copies
    with the same seeds, also after an episode ends and the copy resets."""
    masked = EnvConfig(name="masked", family="pettingzoo", id="tests.envs_for_tests:masked_choice")
    sync = make_vector_env(masked, num_envs=3)
    sub = make_vector_env(EnvConfig(**{**masked.__dict__, "vectorization": "subprocess",
                                       "num_workers": 2}), num_envs=3)
    try:
        for venv in (sync, sub):
            obs, _, _ = venv.reset([4, 5, 6])
            assert venv.action_mask is not None
            assert np.array_equal(venv.action_mask, obs.astype(bool))  # the env shows its mask
        rng = np.random.default_rng(0)
        for _ in range(8):  # across the end of the 6-step episodes
            assert np.array_equal(sub.action_mask, sync.action_mask)
            assert (sub.action_mask.sum(-1) == 2).all()
            legal = [np.array([rng.choice(np.flatnonzero(sync.action_mask[e, i]))
                               for e in range(3)]) for i in range(2)]
            a, b = sync.step(legal), sub.step(legal)  # an illegal action would raise
            assert np.array_equal(a.obs, b.obs)
            assert np.array_equal(sub.action_mask, b.obs.astype(bool))
    finally:
        sync.close()
        sub.close()


def test_aec_env_goes_through_aec_to_parallel() -> None:
    """An AEC env that declares is_parallelizable runs through PettingZoo's aec_to_parallel
    conversion (the adapter's, without the dropped last() observations:
    test_the_aec_conversion_equals_pettingzoos_step_for_step) and gives the same episodes as
    mpe2's simple (which the adapter steps through its raw env,
    equal to its parallel_env: test_the_mpe2_fast_path_equals_parallel_env_step_for_step)."""
    aec = make_env(EnvConfig(family="pettingzoo", id="tests.envs_for_tests:aec_simple",
                             kwargs={"max_cycles": 25}))
    assert isinstance(aec.env, aec_to_parallel_wrapper)
    par = make_env(EnvConfig(family="pettingzoo", id="mpe2.simple_v3",
                             kwargs={"max_cycles": 25}))
    assert aec.agents == par.agents == ["agent_0"]
    for x, y in zip(aec.reset(seed=2), par.reset(seed=2), strict=True):
        assert np.array_equal(x, y)
    for t in range(25):
        a, b = aec.step([np.int64(t % 5)]), par.step([np.int64(t % 5)])
        for name in ("obs", "reward", "terminated", "truncated", "done"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), (t, name)
    assert a.done and a.truncated.all()


@pytest.mark.slow
def test_aec_env_that_is_not_parallelizable_is_refused(tmp_path: Path) -> None:
    env_id = "tests.envs_for_tests:aec_not_parallelizable"
    with pytest.raises(ConfigError, match="AEC env.*is_parallelizable"):
        make_env(EnvConfig(family="pettingzoo", id=env_id))
    out = run_cli(["env=pettingzoo", f"env.id={env_id}", "progress=false"], cwd=tmp_path)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"ppo-train: error: env.id={env_id!r}: ")
    assert "is_parallelizable" in lines[0] and "Traceback" not in out.stderr + out.stdout
    assert not [p for p in tmp_path.rglob("*") if p.is_file()]


@pytest.mark.parametrize("env_id,kwargs,needle", [
    ("no_such_module_xyz", {}, "cannot import"),
    ("json", {}, "not a PettingZoo env"),
    ("tests.envs_for_tests:not_an_env", {}, "not a PettingZoo env"),
    ("mpe2.simple_spread_v4", {"no_such_kwarg": 1}, "env.kwargs"),
])
def test_bad_pettingzoo_envs(env_id: str, kwargs: dict, needle: str) -> None:
    with pytest.raises(ConfigError, match=needle):
        make_env(EnvConfig(family="pettingzoo", id=env_id, kwargs=kwargs))


@pytest.mark.slow
def test_subprocess_vector_env_matches_sync() -> None:
    sub = EnvConfig(**{**SPREAD.__dict__, "vectorization": "subprocess", "num_workers": 2})
    a, b = make_vector_env(SPREAD, num_envs=3), make_vector_env(sub, num_envs=3)
    try:
        for x, y in zip(a.reset([0, 1, 2]), b.reset([0, 1, 2]), strict=True):
            assert np.array_equal(x, y)
        rng = np.random.default_rng(1)
        for _ in range(30):  # crosses an episode end (25 steps) and its autoreset
            actions = rng.integers(0, 5, size=(3, 3))
            s1, s2 = a.step(actions), b.step(actions)
            for name in ("obs", "state", "reward", "truncated", "done", "final_obs"):
                assert np.array_equal(getattr(s1, name), getattr(s2, name)), name
            assert [e.return_sum for e in s1.episodes] == [e.return_sum for e in s2.episodes]
    finally:
        a.close()
        b.close()


MPE2_SCENARIOS = [
    ("mpe2.simple_spread_v4", {"N": 3, "max_cycles": 25}),
    # the preset's: every landmark and other agent, nearest first
    ("mpe2.simple_spread_v4", {"N": 4, "max_cycles": 25, "num_landmark_neighbors": 4,
                               "num_agent_neighbors": 3}),
    ("mpe2.simple_spread_v4", {"N": 2, "max_cycles": 10, "continuous_actions": True}),
    ("mpe2.simple_tag_v4", {"max_cycles": 25}),
    ("mpe2.simple_speaker_listener_v4", {"max_cycles": 25}),
    ("mpe2.simple_reference_v3", {"max_cycles": 25, "local_ratio": 0.5}),
    ("mpe2.simple_world_comm_v3", {"max_cycles": 15}),
    ("mpe2.collect_treasure_v1", {"max_cycles": 15}),
]


@pytest.mark.parametrize("env_id,kwargs", MPE2_SCENARIOS)
@pytest.mark.slow
def test_the_mpe2_fast_path_equals_parallel_env_step_for_step(env_id: str, kwargs: dict) -> None:
    """mpe2 scenarios step through the raw env (FastMpe2Env); over seeded episodes of random
    actions it gives what ``parallel_env()`` gives: observations, rewards, flags, live agents
    and state, to the bit."""
    import importlib

    from ppo_cli.envs.mpe2_fast import FastMpe2Env
    from ppo_cli.envs.pettingzoo_env import make_parallel

    fast = make_parallel(env_id, kwargs)
    assert isinstance(fast, FastMpe2Env)
    ref = importlib.import_module(env_id).parallel_env(**kwargs)
    spaces = {a: copy.deepcopy(ref.action_space(a)) for a in ref.possible_agents}
    steps = 0
    for episode in range(12):
        for a, space in spaces.items():
            space.seed(100 * episode + len(a))
        got, want = fast.reset(seed=episode), ref.reset(seed=episode)
        assert got[0].keys() == want[0].keys()
        for a in want[0]:
            assert np.array_equal(got[0][a], want[0][a])
        assert np.array_equal(fast.state(), ref.state())
        while ref.agents:
            actions = {a: spaces[a].sample() for a in ref.agents}
            got, want = fast.step(actions), ref.step(actions)
            steps += 1
            for g, w in zip(got, want, strict=True):  # obs, rewards, terms, truncs, infos
                assert g.keys() == w.keys()
                for a in w:
                    assert np.array_equal(g[a], w[a]), (env_id, episode, a)
            assert fast.agents == ref.agents
            assert np.array_equal(fast.state(), ref.state())
    assert steps >= 12 * 10


def test_other_pettingzoo_envs_go_through_parallel_env() -> None:
    from ppo_cli.envs.pettingzoo_env import make_parallel

    env = make_parallel("pettingzoo.classic.rps_v2", {})
    assert isinstance(env, aec_to_parallel_wrapper)


@pytest.mark.parametrize("vectorization", ["sync", pytest.param("subprocess",
                                                                 marks=pytest.mark.slow)])
def test_an_env_snapshot_continues_the_very_episodes_it_was_taken_in(vectorization: str
                                                                     ) -> None:
    """What a checkpoint keeps of the envs (``env_state``; mpe2's scenarios pickle as their
    constructor's arguments, and hold a pygame surface) puts back the same episodes at the
    same step, in this process or in the workers of subprocess vectorization."""
    from ppo_cli.envs.vector import env_state, set_env_state

    cfg = dataclasses.replace(SPREAD, num_envs=3, vectorization=vectorization, num_workers=2)
    venv = make_vector_env(cfg)
    try:
        venv.reset([1, 2, 3])
        rng = np.random.default_rng(0)

        def play(moves: list[np.ndarray]) -> list[tuple[np.ndarray, ...]]:
            out = []
            for actions in moves:
                s = venv.step(list(actions.T))  # agent i: its action in each copy
                # each finished episode names the copy it ran in (across the workers too)
                assert sorted(e.index for e in s.episodes) == np.flatnonzero(s.done).tolist()
                out.append((s.obs, s.reward, s.state, s.done))
            return out

        moves = [rng.integers(0, 5, size=(3, 3)) for _ in range(30)]
        play(moves[:12])  # into the episodes: the next 13 steps cross their end (max_cycles 25)
        blob = env_state(venv)
        assert blob is not None
        first = play(moves[12:])
        set_env_state(venv, blob)
        again = play(moves[12:])
        assert any(done.any() for *_, done in first)
        for a, b in zip(first, again, strict=True):
            for x, y in zip(a, b, strict=True):
                assert np.array_equal(x, y)
        # a fresh episode from the same seed is not what the snapshot continues
        venv.reset([1, 2, 3])
        assert not np.array_equal(play(moves[12:13])[0][0], first[0][0])
    finally:
        venv.close()


@pytest.mark.parametrize("env_id,kwargs", MPE2_SCENARIOS)
@pytest.mark.parametrize("state", ["auto", "concat"])
@pytest.mark.slow
def test_the_mpe2_adapter_in_lists_equals_the_one_over_parallel_env(
        env_id: str, kwargs: dict, state: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """The adapter steps mpe2 scenarios in lists (``FastMpe2Env.step_rows``); over seeded
    episodes of random actions its arrays are those of the adapter over ``parallel_env()``:
    observations, state, live agents, rewards, flags and the truncated agents' final
    observations and state, to the bit."""
    import ppo_cli.envs.pettingzoo_env as pz

    fast = pz.PettingZooEnv(env_id, kwargs, state=state)
    assert fast._by_rows
    monkeypatch.setattr(pz, "raw_env_class", lambda env_id: None)
    ref = pz.PettingZooEnv(env_id, kwargs, state=state)
    assert not ref._by_rows
    spaces = [copy.deepcopy(sp) for sp in fast.action_spaces.values()]
    for i, sp in enumerate(spaces):
        sp.seed(7 + i)
    fields = ("obs", "state", "alive", "reward", "terminated", "truncated", "done",
              "final_obs", "final_state")
    ends = 0
    for episode in range(6):
        for x, y in zip(fast.reset(seed=episode), ref.reset(seed=episode), strict=True):
            assert np.array_equal(x, y)
        done = False
        while not done:
            actions = [sample_action(sp) for sp in spaces]
            got, want = fast.step(actions), ref.step(actions)
            for name in fields:
                g, w = getattr(got, name), getattr(want, name)
                assert (g is None) == (w is None), name
                if w is not None:
                    assert np.array_equal(g, w), (env_id, episode, name)
                    assert np.asarray(g).dtype == np.asarray(w).dtype, name
            done = want.done
        ends += 1
    assert ends == 6


def test_an_env_copy_pickled_before_the_fast_paths_steps_as_a_new_one() -> None:
    """A resume puts back the env copies that an older run pickled (their attributes as they
    were): without the fast paths' flags they take the general path, to the same arrays."""
    from ppo_cli.envs.pettingzoo_env import PettingZooEnv
    from ppo_cli.envs.time_feature import TimeFeatureEnv

    new = TimeFeatureEnv(PettingZooEnv("mpe2.simple_spread_v4", {"N": 3, "max_cycles": 25}), 25)
    old = TimeFeatureEnv(PettingZooEnv("mpe2.simple_spread_v4", {"N": 3, "max_cycles": 25}), 25)
    for name in ("_flat", "_by_rows", "_unpadded", "_to_env_rows"):
        del old.env.__dict__[name]
    del old.__dict__["_col"]
    for x, y in zip(new.reset(seed=3), old.reset(seed=3), strict=True):
        assert np.array_equal(x, y)
    rng = np.random.default_rng(0)
    for _ in range(25):
        actions = [np.asarray(rng.integers(5)) for _ in range(3)]
        got, want = new.step(actions), old.step(actions)
        for name in ("obs", "state", "reward", "truncated", "final_obs", "final_state"):
            assert np.array_equal(getattr(got, name), getattr(want, name)), name
    assert got.done and want.done


def test_a_snapshot_reuses_a_spaces_bytes_until_it_has_drawn_samples() -> None:
    """Spaces that have never sampled are pickled once and their bytes reused; one that has
    drawn samples is pickled as it stands, so that a snapshot's copy draws what it would
    have drawn next."""
    import pickle

    from ppo_cli.envs import vector

    box, discrete = gym.spaces.Box(-1.0, 1.0, (3,)), gym.spaces.Discrete(4)
    first = vector.dumps_state({"box": box, "discrete": discrete})
    assert vector._space_bytes[id(box)][0]() is box
    assert vector.dumps_state({"box": box, "discrete": discrete}) == first
    copy_ = pickle.loads(first)
    assert copy_["box"] == box and copy_["discrete"] == discrete
    discrete.seed(3)
    discrete.sample()
    again = pickle.loads(vector.dumps_state({"discrete": discrete}))["discrete"]
    assert [again.sample() for _ in range(20)] == [discrete.sample() for _ in range(20)]
