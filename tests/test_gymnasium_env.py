"""The Gymnasium adapters: truncation vs termination, autoreset, episode statistics."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch

from ppo_cli.config import EnvConfig
from ppo_cli.envs import make_vector_env


def test_sync_truncation_bootstraps_and_resets_same_step() -> None:
    """At a truncation, final_obs is the observation that ended the episode (what a direct
    env reaches with the same seed and actions) and obs already the next episode's first."""
    venv = make_vector_env(EnvConfig(id="CartPole-v1", num_envs=2, max_episode_steps=5))
    obs, state, alive = venv.reset([0, 1])
    assert obs.shape == (2, 1, 4) and state.shape == (2, 4) and alive.all()
    direct = [gym.make("CartPole-v1", max_episode_steps=5) for _ in range(2)]
    for i, env in enumerate(direct):
        first, _ = env.reset(seed=i)
        assert np.array_equal(obs[i, 0], first)
    for t in range(5):
        step = venv.step([np.array([t % 2, t % 2])])  # one array per agent: [E]
        ends = [env.step(t % 2) for env in direct]
        if t < 4:
            assert not step.done.any()
            assert np.array_equal(step.final_obs, step.obs)  # nothing ended: the same
    assert step.done.all()
    assert step.truncated.all() and not step.terminated.any()
    for i, (last, _, term, trunc, _) in enumerate(ends):
        assert trunc and not term
        assert np.array_equal(step.final_obs[i, 0], last)  # bootstrap from this one
        assert np.array_equal(step.final_state[i], last)
        nxt, _ = direct[i].reset()  # the copy reset itself, unseeded, in the same step
        assert np.array_equal(step.obs[i, 0], nxt) and np.array_equal(step.state[i], nxt)
    assert not np.allclose(step.final_obs, step.obs)
    assert [e.length for e in step.episodes] == [5, 5]
    assert [e.return_sum for e in step.episodes] == [5.0, 5.0]


def test_truncated_steps_bootstrap_from_the_final_observation(tmp_path, tiny,
                                                              monkeypatch) -> None:
    """In the update, a truncated step's next value is the critic's value of the observation
    that ended its episode, not of the next episode's first observation."""
    from ppo_cli import learner as learner_module
    from ppo_cli.envs.vector import SyncVectorEnv
    from ppo_cli.train import train

    steps: list = []
    original_step = SyncVectorEnv.step

    def step(self, actions):
        out = original_step(self, actions)
        if self.num_envs == 2:  # the training copies
            steps.append(out)
        return out

    calls: list = []
    original_update, original_gae = learner_module.GroupLearner.update, learner_module.compute_gae

    def update(self, *args, **kwargs):
        calls.append({"critic": copy.deepcopy(self.agent)})  # as it was in the rollout
        return original_update(self, *args, **kwargs)

    def gae(rewards, values, next_values, terminated, episode_end, *args):
        calls[-1].update(values=values.clone(), next_values=next_values.clone(),
                         terminated=terminated.clone(), episode_end=episode_end.clone())
        return original_gae(rewards, values, next_values, terminated, episode_end, *args)

    monkeypatch.setattr(SyncVectorEnv, "step", step)
    monkeypatch.setattr(learner_module.GroupLearner, "update", update)
    monkeypatch.setattr(learner_module, "compute_gae", gae)
    env = EnvConfig(id="CartPole-v1", num_envs=2, max_episode_steps=5)
    cfg = tiny(**{"env": env, "algo.num_steps": 8, "total_timesteps": 16, "eval.every": 0})
    train(cfg, tmp_path / "run")
    (call,) = calls
    critic = call["critic"]
    with torch.no_grad():
        truncated = [t for t, s in enumerate(steps) if s.truncated.any()]
        assert truncated == [4]  # 5-step episodes; CartPole does not fall that fast
        s = steps[4]
        assert s.truncated.all() and not call["terminated"][4].any()
        assert call["episode_end"][4].all()
        v_final = critic.value(torch.as_tensor(s.final_obs))  # [E, A]
        v_next = critic.value(torch.as_tensor(s.obs))
        assert torch.allclose(call["next_values"][4], v_final, atol=1e-6)
        assert not torch.allclose(call["next_values"][4], v_next, atol=1e-6)
        assert torch.allclose(v_next, call["values"][5], atol=1e-6)
        for t in (0, 1, 2, 3, 5, 6):  # elsewhere: the next row's value
            assert torch.equal(call["next_values"][t], call["values"][t + 1])


