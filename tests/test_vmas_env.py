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
from ppo_cli.learner import GroupLearner, joint_actions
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
def test_batched_values_give_the_step_by_step_advantages(monkeypatch, norm_obs: bool) -> None:
    """Values computed for the whole rollout after it (and bootstrap values of the truncated
    copies from their final observations) give the advantages of values computed at every
    step, within float tolerance. The horizon of 10 truncates every copy twice in 25 steps
    and some copies' package falls before it."""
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


def test_a_short_mappo_run_on_vmas_beats_random(tmp_path) -> None:
    """MAPPO on VMAS navigation (2 agents) for a short budget. Measured: random policy
    RANDOM_NAV, a policy that does nothing NOOP_NAV; the trained greedy policy LEARNED_NAV."""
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
    assert s["final_eval"]["return_mean"] > 0.0
