"""The VMAS adapter: tensors as VMAS gives them, per-env resets, truncation bootstrap, batched
critic values, bad input, and a short MAPPO run that beats random."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import vmas

from ppo_cli.advantages import compute_gae
from ppo_cli.config import EnvConfig, TrainConfig
from ppo_cli.envs import make_vector_env
from ppo_cli.envs.vmas_env import VmasVectorEnv
from ppo_cli.groups import make_groups
from ppo_cli.learner import GroupLearner
from ppo_cli.policy import joint_actions
from tests.conftest import run_cli

# balance: with random actions no package falls within the horizon, so every copy is cut off
# at once (one batched reset); with each copy pushing one constant way, packages fall (the
# scenario's done) at different steps, and copies are reset one by one
E, HORIZON = 16, 60


def balance(horizon: int = HORIZON) -> VmasVectorEnv:
    return VmasVectorEnv("balance", {}, E, horizon)


def random_actions(steps: int, agents: int, seed: int = 0, lean: bool = False
                   ) -> list[list[torch.Tensor]]:
    g = torch.Generator().manual_seed(seed)
    if lean:
        return [[torch.arange(E) % 9 for _ in range(agents)] for _ in range(steps)]
    return [[torch.randint(0, 9, (E,), generator=g) for _ in range(agents)]
            for _ in range(steps)]


@pytest.mark.parametrize("lean", [False, True])
@pytest.mark.slow
def test_adapter_equals_a_direct_vmas_rollout(lean: bool) -> None:
    """Same seed, same actions: the adapter's observations, rewards and flags are VMAS's, and
    after an episode ends the next observation is that of the copy VMAS reset (one batched
    reset when every copy ended, reset_at for each otherwise)."""
    horizon = HORIZON if lean else 30  # random actions: no package falls in 30 steps
    env = balance(horizon)
    steps = 2 * horizon + 10
    actions = random_actions(steps, env.num_agents, lean=lean)
    obs, state, alive = env.reset([7])
    ours = [(obs.clone(), None)]
    partial = full = 0
    for a in actions:
        s = env.step(a)
        ours.append((s.obs.clone(), s))
        n = int(s.done.sum())
        partial += 0 < n < E
        full += n == E
    assert (partial > 0) if lean else (full == 2 and partial == 0)  # the reset path to check

    direct = vmas.make_env("balance", num_envs=E, continuous_actions=False, seed=7,
                           max_steps=horizon, terminated_truncated=True)
    ref_obs = direct.reset(seed=7)
    assert torch.equal(ours[0][0], torch.stack(ref_obs, dim=1))
    assert torch.equal(state, torch.cat(ref_obs, dim=-1)) and alive.all()
    for t, a in enumerate(actions):
        ref_obs, rew, term, trunc, _ = direct.step([x.float().unsqueeze(-1) for x in a])
        next_obs, s = ours[t + 1]
        assert torch.equal(s.final_obs, torch.stack(ref_obs, dim=1))
        assert torch.equal(s.reward, torch.stack(rew, dim=-1))
        assert torch.equal(s.terminated[:, 0], term) and s.terminated.all(1).eq(term).all()
        assert torch.equal(s.truncated[:, 0], trunc & ~term)
        assert torch.equal(s.done, term | trunc)
        done = (term | trunc).nonzero()[:, 0].tolist()
        if len(done) == E:
            direct.reset()
        for i in done if len(done) < E else []:
            direct.reset_at(i)
        if done:
            ref_obs = direct.get_from_scenario(get_observations=True, get_rewards=False,
                                               get_infos=False, get_dones=False)[0]
        assert torch.equal(next_obs, torch.stack(ref_obs, dim=1)), t


@pytest.mark.slow
def test_episode_statistics_come_from_the_copies_that_ended() -> None:
    env = balance()
    env.reset([3])
    returns = torch.zeros(E, env.num_agents, dtype=torch.float64)
    lengths = torch.zeros(E, dtype=torch.long)
    seen = 0
    for a in random_actions(2 * HORIZON, env.num_agents, seed=1, lean=True):
        s = env.step(a)
        returns += s.reward
        lengths += 1
        for e in s.episodes:
            assert e.length == int(lengths[e.index])
            np.testing.assert_allclose(e.returns, returns[e.index].numpy(), rtol=1e-6)
            assert e.terminated == bool(s.terminated[e.index, 0])
            seen += 1
        returns[s.done], lengths[s.done] = 0.0, 0
    assert seen >= E


def cfg_for(**algo: object) -> TrainConfig:
    cfg = TrainConfig(env=EnvConfig(name="vmas", family="vmas", id="balance", num_envs=E,
                                    max_episode_steps=40))
    for key, value in {"num_steps": 25, "critic": "global", "value_norm": True,
                       "gamma": 0.9, "gae_lambda": 0.8, **algo}.items():
        setattr(cfg.algo, key, value)
    return cfg


@pytest.mark.parametrize("norm_obs", [False, True])
@pytest.mark.slow
def test_batched_values_give_the_step_by_step_advantages(monkeypatch, norm_obs: bool) -> None:
    """Values computed for the whole rollout after it (and bootstrap values of the truncated
    copies from their final observations) give the advantages of values computed at every
    step, within float tolerance. In 90 steps with a horizon of 40 copies are cut off, and
    some copies' package falls before the horizon."""
    import ppo_cli.learner as learner_module

    cfg = cfg_for(norm_obs=norm_obs, num_steps=90)
    torch.manual_seed(0)
    env = make_vector_env(cfg.env)
    (group,) = make_groups(env.agents, env.observation_spaces, env.action_spaces, "all", {})
    g = GroupLearner(group, env.obs_dim, env.state_dim, env.action_spaces[env.agents[0]], False,
                     cfg, torch.device("cpu"))
    assert g.value_norm is not None
    g.value_norm.load_state_dict({"mean": torch.tensor(-2.0, dtype=torch.float64),
                                  "var": torch.tensor(4.0, dtype=torch.float64), "count": 1e6})
    T, A = cfg.algo.num_steps, env.num_agents
    obs, state, alive = env.reset([5])
    g.receive(obs, state, alive, None)
    rewards = torch.zeros(T, E, A)
    term = torch.zeros(T, E, A, dtype=torch.bool)
    trunc = torch.zeros(T, E, A, dtype=torch.bool)
    done = torch.zeros(T, E, dtype=torch.bool)
    step_values = torch.zeros(T, E, A)
    step_final = torch.zeros(T, E, A)
    for t in range(T):
        with torch.no_grad():  # what the loop computed at every step before
            step_values[t] = g.values_of(g.next_obs, g.next_state)
        s = env.step(joint_actions([g], [g.act(t)], A))
        rewards[t], term[t], trunc[t], done[t] = s.reward, s.terminated, s.truncated, s.done
        if s.truncated.any():
            with torch.no_grad():
                step_final[t] = g.values_of(*g.inputs(s.final_obs, s.final_state, None))
            g.bootstrap(t, s.final_obs, s.final_state)
        g.receive(s.obs, s.state, s.alive, None)
    assert int(trunc[:, :, 0].sum()) >= E and term.any()
    with torch.no_grad():
        last = g.values_of(g.next_obs, g.next_state)
    next_values = torch.where(trunc, step_final, torch.cat([step_values[1:], last[None]]))
    want, _ = compute_gae(rewards, step_values, next_values, term, term | trunc | done[..., None],
                          0.9, 0.8)
    seen = {}
    monkeypatch.setattr(learner_module, "ppo_update",
                        lambda agent, opt, batch, *a: seen.setdefault("b", batch) and {})
    g.update(rewards, term, trunc, done, 1e-3, 0.2, torch.Generator())
    torch.testing.assert_close(g.values, step_values)
    torch.testing.assert_close(g.final_values[trunc], step_final[trunc])
    torch.testing.assert_close(seen["b"].advantages, want.reshape(-1), rtol=1e-5, atol=1e-5)