def test_sync_termination_is_not_truncation() -> None:
    venv = make_vector_env(EnvConfig(id="CartPole-v1", num_envs=1))
    venv.reset([0])
    for _ in range(200):
        step = venv.step([np.array([1])])  # always push right: falls within ~10 steps
        if step.done.any():
            break
    assert step.terminated.all() and not step.truncated.any()
    assert step.episodes[0].length < 50


def test_native_next_step_autoreset_is_masked() -> None:
    venv = make_vector_env(EnvConfig(id="CartPole-v1", num_envs=3, vectorization="native",
                                     max_episode_steps=4))
    obs, _, alive = venv.reset([0, None, None])
    assert obs.shape == (3, 1, 4) and alive.all()
    steps = [venv.step([np.full(3, t % 2)]) for t in range(9)]
    # steps 0-3: an episode truncated at 4; step 4: the autoreset step, masked; 5-8: the next
    assert steps[3].truncated.all() and steps[3].done.all()
    assert not steps[3].alive.any()
    assert steps[4].reward.sum() == 0.0 and not steps[4].done.any() and steps[4].alive.all()
    assert steps[8].done.all()
    lengths = [e.length for s in steps for e in s.episodes]
    assert lengths == [4, 4, 4, 4, 4, 4]
    assert all(e.return_sum == 4.0 for s in steps for e in s.episodes)


def balancing(obs: np.ndarray, masks: object) -> list[np.ndarray]:
    """A deterministic CartPole policy that keeps the pole up for 130-300 steps: push the
    way the pole turns."""
    return [(obs[:, 0, 3] > 0).astype(np.int64)]


def test_native_episodes_name_their_copy_and_how_they_ended() -> None:
    venv = make_vector_env(EnvConfig(id="CartPole-v1", num_envs=3, vectorization="native",
                                     max_episode_steps=30))
    obs = venv.reset([0, None, None])[0]
    kinds = set()
    for _ in range(70):  # copy 0 pushes right and falls; copies 1 and 2 reach the limit
        step = venv.step([np.concatenate([[1], balancing(obs[1:], None)[0]])])
        done = np.flatnonzero(step.done)
        assert [e.index for e in step.episodes] == done.tolist()
        assert [e.terminated for e in step.episodes] == step.terminated[done, 0].tolist()
        kinds |= {(e.index > 0, e.terminated, e.length) for e in step.episodes}
        obs = step.obs
    assert (True, False, 30) in kinds and any(not far and t for far, t, _ in kinds)


def test_a_native_env_evaluates_in_one_batch_and_replays_its_episodes() -> None:
    """CartPole's numpy vector env evaluates as VMAS does: episode j is the first episode of
    copy j % 100 of the batch reset with seed + j // 100, whichever call plays it."""
    from ppo_cli.evaluate import EVAL_BLOCK, Evaluator

    ev = Evaluator(EnvConfig(id="CartPole-v1", vectorization="native"), copies=10)
    assert ev.batch is not None and ev.batch.num_envs == EVAL_BLOCK and not ev.copies
    whole = ev(balancing, 150, seed=5)
    assert len(set(whole.length)) > 10 and whole.return_sum == [float(n) for n in whole.length]
    assert all(whole.terminated) and whole.cut == 0
    for first, n in ((20, 10), (90, 30), (120, 30)):
        part = ev(balancing, n, seed=5, first=first)
        assert part.return_sum == whole.return_sum[first:first + n], (first, n)
    assert ev(balancing, 10, seed=6).return_sum != whole.return_sum[:10]
    # copies of a single env (env.vectorization=sync) keep their own seeding: episode j reset
    # with seed + j
    assert Evaluator(EnvConfig(id="CartPole-v1"), copies=10).batch is None
    ev.close()


