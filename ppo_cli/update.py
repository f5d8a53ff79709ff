"""The PPO loss (pure functions) and the minibatch epochs over one rollout."""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import nn
from torch.distributions import Distribution

from ppo_cli.config import AlgoConfig
from ppo_cli.distributed import World
from ppo_cli.errors import ConfigError
from ppo_cli.networks import ActorCritic, BoxHead


def masked_mean(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean over the rows where ``mask`` is 1 (absent agents are padding)."""
    return (x * mask).sum() / mask.sum().clamp(min=1.0)


def policy_loss(
    new_logprob: torch.Tensor,
    old_logprob: torch.Tensor,
    advantages: torch.Tensor,
    clip_coef: float | torch.Tensor | None,
    mask: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Clipped surrogate ``-min(r A, clip(r, 1-eps, 1+eps) A)``; ``clip_coef=None``: ``-r A``
    (``clip_coef`` a float, or a 0-dim tensor).

    Returns ``(loss, approx_kl, clipfrac)``; ``approx_kl`` is the ``(r - 1) - log r``
    estimator, ``clipfrac`` the share of rows whose ratio left ``[1-eps, 1+eps]``.
    """
    log_ratio = new_logprob - old_logprob
    ratio = log_ratio.exp()
    surrogate = -advantages * ratio
    if clip_coef is not None:
        clipped = -advantages * ratio.clamp(1.0 - clip_coef, 1.0 + clip_coef)  # type: ignore[arg-type]
        surrogate = torch.max(surrogate, clipped)
        clipfrac = masked_mean(((ratio - 1.0).abs() > clip_coef).float(), mask)
    else:
        clipfrac = torch.zeros((), device=ratio.device)
    with torch.no_grad():
        approx_kl = masked_mean((ratio - 1.0) - log_ratio, mask)
    return masked_mean(surrogate, mask), approx_kl, clipfrac


def huber(error: torch.Tensor, delta: float) -> torch.Tensor:
    """``0.5 e^2`` for ``|e| <= delta``, ``delta (|e| - delta / 2)`` beyond."""
    a = error.abs()
    return torch.where(a <= delta, 0.5 * error**2, delta * (a - 0.5 * delta))


def value_loss(
    new_values: torch.Tensor,
    old_values: torch.Tensor,
    returns: torch.Tensor,
    clip_coef: float | torch.Tensor | None,
    mask: torch.Tensor,
    huber_delta: float | None = None,
) -> torch.Tensor:
    """``0.5 (V - R)^2`` (or its Huber form with ``huber_delta``); with ``clip_coef``, the max
    with the loss of V clipped around old V."""

    def loss_of(v: torch.Tensor) -> torch.Tensor:
        return 0.5 * (v - returns) ** 2 if huber_delta is None else huber(v - returns, huber_delta)

    loss = loss_of(new_values)
    if clip_coef is not None:
        clipped = old_values + (new_values - old_values).clamp(-clip_coef, clip_coef)  # type: ignore[arg-type]
        loss = torch.max(loss, loss_of(clipped))
    return masked_mean(loss, mask)


def normalize(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """``(x - mean) / (std + 1e-8)`` with mean and (unbiased) std over the masked rows."""
    n = mask.sum().clamp(min=1.0)
    mean = (x * mask).sum() / n
    var = (((x - mean) ** 2) * mask).sum() / (n - 1.0).clamp(min=1.0)
    return (x - mean) / (var.sqrt() + 1e-8)


def explained_variance(values: torch.Tensor, returns: torch.Tensor, mask: torch.Tensor) -> float:
    """1 - Var[R - V] / Var[R] over the masked rows (nan when the returns are constant)."""
    keep = mask > 0
    y, v = returns[keep], values[keep]
    var_y = y.var(unbiased=False)
    return float("nan") if var_y == 0 else float(1.0 - (y - v).var(unbiased=False) / var_y)


def clip_grad_norm(params: list[nn.Parameter], max_norm: float) -> torch.Tensor:
    """What ``torch.nn.utils.clip_grad_norm_`` does (gradients scaled by ``max_norm / (norm +
    1e-6)`` where that is below 1), in four tensor ops: on the CPU, torch's own runs one norm
    per parameter from Python, which costs more than the norms. Returns the total norm."""
    grads = [p.grad for p in params if p.grad is not None]
    if not grads:
        return torch.zeros(())
    total = torch.linalg.vector_norm(torch.stack(torch._foreach_norm(grads, 2.0)), 2.0)
    torch._foreach_mul_(grads, torch.clamp(max_norm / (total + 1e-6), max=1.0))
    return total


def take(x: torch.Tensor, idx: torch.Tensor | None) -> torch.Tensor:
    """The rows ``idx`` of ``x`` (all of them, in their order, when None); ``index_select``
    copies the same rows as ``x[idx]`` at a fraction of its cost on the CPU."""
    return x if idx is None else x.index_select(0, idx)


def bounds_excess(agent: ActorCritic, dist: object) -> torch.Tensor | None:
    """The means' squared distances outside the action bounds, where the actor's head is a
    Gaussian's (:class:`~ppo_cli.networks.BoxHead`); None for a discrete head."""
    head = agent.head
    if isinstance(head, BoxHead) and isinstance(dist, Distribution):
        return head.bounds_excess(dist)
    return None


@dataclass
class Sequences:
    """A recurrent policy's batch: its rows are sequences of ``length`` consecutive rows (one
    agent's steps in one env copy, no episode starting after the first), each run from the
    states it starts from: those stored at its first step, zeros where an episode starts
    there (:class:`ppo_cli.learner.Pieces`)."""

    length: int
    actor_state: torch.Tensor  # [C, k, H] each sequence starts from
    critic_state: torch.Tensor  # [C, k, H]

    def time_major(self, x: torch.Tensor, steps: torch.Tensor | None) -> torch.Tensor:
        """Rows ``[C * L, ...]`` -> the sequences ``steps`` (all when None), ``[L, B, ...]``."""
        x = x.reshape(-1, self.length, *x.shape[1:])
        return take(x, steps).transpose(0, 1)

    def select(self, x: torch.Tensor, steps: torch.Tensor | None) -> torch.Tensor:
        return take(x, steps)


def row_major(x: torch.Tensor) -> torch.Tensor:
    """``[L, B]`` outputs -> rows in the batch's order (sequence by sequence)."""
    return x.transpose(0, 1).reshape(-1)


@dataclass
class Batch:
    """One rollout as flat rows ``[N]`` (``N = T * E * A``); values in the critic's space."""

    actor_in: torch.Tensor
    critic_in: torch.Tensor
    actions: torch.Tensor
    logprobs: torch.Tensor
    advantages: torch.Tensor
    returns: torch.Tensor
    values: torch.Tensor
    mask: torch.Tensor
    action_mask: torch.Tensor | None = None  # [N, n] legal actions, where the env masks
    # > 1: critic_in holds one row per env step, shared by that step's ``critic_shared``
    # consecutive rows (a global critic without agent ids sees the same input for every agent
    # of a step), so the critic runs once per step; minibatches then hold whole steps
    critic_shared: int = 1
    # a recurrent policy's sequences (rows grouped by ``sequences.length``); minibatches then
    # draw whole sequences
    sequences: Sequences | None = None

    @property
    def unit(self) -> int:
        """Rows per unit that minibatches draw: a sequence, a step's agents, or one row."""
        return self.critic_shared if self.sequences is None else self.sequences.length

    def values_of(self, agent: ActorCritic, steps: torch.Tensor | None) -> torch.Tensor:
        """The critic's values of the rows of ``steps`` (units of :attr:`unit` rows; all
        rows when None)."""
        seq = self.sequences
        if seq is not None:
            v, _ = agent.value_sequence(seq.time_major(self.critic_in, steps),
                                        seq.select(seq.critic_state, steps), None)
            return row_major(v)
        v = agent.value(take(self.critic_in, steps))
        k = self.critic_shared
        return v if k == 1 else v.unsqueeze(-1).expand(-1, k).reshape(-1)

    def policy_of(self, agent: ActorCritic, steps: torch.Tensor | None,
                  idx: torch.Tensor | None, bounds: bool = False
                  ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """The current policy's log-probabilities of the stored actions and its entropies, of
        the rows ``idx`` (the units ``steps``; all rows when None); with ``bounds``, also its
        means' squared distances outside the action bounds (a Gaussian head's
        ``bounds_excess``), else None."""
        seq = self.sequences
        if seq is None:
            legal = None if self.action_mask is None else take(self.action_mask, idx)
            dist = agent.dist(take(self.actor_in, idx), legal)
            excess = bounds_excess(agent, dist) if bounds else None
            return dist.log_prob(take(self.actions, idx)), dist.entropy(), excess
        legal = (None if self.action_mask is None
                 else seq.time_major(self.action_mask, steps))
        dist, _ = agent.dist_sequence(seq.time_major(self.actor_in, steps),
                                      seq.select(seq.actor_state, steps), None, legal)
        excess = bounds_excess(agent, dist) if bounds else None
        excess = None if excess is None else row_major(excess)
        return (row_major(dist.log_prob(seq.time_major(self.actions, steps))),
                row_major(dist.entropy()), excess)


def minibatches(batch: Batch, num_minibatches: int, generator: torch.Generator
                ) -> list[tuple[torch.Tensor | None, torch.Tensor | None]]:
    """One epoch's minibatches as ``(units, rows)``: the shuffled units (of ``batch.unit``
    rows: a sequence, a step's agents, or one row) split in ``num_minibatches`` equal parts (a
    recurrent policy's sequences vary in number: parts within one), and the rows they hold;
    one minibatch is the whole rollout in its own order, ``(None, None)`` (a shuffle changes no
    sum but the rounding, and costs a gather of every row per epoch)."""
    if num_minibatches == 1:
        return [(None, None)]
    k, device = batch.unit, batch.mask.device
    perm = torch.randperm(batch.mask.shape[0] // k, generator=generator).to(device)
    within = torch.arange(k, device=device)
    return [(steps, steps if k == 1 else (steps[:, None] * k + within).reshape(-1))
            for steps in torch.tensor_split(perm, num_minibatches)]


def rank_moments(world: World, parts: list[tuple[torch.Tensor, torch.Tensor]]) -> torch.Tensor:
    """A data-parallel epoch: per minibatch ``(advantages, mask)`` of this rank, the count, sum
    and sum of squares of the masked advantages over every rank's rows, ``[M, 3]`` (float64),
    in one collective for the whole epoch."""
    local = [torch.stack([m.sum(), (a * m).sum(), (a * a * m).sum()]).to(torch.float64)
             for a, m in parts]
    return world.sum(torch.stack(local))


def ranks_step(adv: torch.Tensor, mask: torch.Tensor, moments: torch.Tensor, norm_adv: bool
               ) -> tuple[torch.Tensor, torch.Tensor]:
    """A data-parallel minibatch step: this rank's advantages (normalized with the mean and
    unbiased std of every rank's masked rows, where ``norm_adv``; ``moments``: their count,
    sum and sum of squares) and its share ``n_r / n`` of the ranks' masked rows. Each rank's
    loss is a mean over its own rows: scaled by its share, the gradients summed over the
    ranks are those of the mean over all their rows."""
    n, s1, s2 = moments
    n_r = mask.sum().to(torch.float64)
    share = (n_r / n.clamp(min=1.0)).to(adv.dtype)
    if not norm_adv:
        return adv, share
    mean = s1 / n.clamp(min=1.0)
    var = ((s2 - n * mean**2) / (n - 1.0).clamp(min=1.0)).clamp(min=0.0)
    return ((adv.to(torch.float64) - mean) / (var.sqrt() + 1e-8)).to(adv.dtype), share


def minibatch_loss(
    agent: ActorCritic,
    batch: Batch,
    steps: torch.Tensor | None,
    idx: torch.Tensor | None,
    adv: torch.Tensor,
    mask: torch.Tensor,
    clip_coef: float | torch.Tensor | None,
    vclip: float | torch.Tensor | None,
    delta: float | None,
    ent_coef: float,
    vf_coef: float,
    bounds_coef: float = 0.0,
) -> tuple[torch.Tensor, torch.Tensor]:
    """One minibatch step's loss and its statistics ``[policy_loss, value_loss, entropy,
    approx_kl, clipfrac]``: the rows ``idx`` (the units ``steps``; all rows when None), their
    advantages ``adv`` (normalized as the step wants) and ``mask``. The forward passes and the
    loss terms, and nothing else, so that ``torch.compile`` can take the whole of it
    (``algo.compile``)."""

    new_logprob, entropies, excess = batch.policy_of(agent, steps, idx, bounds_coef > 0)
    pg_loss, approx_kl, clipfrac = policy_loss(
        new_logprob, take(batch.logprobs, idx), adv, clip_coef, mask)
    v_loss = value_loss(batch.values_of(agent, steps), take(batch.values, idx),
                        take(batch.returns, idx), vclip, mask, delta)
    entropy = masked_mean(entropies, mask)
    loss = pg_loss - ent_coef * entropy + vf_coef * v_loss
    if excess is not None:
        loss = loss + bounds_coef * masked_mean(excess, mask)
    return loss, torch.stack([pg_loss, v_loss, entropy, approx_kl, clipfrac])


LossFn = Callable[..., tuple[torch.Tensor, torch.Tensor]]


def compiled_loss(device: torch.device) -> LossFn:
    """:func:`minibatch_loss` through ``torch.compile`` (inductor): its forward passes, loss
    terms and their backward as a few fused kernels. Compiled on the first step (seconds to
    a minute on the CPU) and again for each new minibatch shape or learner. On the CPU,
    inductor builds C++: a :class:`ConfigError` where no compiler is on PATH."""
    if device.type == "cpu":
        compilers = [c for c in (os.environ.get("CXX"), "g++", "clang++") if c]
        if not any(shutil.which(c) for c in compilers):
            raise ConfigError("algo.compile=true: torch.compile builds C++ on the CPU and "
                              f"finds no compiler ({', '.join(compilers)}) on PATH; install "
                              "one, or set algo.compile=false")
    return torch.compile(minibatch_loss)


def ppo_update(
    agent: ActorCritic,
    optimizer: torch.optim.Optimizer,
    batch: Batch,
    algo: AlgoConfig,
    clip_coef: float | None,
    generator: torch.Generator,
    check: Callable[[], None] | None = None,
    world: World | None = None,
    loss_fn: LossFn = minibatch_loss,
) -> dict[str, float]:
    """``algo.update_epochs`` passes of shuffled minibatches; ``check()`` before each step
    (it raises to abandon the update: a stop asked). ``world``: the ranks of a data-parallel
    run (:mod:`ppo_cli.distributed`), each with its own rows: every step is the step of the
    ranks' minibatches together (:func:`ranks_step`); the statistics returned are this
    rank's. ``loss_fn``: :func:`minibatch_loss`, or its compiled form (:func:`compiled_loss`),
    which takes the clipping ranges as tensors so that an annealed range compiles once.

    Returns the means over all minibatch steps taken, ``epochs`` (full passes completed) and
    ``early_stop`` (1 when ``target_kl`` ended the update).
    """
    vclip = clip_coef if algo.clip_vloss else None
    clips: list[float | torch.Tensor | None] = [clip_coef, vclip]
    if loss_fn is not minibatch_loss:
        clips = [None if c is None else torch.tensor(c, device=batch.mask.device)
                 for c in clips]
    names = ("policy_loss", "value_loss", "entropy", "approx_kl", "clipfrac")
    stats: list[torch.Tensor] = []  # one row of the five per step; read back once at the end
    delta = algo.huber_delta if algo.value_loss == "huber" else None
    # one gradient norm over all parameters, or the actor's and the critic's each on its own
    clip_groups = ([agent.actor_parameters(), agent.critic_parameters()]
                   if algo.separate_grad_clip else [list(agent.parameters())])
    ranks = world if world is not None and world.active else None
    epochs = 0
    stop = False
    for _ in range(algo.update_epochs):
        parts = minibatches(batch, algo.num_minibatches, generator)
        moments = (rank_moments(ranks, [(take(batch.advantages, i), take(batch.mask, i))
                                        for _, i in parts])
                   if ranks is not None else None)
        for m, (steps, idx) in enumerate(parts):
            if check is not None:
                check()
            mask, adv = take(batch.mask, idx), take(batch.advantages, idx)
            share = None  # this rank's part of the ranks' rows
            if moments is not None:
                adv, share = ranks_step(adv, mask, moments[m], algo.norm_adv)
            elif algo.norm_adv:
                adv = normalize(adv, mask)
            loss, terms = loss_fn(agent, batch, steps, idx, adv, mask, *clips, delta,
                                  algo.ent_coef, algo.vf_coef, algo.bounds_coef)
            if algo.target_kl is not None:
                # a data-parallel run decides on the KL over every rank's rows
                kl = (ranks.sum(terms[3] * share) if ranks is not None and share is not None
                      else terms[3])
                if kl.item() > algo.target_kl:
                    stop = True  # the policy moved far enough: skip this and later steps
                    break
            optimizer.zero_grad()
            (loss if share is None else loss * share).backward()
            if ranks is not None:
                ranks.grads(agent.parameters())
            for part in clip_groups:
                clip_grad_norm(part, algo.max_grad_norm)
            optimizer.step()
            stats.append(terms.detach())
        if stop:
            break
        epochs += 1
    means = torch.stack(stats).mean(0).tolist() if stats else [float("nan")] * len(names)
    out = dict(zip(names, means, strict=True))
    out["epochs"] = float(epochs)
    out["early_stop"] = float(stop)
    return out