@pytest.mark.slow
def test_bad_vmas_input_is_one_line_before_training(tmp_path) -> None:
    for args, needle in [
        (["env.id=navigatoin"], "env.id='navigatoin': not a VMAS scenario (did you mean "
                                "navigation"),
        (["env.id=navigation", "+env.kwargs.n_agnets=2"], "n_agnets"),
        (["env.id=navigation", "env.kwargs.n_agents=0"], "env.id='navigation' with env.kwargs="),
        (["env.id=navigation", "env.max_episode_steps=null"], "env.max_episode_steps=None"),
        (["env.id=navigation", "device=cuda"], "device='cuda': no CUDA device"),
    ]:
        r = run_cli(["algo=mappo", "env=vmas", "env.num_envs=4", "algo.num_steps=100",
                     "total_timesteps=1000", *args], tmp_path)
        assert r.returncode == 2, (args, r.stderr)
        lines = [x for x in r.stderr.splitlines() if x.strip()]
        assert len(lines) == 1 and needle in lines[0], (args, r.stderr)
        assert "Traceback" not in r.stderr


@pytest.mark.slow
def test_a_short_mappo_run_on_vmas_beats_random(tmp_path) -> None:
    """MAPPO on VMAS navigation (2 agents, 50-step horizon), 77k env steps in about 10 s.
    Measured on seeds 1/2/3: random policy -0.38 / -0.34 / -0.18, a policy that does nothing
    0.0; the trained greedy policy 2.78 / 2.80 / 2.17 (sampled 1.13 / 1.33 / 1.74), with both
    agents on their goals in 19-38% of the episodes. The bars: greedy above 1.0, sampled above
    0.5."""
    from ppo_cli.train import train

    cfg = TrainConfig(env=EnvConfig(name="vmas", family="vmas", id="navigation", num_envs=128,
                                    max_episode_steps=50, kwargs={"n_agents": 2}),
                      total_timesteps=128 * 50 * 12, progress=False, device="cpu")
    cfg.algo.critic, cfg.algo.value_norm, cfg.algo.gamma = "global", True, 0.9
    cfg.algo.num_steps, cfg.algo.num_minibatches, cfg.algo.update_epochs = 50, 4, 4
    cfg.algo.lr = 1e-3
    cfg.eval.every = 0
    s = train(cfg, tmp_path / "run")
    assert s["random_policy"]["return_mean"] < 0.0
    assert s["final_eval_greedy"]["return_mean"] > 1.0
    assert s["final_eval_sampled"]["return_mean"] > 0.5
    assert s["final_eval_greedy"]["terminated_rate"] > 0.0


