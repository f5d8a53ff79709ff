"""ppo_update against a plain reference implementation of the PPO epochs, and the learner's
storage and optimizer settings."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import torch
from gymnasium import spaces

from ppo_cli.config import AlgoConfig, ModelConfig, TrainConfig, validate
from ppo_cli.errors import ConfigError
from ppo_cli.groups import Group
from ppo_cli.learner import GroupLearner
from ppo_cli.networks import ActorCritic
from ppo_cli.update import Batch, explained_variance, ppo_update
from tests.conftest import run_cli


def reference_update(agent, opt, b: Batch, algo: AlgoConfig, clip: float, generator,
                     bounds: tuple[np.ndarray, np.ndarray] | None = None):
    """The PPO epochs written out: shuffled minibatches, normalized advantages, clipped
    surrogate, clipped value loss (squared, or torch's Huber loss), entropy bonus, one clip of
    the global gradient norm (or one per network); with ``bounds`` (a Box's low and high),
    the bounds loss of ``algo.bounds_coef``."""
    n = b.mask.shape[0]
    size = n // algo.num_minibatches
    for _ in range(algo.update_epochs):
        perm = torch.randperm(n, generator=generator)
        for start in range(0, n, size):
            i = perm[start:start + size]
            m = b.mask[i]
            dist = agent.dist(b.actor_in[i], None if b.action_mask is None else b.action_mask[i])
            logp = dist.log_prob(b.actions[i])
            adv = b.advantages[i]
            k = m.sum()
            mean = (adv * m).sum() / k
            std = ((((adv - mean) ** 2) * m).sum() / (k - 1)).sqrt()
            adv = (adv - mean) / (std + 1e-8)
            ratio = (logp - b.logprobs[i]).exp()
            pg = torch.max(-adv * ratio, -adv * ratio.clamp(1 - clip, 1 + clip))
            v = agent.value(b.critic_in[i])
            v_clipped = b.values[i] + (v - b.values[i]).clamp(-clip, clip)
            if algo.value_loss == "huber":
                huber = torch.nn.functional.huber_loss
                vl = torch.max(huber(v, b.returns[i], reduction="none", delta=algo.huber_delta),
                               huber(v_clipped, b.returns[i], reduction="none",
                                     delta=algo.huber_delta))
            else:
                vl = 0.5 * torch.max((v - b.returns[i]) ** 2, (v_clipped - b.returns[i]) ** 2)
            ent = dist.entropy()
            loss = ((pg - algo.ent_coef * ent + algo.vf_coef * vl) * m).sum() / k
            if bounds is not None:  # the mean's squared distance outside [low, high]
                mu = dist.mean
                low, high = (torch.as_tensor(x) for x in bounds)
                out = torch.where(mu > high, mu - high, torch.where(mu < low, low - mu, 0.0))
                loss = loss + algo.bounds_coef * ((out ** 2).sum(-1) * m).sum() / k
            opt.zero_grad()
            loss.backward()
            if algo.separate_grad_clip:
                actor = [*agent.actor_body.parameters(), *agent.head.parameters()]
                torch.nn.utils.clip_grad_norm_(actor, algo.max_grad_norm)
                torch.nn.utils.clip_grad_norm_(list(agent.critic.parameters()),
                                               algo.max_grad_norm)
            else:
                torch.nn.utils.clip_grad_norm_(list(agent.parameters()), algo.max_grad_norm)
            opt.step()


def _batch(n: int, seed: int) -> tuple[ActorCritic, Batch]:
    torch.manual_seed(seed)
    agent = ActorCritic(4, 4, 1, spaces.Discrete(3), ModelConfig(), critic="local")
    obs = torch.randn(n, 4)
    with torch.no_grad():
        dist = agent.dist(obs)
        actions = dist.sample()
        logprobs = dist.log_prob(actions) + 0.3 * torch.randn(n)  # ratios outside the clip
        values = agent.value(obs)
    mask = (torch.rand(n) < 0.8).float()
    batch = Batch(actor_in=obs, critic_in=obs, actions=actions, logprobs=logprobs,
                  advantages=torch.randn(n) * 3 + 1, returns=torch.randn(n) * 2,
                  values=values + 0.5 * torch.randn(n), mask=mask)
    return agent, batch


def _box_batch(model: ModelConfig) -> tuple[ActorCritic, Batch, spaces.Box]:
    """A 2-D Box in [-1, 1] x [0, 2] whose means start past the bounds (the head's bias at 3
    and -2), and a batch of 64 rows with advantages of 0."""
    space = spaces.Box(np.array([-1.0, 0.0], np.float32), np.array([1.0, 2.0], np.float32))
    torch.manual_seed(0)
    agent = ActorCritic(4, 4, 1, space, model, critic="local")
    with torch.no_grad():
        agent.head.mean.bias.copy_(torch.tensor([3.0, -2.0]))
    n = 64
    obs = torch.randn(n, 4)
    with torch.no_grad():
        dist = agent.dist(obs)
        actions = dist.sample()
        logprobs = dist.log_prob(actions)
        values = agent.value(obs)
    batch = Batch(actor_in=obs, critic_in=obs, actions=actions, logprobs=logprobs,
                  advantages=torch.zeros(n), returns=torch.randn(n), values=values,
                  mask=(torch.rand(n) < 0.8).float())
    return agent, batch, space


@pytest.mark.parametrize("sde", [False, True], ids=["gaussian", "gsde"])
def test_the_bounds_loss_equals_the_reference_and_pulls_a_mean_back_inside(sde: bool) -> None:
    # means past the bounds and advantages of 0, so that the policy loss moves nothing: the
    # update with the bounds loss is the written-out one, it moves the means back toward the
    # bounds, and without it the means stay where they were
    agent, batch, space = _box_batch(ModelConfig(sde=sde))
    obs = batch.actor_in

    def means(a: ActorCritic) -> torch.Tensor:
        with torch.no_grad():
            return a.dist(obs).mean

    start = means(agent)
    runs = {}
    for coef in (0.0, 1.0):
        algo = AlgoConfig(update_epochs=2, num_minibatches=2, lr=1e-2, clip_vloss=True,
                          bounds_coef=coef)
        a, ref = copy.deepcopy(agent), copy.deepcopy(agent)
        opt = torch.optim.Adam(a.parameters(), lr=algo.lr, eps=1e-5)
        ref_opt = torch.optim.Adam(ref.parameters(), lr=algo.lr, eps=1e-5)
        ppo_update(a, opt, batch, algo, 0.2, torch.Generator().manual_seed(3))
        reference_update(ref, ref_opt, batch, algo, 0.2, torch.Generator().manual_seed(3),
                         bounds=(space.low, space.high) if coef > 0 else None)
        for (name, p), q in zip(a.named_parameters(), ref.parameters(), strict=True):
            torch.testing.assert_close(p, q, rtol=1e-4, atol=1e-5, msg=name)
        runs[coef] = means(a)

    def past(m: torch.Tensor) -> torch.Tensor:  # per dimension, the mean distance outside
        return torch.stack([(m[:, 0] - 1.0).clamp(min=0).mean(), (-m[:, 1]).clamp(min=0).mean()])

    assert (past(start) > 1.5).all() and (past(runs[1.0]) < past(start) - 0.02).all()
    torch.testing.assert_close(runs[0.0], start)


def test_the_bounds_loss_is_zero_with_a_zero_gradient_where_a_dimension_has_no_bounds(
) -> None:
    # a Box unbounded in its first dimension and bounded in its second: the first adds
    # nothing, however far its mean lies, and gets no gradient (no inf or NaN)
    space = spaces.Box(np.array([-np.inf, 0.0], np.float32), np.array([np.inf, 1.0], np.float32))
    agent = ActorCritic(4, 4, 1, space, ModelConfig(), critic="local")
    mean = torch.tensor([[1e30, 3.0], [-1e30, -2.0]], requires_grad=True)
    excess = agent.head.bounds_excess(torch.distributions.Normal(mean, torch.ones(2, 2)))
    excess.sum().backward()
    torch.testing.assert_close(excess.detach(), torch.tensor([4.0, 4.0]))
    torch.testing.assert_close(mean.grad, torch.tensor([[0.0, 4.0], [0.0, -4.0]]))


@pytest.mark.parametrize("separate,loss", [(False, "mse"), (True, "mse"), (False, "huber")])
def test_update_equals_the_reference_epochs(separate: bool, loss: str) -> None:
    algo = AlgoConfig(update_epochs=3, num_minibatches=4, clip_vloss=True, ent_coef=0.05,
                      vf_coef=0.7, max_grad_norm=0.3, lr=3e-3, separate_grad_clip=separate,
                      value_loss=loss, huber_delta=0.5)
    agent, batch = _batch(64, 0)
    ref = copy.deepcopy(agent)
    opt = torch.optim.Adam(agent.parameters(), lr=algo.lr, eps=1e-5)
    ref_opt = torch.optim.Adam(ref.parameters(), lr=algo.lr, eps=1e-5)
    stats = ppo_update(agent, opt, batch, algo, 0.1, torch.Generator().manual_seed(7))
    reference_update(ref, ref_opt, batch, algo, 0.1, torch.Generator().manual_seed(7))
    for (name, p), q in zip(agent.named_parameters(), ref.parameters(), strict=True):
        torch.testing.assert_close(p, q, rtol=1e-4, atol=1e-5, msg=name)
    assert stats["epochs"] == 3.0 and stats["early_stop"] == 0.0
    assert stats["clipfrac"] > 0.1  # the clip was active
    untouched, _ = _batch(64, 0)
    assert any(not torch.allclose(p, q) for p, q in zip(agent.parameters(),
                                                        untouched.parameters(), strict=True))


@pytest.mark.slow
def test_the_compiled_update_equals_the_reference_and_compiles_once_for_an_annealed_clip(
) -> None:
    # algo.compile: the same epochs through torch.compile; the clipping range changes at every
    # update where it is annealed, which must not compile the step again
    from torch._dynamo.utils import counters

    from ppo_cli.update import compiled_loss

    algo = AlgoConfig(update_epochs=2, num_minibatches=2, clip_vloss=True, ent_coef=0.05,
                      vf_coef=0.7, max_grad_norm=0.3, lr=3e-3, separate_grad_clip=True)
    agent, batch = _batch(64, 0)
    ref = copy.deepcopy(agent)
    opt = torch.optim.Adam(agent.parameters(), lr=algo.lr, eps=1e-5)
    ref_opt = torch.optim.Adam(ref.parameters(), lr=algo.lr, eps=1e-5)
    loss_fn = compiled_loss(torch.device("cpu"))
    counters.clear()
    for clip in (0.1, 0.08):
        stats = ppo_update(agent, opt, batch, algo, clip, torch.Generator().manual_seed(7),
                           loss_fn=loss_fn)
        reference_update(ref, ref_opt, batch, algo, clip, torch.Generator().manual_seed(7))
        for (name, p), q in zip(agent.named_parameters(), ref.parameters(), strict=True):
            torch.testing.assert_close(p, q, rtol=1e-4, atol=1e-5, msg=name)
        assert stats["clipfrac"] > 0.1  # the clip was active
    assert counters["stats"]["unique_graphs"] == 1, counters["stats"]


@pytest.mark.slow
def test_the_compiled_update_with_the_bounds_loss_equals_the_eager_one() -> None:
    # advantages of 0: the actor moves by the bounds loss alone, so a compiled step that lost
    # the coefficient would leave it where the eager one moves it
    from ppo_cli.update import compiled_loss

    agent, batch, _ = _box_batch(ModelConfig())
    algo = AlgoConfig(update_epochs=2, num_minibatches=2, lr=1e-2, clip_vloss=True,
                      bounds_coef=1.0)
    eager = copy.deepcopy(agent)
    bias = agent.head.mean.bias.detach().clone()
    opt = torch.optim.Adam(agent.parameters(), lr=algo.lr, eps=1e-5)
    eager_opt = torch.optim.Adam(eager.parameters(), lr=algo.lr, eps=1e-5)
    ppo_update(agent, opt, batch, algo, 0.2, torch.Generator().manual_seed(3),
               loss_fn=compiled_loss(torch.device("cpu")))
    ppo_update(eager, eager_opt, batch, algo, 0.2, torch.Generator().manual_seed(3))
    for (name, p), q in zip(agent.named_parameters(), eager.parameters(), strict=True):
        torch.testing.assert_close(p, q, rtol=1e-4, atol=1e-5, msg=name)
    assert (agent.head.mean.bias.detach() - bias).abs().min() > 1e-3


def test_compile_without_a_cpu_compiler_is_one_line(tmp_path, monkeypatch) -> None:
    import ppo_cli.update

    monkeypatch.setattr(ppo_cli.update.shutil, "which", lambda name: None)
    p = run_cli(["algo.compile=true", "total_timesteps=256", "env.num_envs=4",
                 "algo.num_steps=64", f"hydra.run.dir={tmp_path / 'run'}"], tmp_path)
    assert p.returncode == 2, p.stderr
    assert p.stderr.strip() == ("ppo-train: error: algo.compile=true: torch.compile builds C++ "
                                "on the CPU and finds no compiler (g++, clang++) on PATH; "
                                "install one, or set algo.compile=false")


def test_separate_clipping_keeps_the_actors_step_whatever_the_critics_gradient() -> None:
    """One joint norm lets a large critic gradient shrink the actor's; clipped per network,
    the actor's gradient is its own (here under the limit, so untouched)."""
    agent, batch = _batch(64, 3)
    batch.returns = batch.returns * 1000  # a critic gradient far above the limit
    seen = {}

    norms = {}
    for separate in (False, True):
        net = copy.deepcopy(agent)

        class Probe(torch.optim.SGD):
            """Records the clipped gradients of the actor and the critic instead of stepping."""

            def __init__(self, model: ActorCritic):
                super().__init__(model.parameters(), lr=0.0)
                self.model = model

            def step(self, closure=None):  # type: ignore[override]
                m = self.model
                seen["actor"] = torch.cat([p.grad.reshape(-1) for p in m.actor_parameters()])
                seen["critic"] = torch.cat([p.grad.reshape(-1) for p in m.critic.parameters()])
                return None

        algo = AlgoConfig(update_epochs=1, num_minibatches=1, max_grad_norm=0.5,
                          separate_grad_clip=separate)
        ppo_update(net, Probe(net), batch, algo, 0.2, torch.Generator().manual_seed(0))
        norms[separate] = (seen["actor"].norm().item(), seen["critic"].norm().item())
    joint_actor, joint_critic = norms[False]
    sep_actor, sep_critic = norms[True]
    assert math.hypot(joint_actor, joint_critic) == pytest.approx(0.5, rel=1e-4)
    assert sep_critic == pytest.approx(0.5, rel=1e-4)
    assert 0.0 < sep_actor < 0.5 and sep_actor > 20 * joint_actor


def test_update_lowers_the_value_loss_and_raises_the_entropy_bonus_term() -> None:
    """With zero advantages the update only fits the critic and follows the entropy bonus."""
    agent, batch = _batch(256, 1)
    batch.advantages = torch.zeros(256)
    batch.mask = torch.ones(256)
    algo = AlgoConfig(update_epochs=10, num_minibatches=1, ent_coef=0.5, lr=1e-2,
                      norm_adv=False)
    with torch.no_grad():
        before_v = ((agent.value(batch.critic_in) - batch.returns) ** 2).mean()
        before_h = agent.dist(batch.actor_in).entropy().mean()
    opt = torch.optim.Adam(agent.parameters(), lr=algo.lr)
    stats = ppo_update(agent, opt, batch, algo, 0.2, torch.Generator().manual_seed(0))
    with torch.no_grad():
        after_v = ((agent.value(batch.critic_in) - batch.returns) ** 2).mean()
        after_h = agent.dist(batch.actor_in).entropy().mean()
    assert after_v < 0.9 * before_v
    assert after_h > before_h - 1e-4 and after_h <= math.log(3) + 1e-6
    assert stats["value_loss"] == pytest.approx(stats["value_loss"])  # finite


def test_explained_variance_against_numpy() -> None:
    rng = np.random.default_rng(0)
    ret = rng.normal(size=50)
    val = ret + rng.normal(scale=0.5, size=50)
    mask = (rng.random(50) < 0.7).astype(np.float32)
    keep = mask > 0
    expected = 1.0 - np.var(ret[keep] - val[keep]) / np.var(ret[keep])
    got = explained_variance(torch.as_tensor(val), torch.as_tensor(ret), torch.as_tensor(mask))
    assert got == pytest.approx(expected, rel=1e-6)
    assert math.isnan(explained_variance(torch.zeros(4), torch.full((4,), 2.0), torch.ones(4)))
    # values backwards: Var[R - V] = 8/3 against Var[R] = 2/3
    assert explained_variance(torch.tensor([3.0, 2.0, 1.0]), torch.tensor([1.0, 2.0, 3.0]),
                              torch.ones(3)) == pytest.approx(-3.0)


def _learner(space: spaces.Space, masked: bool = False) -> GroupLearner:
    cfg = TrainConfig()
    cfg.env.num_envs, cfg.algo.num_steps, cfg.algo.num_minibatches = 2, 4, 1
    cfg.algo.adam_eps = 3e-4
    validate(cfg)
    group = Group("agent", ("a_0", "a_1"), (0, 1))
    return GroupLearner(group, 3, 6, space, masked, cfg, torch.device("cpu"))


def test_learner_optimizer_uses_the_configured_eps() -> None:
    assert _learner(spaces.Discrete(2)).optimizer.param_groups[0]["eps"] == 3e-4


def test_learner_stores_continuous_actions_as_sampled() -> None:
    learner = _learner(spaces.Box(-1.0, 1.0, (2,), np.float32))
    obs = np.random.default_rng(0).normal(size=(2, 2, 3)).astype(np.float32)
    learner.receive(obs, obs.reshape(2, -1), np.ones((2, 2), bool), None)
    actions = learner.act(0)
    assert learner.actions.dtype == torch.float32
    np.testing.assert_array_equal(learner.actions[0].numpy(), actions)
    assert not np.allclose(actions, np.round(actions))


def test_learner_keeps_action_masks_for_the_update(monkeypatch) -> None:
    import ppo_cli.learner as learner_module

    learner = _learner(spaces.Discrete(3), masked=True)
    rng = np.random.default_rng(0)
    seen = []
    monkeypatch.setattr(learner_module, "ppo_update",
                        lambda agent, opt, batch, *a: seen.append(batch) or {})
    masks = []
    for t in range(4):
        obs = rng.normal(size=(2, 2, 3)).astype(np.float32)
        mask = rng.random((2, 2, 3)) < 0.5
        mask[..., 0] = True
        masks.append(mask)
        learner.receive(obs, obs.reshape(2, -1), np.ones((2, 2), bool), mask)
        actions = learner.act(t)
        assert mask[np.arange(2)[:, None], np.arange(2)[None], actions].all()
    learner.receive(obs, obs.reshape(2, -1), np.ones((2, 2), bool), mask)
    z = np.zeros((4, 2, 2), np.float32)
    learner.update(z, z.astype(bool), z.astype(bool), np.zeros((4, 2), bool), 1e-3, 0.2,
                   torch.Generator())
    (batch,) = seen
    assert batch.action_mask is not None
    np.testing.assert_array_equal(batch.action_mask.numpy(), np.stack(masks).reshape(16, 3))


def reference_shared_update(agent, opt, b: Batch, state: torch.Tensor, algo: AlgoConfig,
                            clip: float, generator) -> None:
    """The PPO epochs over minibatches of whole steps, written out: ``k`` rows a step (one per
    agent) that read one state row; the critic runs on the expanded state rows."""
    k = b.critic_shared
    n = b.mask.shape[0] // k
    size = n // algo.num_minibatches
    expanded = state.repeat_interleave(k, dim=0)
    for _ in range(algo.update_epochs):
        perm = torch.randperm(n, generator=generator)
        for start in range(0, n, size):
            steps = perm[start:start + size]
            i = torch.cat([torch.arange(s * k, s * k + k) for s in steps.tolist()])
            m = b.mask[i]
            dist = agent.dist(b.actor_in[i])
            ratio = (dist.log_prob(b.actions[i]) - b.logprobs[i]).exp()
            adv = b.advantages[i]
            mean = (adv * m).sum() / m.sum()
            std = ((((adv - mean) ** 2) * m).sum() / (m.sum() - 1)).sqrt()
            adv = (adv - mean) / (std + 1e-8)
            pg = torch.max(-adv * ratio, -adv * ratio.clamp(1 - clip, 1 + clip))
            vl = 0.5 * (agent.value(expanded[i]) - b.returns[i]) ** 2
            loss = ((pg - algo.ent_coef * dist.entropy() + algo.vf_coef * vl) * m).sum() / m.sum()
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(list(agent.parameters()), algo.max_grad_norm)
            opt.step()


@pytest.mark.parametrize("minibatches,k", [(1, 3), (2, 3), (4, 3), (2, 2)])
def test_minibatches_of_whole_steps_with_a_shared_state_equal_the_reference(
        minibatches: int, k: int) -> None:
    """critic_shared=3: the state is stored once per step and the critic runs once per step;
    minibatches draw whole steps. The same update as the written-out epochs on the expanded
    rows (one minibatch: the whole rollout in its own order)."""
    torch.manual_seed(3)
    steps = 16
    agent = ActorCritic(4, 6, k, spaces.Discrete(3), ModelConfig(), critic="global")
    obs, state = torch.randn(steps * k, 4), torch.randn(steps, 6)
    with torch.no_grad():
        dist = agent.dist(obs)
        actions = dist.sample()
        logprobs = dist.log_prob(actions) + 0.3 * torch.randn(steps * k)
        values = agent.value(state).repeat_interleave(k)
    batch = Batch(actor_in=obs, critic_in=state, critic_shared=k, actions=actions,
                  logprobs=logprobs, advantages=torch.randn(steps * k) * 2,
                  returns=torch.randn(steps * k), values=values,
                  mask=(torch.rand(steps * k) < 0.85).float())
    algo = AlgoConfig(update_epochs=2, num_minibatches=minibatches, clip_vloss=False,
                      ent_coef=0.05, vf_coef=0.7, max_grad_norm=0.5, lr=3e-3)
    ref = copy.deepcopy(agent)
    opt = torch.optim.Adam(agent.parameters(), lr=algo.lr, eps=1e-5)
    ref_opt = torch.optim.Adam(ref.parameters(), lr=algo.lr, eps=1e-5)
    ppo_update(agent, opt, batch, algo, 0.2, torch.Generator().manual_seed(5))
    reference_shared_update(ref, ref_opt, batch, state, algo, 0.2,
                            torch.Generator().manual_seed(5))
    for (name, p), q in zip(agent.named_parameters(), ref.parameters(), strict=True):
        torch.testing.assert_close(p, q, rtol=1e-4, atol=1e-5, msg=name)
    # and the values of some steps are their state's value, once per agent
    some = torch.tensor([5, 0])
    torch.testing.assert_close(batch.values_of(agent, some),
                               agent.value(state[some]).repeat_interleave(k))
    torch.testing.assert_close(batch.values_of(agent, None),
                               agent.value(state).repeat_interleave(k))


def _global_learner(agents: int, **algo: object) -> GroupLearner:
    cfg = TrainConfig()
    cfg.env.num_envs, cfg.algo.num_steps, cfg.algo.critic = 2, 4, "global"
    for key, value in algo.items():
        setattr(cfg.algo, key, value)
    names = [f"a{i}" for i in range(agents)]
    group = Group("agent", tuple(names), tuple(range(agents)))
    return GroupLearner(group, 3, 5, spaces.Discrete(2), False, validate(cfg),
                        torch.device("cpu"))


@pytest.mark.parametrize("agents,algo,shared", [
    (3, {"num_minibatches": 1}, 3),  # one minibatch: whole steps
    (3, {"num_minibatches": 2, "minibatch_by_step": True}, 3),
    (2, {"num_minibatches": 2, "minibatch_by_step": True}, 2),
    (3, {"num_minibatches": 2, "minibatch_by_step": False}, 1),  # minibatches of rows
    (3, {"num_minibatches": 2, "minibatch_by_step": None}, 3),  # null: steps, feed-forward
    (3, {"num_minibatches": 1, "agent_id": True}, 1),  # the state differs per agent
    (1, {"num_minibatches": 1}, 1),  # one agent: nothing to share
])
def test_the_learner_shares_the_state_rows_only_where_minibatches_hold_whole_steps(
        monkeypatch, agents: int, algo: dict, shared: int) -> None:
    import ppo_cli.learner as learner_module

    learner = _global_learner(agents, **algo)
    seen = {}

    def capture(agent, optimizer, batch, algo_cfg, clip, generator, check=None, world=None,
                loss_fn=None):
        seen["batch"] = batch
        return {"policy_loss": 0.0, "value_loss": 0.0, "entropy": 0.0, "approx_kl": 0.0,
                "clipfrac": 0.0, "epochs": 1.0, "early_stop": 0.0}

    monkeypatch.setattr(learner_module, "ppo_update", capture)
    T, E = 4, 2
    learner.state.normal_()
    learner.alive.fill_(1.0)
    zeros = torch.zeros((T, E, agents))
    learner.update(zeros, zeros.bool(), zeros.bool(), torch.zeros((T, E), dtype=torch.bool),
                   1e-3, 0.2, torch.Generator())
    batch = seen["batch"]
    assert batch.critic_shared == shared
    rows = T * E if shared > 1 else T * E * agents
    assert batch.critic_in.shape[0] == rows
    if shared > 1:  # one state row per step, in step order
        torch.testing.assert_close(batch.critic_in, learner.state.reshape(T * E, -1))


def test_a_group_reads_its_own_rows_contiguous_or_not() -> None:
    """A group's rows: a slice (a view) where they are contiguous, an index where not; both
    give exactly the group's agents."""
    from ppo_cli.policy import GroupPolicy

    cfg = validate(TrainConfig())
    obs = torch.arange(4 * 5 * 3, dtype=torch.float32).reshape(4, 5, 3)  # [P, A, D]
    for indices in ([1, 2], [0, 2, 4]):
        group = Group("g", tuple(f"a{i}" for i in indices), tuple(indices))
        policy = GroupPolicy(group, 3, 4, spaces.Discrete(2), cfg, torch.device("cpu"))
        assert isinstance(policy.sel, slice) == (indices == [1, 2])
        torch.testing.assert_close(policy.rows_of(obs), obs[:, indices])


@pytest.mark.parametrize("critic_lr", [None, 4e-3])
def test_the_critic_takes_its_own_learning_rate_annealed_with_the_actors(
        critic_lr: float | None) -> None:
    """algo.critic_lr: the critic's parameters in an Adam group of their own, at critic_lr
    when the actor's is lr and in proportion when the schedule lowers it. Adam's first step
    moves each weight by about its rate, so the largest move of each network shows it."""
    cfg = TrainConfig()
    cfg.env.num_envs, cfg.algo.num_steps, cfg.algo.num_minibatches = 2, 4, 1
    cfg.algo.update_epochs, cfg.algo.lr, cfg.algo.critic_lr = 1, 1e-3, critic_lr
    cfg.algo.max_grad_norm = 1e9
    group = Group("agent", ("a_0", "a_1"), (0, 1))
    learner = GroupLearner(group, 3, 6, spaces.Discrete(2), False, validate(cfg),
                           torch.device("cpu"))
    rng = np.random.default_rng(0)
    for t in range(4):
        obs = rng.normal(size=(2, 2, 3)).astype(np.float32)
        learner.receive(obs, obs.reshape(2, -1), np.ones((2, 2), bool), None)
        learner.act(t)
    learner.receive(obs, obs.reshape(2, -1), np.ones((2, 2), bool), None)
    rewards = rng.normal(size=(4, 2, 2)).astype(np.float32)
    flags = np.zeros((4, 2, 2), bool)
    before = [p.detach().clone() for p in learner.agent.parameters()]
    actor = {id(p) for p in learner.agent.actor_parameters()}
    learner.update(rewards, flags, flags, np.zeros((4, 2), bool), 5e-4, 0.2,
                   torch.Generator().manual_seed(0))  # the schedule at half of lr
    moves = {"actor": 0.0, "critic": 0.0}
    for p, b in zip(learner.agent.parameters(), before, strict=True):
        part = "actor" if id(p) in actor else "critic"
        moves[part] = max(moves[part], float((p.detach() - b).abs().max()))
    want_critic = 5e-4 if critic_lr is None else 2e-3
    assert moves["actor"] == pytest.approx(5e-4, rel=0.05)
    assert moves["critic"] == pytest.approx(want_critic, rel=0.05)
    assert len(learner.optimizer.param_groups) == (1 if critic_lr is None else 2)


def test_a_critic_learning_rate_that_is_not_positive_is_one_line() -> None:
    cfg = TrainConfig()
    cfg.algo.critic_lr = 0.0
    with pytest.raises(ConfigError, match=r"^algo.critic_lr=0.0: must be positive or null$"):
        validate(cfg)