def test_a_batched_evaluation_cuts_episodes_at_max_steps() -> None:
    from ppo_cli.evaluate import Evaluator

    ev = Evaluator(EnvConfig(id="CartPole-v1", vectorization="native"), copies=1, max_steps=200)
    res = ev(balancing, 50, seed=0)
    cut = [n == 200 and not t for n, t in zip(res.length, res.terminated, strict=True)]
    assert res.cut == sum(cut) > 0 and max(res.length) == 200 and not all(cut)
    assert res.return_sum == [float(n) for n in res.length]  # 1 a step, cut ones too
    ev.close()


def test_user_env_class_with_kwargs_trains(tmp_path, tiny) -> None:
    from ppo_cli.train import train

    env = EnvConfig(name="gym", id="tests.envs_for_tests:ChainEnv", kwargs={"length": 5},
                    max_episode_steps=20)
    summary = train(tiny(env=env), tmp_path / "run")
    assert summary["env"] == "tests.envs_for_tests:ChainEnv"
    venv = make_vector_env(env, num_envs=1)
    obs, _, _ = venv.reset([0])
    assert obs.shape == (1, 1, 5)  # a Discrete observation, one-hot by the adapter
    model = torch.load(tmp_path / "run" / "checkpoints" / "last.pt",
                       weights_only=False)["groups"]["agent"]["model"]
    assert model["actor_body.0.weight"].shape == (64, 5)  # env.kwargs.length=5 reached it
    # greedy episodes either walk the chain (reward 1 in length - 1 = 4 steps) or stop at
    # env.max_episode_steps=20 with nothing; a random walk ends anywhere in between
    final, rand = summary["final_eval"], summary["random_policy"]
    assert (final["return_mean"], final["episode_length_mean"]) in {(1.0, 4.0), (0.0, 20.0)}
    assert 4.0 <= rand["episode_length_mean"] <= 20.0
    assert 0.0 <= rand["return_mean"] <= 1.0


def test_multidiscrete_actions_train(tmp_path, tiny) -> None:
    from ppo_cli.train import train

    env = EnvConfig(name="gym", id="tests.envs_for_tests:MultiDiscreteChainEnv",
                    max_episode_steps=20)
    summary = train(tiny(env=env), tmp_path / "run")
    model = torch.load(tmp_path / "run" / "checkpoints" / "last.pt",
                       weights_only=False)["groups"]["agent"]["model"]
    assert model["head.logits.weight"].shape == (2 + 3, 64)  # a categorical per dimension
    # the first dimension drives the chain: the trained greedy policy walks its 3 steps
    # (measured on seeds 1-3; a random policy takes 9-11.3 steps on average)
    assert summary["final_eval"]["episode_length_mean"] == 3.0
    assert summary["final_eval"]["return_mean"] == 1.0


@pytest.mark.parametrize("vectorization", ["sync", pytest.param("subprocess",
                                                                 marks=pytest.mark.slow)])
def test_envs_that_cannot_be_pickled_have_no_snapshot_and_say_so(
        vectorization: str, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
        ) -> None:
    """An env holding a lock: no snapshot (a resume starts new episodes), and one warning
    that names why (in this process; a worker's goes to its own log)."""
    from ppo_cli.envs import vector

    monkeypatch.setattr(vector, "_warned", [])
    cfg = EnvConfig(name="gym", id="tests.envs_for_tests:LockedChainEnv", max_episode_steps=20,
                    num_envs=2, vectorization=vectorization, num_workers=2)
    venv = make_vector_env(cfg)
    try:
        venv.reset([1, 2])
        with caplog.at_level("WARNING", logger="ppo_cli.envs.vector"):
            assert vector.env_state(venv) is None
            assert vector.env_state(venv) is None
        if vectorization == "sync":
            assert caplog.messages == [
                "ppo-train: the envs cannot be saved in checkpoints (TypeError: cannot pickle "
                "'_thread.lock' object); a resumed run starts new episodes"]
    finally:
        venv.close()