@pytest.mark.slow
def test_a_vmas_run_from_the_command_line_then_ppo_eval_with_video(tmp_path) -> None:
    """ppo-train on a VMAS preset writes a run like any other; ppo-eval reproduces its final
    evaluation (the same batched episodes) and records a video of a VMAS episode."""
    import json
    from pathlib import Path

    from tests.conftest import run_tool
    from tests.test_eval import assert_real_video

    run_dir = tmp_path / "run"
    r = run_cli(["algo=mappo", "env=vmas_navigation", "env.kwargs.n_agents=2",
                 "env.num_envs=16", "algo.num_steps=25",
                 "total_timesteps=800", "eval.every=2", "eval.final_episodes=20",
                 "env.max_episode_steps=25", "device=cpu", f"hydra.run.dir={run_dir}"], tmp_path)
    assert r.returncode == 0, r.stderr
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["total_timesteps"] == 800 and summary["env"] == "navigation"
    assert summary["final_eval"]["episodes"] == 20 and summary["evals"][0]["episodes"] == 100
    p = run_tool("ppo-eval", [str(run_dir), "checkpoint=last", "episodes=20", "video=true",
                              "video.episodes=1"], tmp_path)
    assert p.returncode == 0, p.stderr
    (path,) = (run_dir / "evals").glob("last_greedy_*.json")
    report = json.loads(path.read_text())
    assert report["result"]["episode_return_sum"]["mean"] == pytest.approx(
        summary["final_eval"]["return_mean"])
    assert_real_video(Path(report["video"]))


@pytest.mark.slow
def test_batched_evaluation_episodes_are_the_same_whichever_call_plays_them() -> None:
    """Episode j is copy j % 100 of the batch reset with seed + j // 100: a later slice, or a
    slice across two blocks, gives the same episodes as one long evaluation."""
    from ppo_cli.evaluate import EVAL_BLOCK, Evaluator

    cfg = EnvConfig(name="vmas", family="vmas", id="balance", max_episode_steps=60)
    ev = Evaluator(cfg, copies=1)
    assert ev.batch is not None and ev.batch.num_envs == EVAL_BLOCK

    def lean(obs, masks):  # a deterministic policy that drops some packages: varied episodes
        obs = torch.as_tensor(obs)
        return [(obs[:, i, 0] > 0).long() * (1 + i) for i in range(obs.shape[1])]

    whole = ev(lean, 150, seed=5)
    assert len(set(whole.length)) > 1 and any(whole.terminated) and not all(whole.terminated)
    for first, n in ((20, 10), (90, 30), (120, 30)):
        part = ev(lean, n, seed=5, first=first)
        assert part.return_sum == whole.return_sum[first:first + n], (first, n)
        assert part.length == whole.length[first:first + n]
    assert ev(lean, 10, seed=6).return_sum != whole.return_sum[:10]
    ev.close()


@pytest.mark.slow
def test_the_vmas_rollout_makes_no_host_copies_per_step(tmp_path, monkeypatch) -> None:
    """With VMAS the rollout stays in tensors on the run's device: two more iterations of 25
    steps add no per-step ``.cpu()`` / ``.numpy()`` calls (on a GPU each would copy an array to
    the host), only the per-iteration ones (episode statistics when the copies end together
    at the horizon, the update's statistics). Not counted: the one scalar read per step that
    remains, which copies VMAS's reset needs (``done.nonzero()``)."""
    from ppo_cli.train import train

    calls = {"n": 0}
    for name in ("cpu", "numpy"):
        original = getattr(torch.Tensor, name)

        def counted(self, *a, _original=original, **k):
            calls["n"] += 1
            return _original(self, *a, **k)

        monkeypatch.setattr(torch.Tensor, name, counted)

    def run(iterations: int) -> int:
        calls["n"] = 0
        cfg = cfg_for(num_steps=25, num_minibatches=1, update_epochs=1)
        cfg.env.max_episode_steps = 25
        cfg.total_timesteps = E * 25 * iterations
        cfg.eval.every, cfg.eval.final_episodes, cfg.progress = 0, 4, False
        train(cfg, tmp_path / f"run{iterations}")
        return calls["n"]

    extra = run(4) - run(2)
    assert 0 < extra <= 2 * 12, extra  # per iteration, not per step (50 more steps)


def test_an_evaluation_env_does_not_reseed_the_training_env() -> None:
    """VMAS keeps one random state per process; each adapter keeps its own, so that a seeded
    reset of the evaluation env leaves the training env's episodes as they were."""
    def first_resets(evaluate_between: bool) -> list[torch.Tensor]:
        train_env = VmasVectorEnv("navigation", {}, 8, 5)
        train_env.reset([11])
        eval_env = VmasVectorEnv("navigation", {}, 4, 5)
        out = []
        for _ in range(3):
            for a in random_actions(5, train_env.num_agents)[:5]:
                s = train_env.step([x[:8] for x in a])
            out.append(s.obs.clone())  # the first observation of the next episodes
            if evaluate_between:
                eval_env.reset([0])
                eval_env.step([torch.zeros(4, dtype=torch.long)] * eval_env.num_agents)
        return out

    alone = first_resets(False)
    for a, b in zip(alone, first_resets(True), strict=True):
        assert torch.equal(a, b)
    assert not torch.equal(alone[0], alone[1])  # the env's own stream moves on


@pytest.mark.slow
def test_a_single_copy_keeps_its_last_state_until_reset_for_the_videos_last_frame() -> None:
    """The one-copy env that ``ppo-eval``'s video renders: after the step that ends an
    episode the world is still the one that step reached (the video's last frame), and
    ``reset`` starts the next episode as seeded."""
    from ppo_cli.envs.vmas_env import VmasEnv

    env = VmasEnv("balance", {}, 5)
    env.reset(seed=3)
    for _ in range(5):
        step = env.step([np.zeros((), dtype=np.int64) for _ in env.agents])
    assert step.done
    world = env.batch.env.agents[0].state.pos[0].numpy()
    # balance's observation starts with the agent's position
    np.testing.assert_allclose(world, step.obs[0, :2], atol=1e-6)
    first = env.reset(seed=3)[0]
    np.testing.assert_allclose(env.batch.env.agents[0].state.pos[0].numpy(), first[0, :2],
                               atol=1e-6)


@pytest.mark.slow
def test_a_video_replays_the_evaluations_own_batched_episodes() -> None:
    """ppo-eval's VMAS video plays episode j as the evaluation does, copy j % B of a batch
    reset with seed + j // B: each recorded episode is as long as that evaluation episode
    (packages fall at different steps in different copies), its last frame the world that
    ended it."""
    from ppo_cli import video
    from ppo_cli.evaluate import evaluate_batch

    def policy(obs: torch.Tensor, masks: object) -> list[torch.Tensor]:
        lean = (obs.sum(-1) * 7).long() % 9  # a fixed rule of the observation, per agent
        return [lean[:, i] for i in range(obs.shape[1])]

    env = balance()
    lengths = evaluate_batch(policy, env, 3, seed=5).length
    assert len(set(lengths)) > 1, lengths  # copies whose episodes end apart: a real check
    frames = video.record_batch(policy, env, 3, seed=5)
    assert len(frames) == sum(lengths) + 3
    assert frames[0].ndim == 3 and frames[0].shape[-1] == 3
    # eval.max_episode_steps cuts the evaluation's episodes there, and the video's
    cut = evaluate_batch(policy, env, 3, seed=5, max_steps=20).length
    assert len(video.record_batch(policy, env, 3, seed=5, max_steps=20)) == sum(cut) + 3
