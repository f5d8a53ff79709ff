"""Seeded evaluation episodes for a policy, and the uniformly random baseline."""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from ppo_cli.envs.spaces import sample_action
from ppo_cli.envs.types import AgentEnv
from ppo_cli.groups import Group

# (obs [P, A, D], legal-action mask [P, A, n] or None) -> one array [P, ...] per agent
Policy = Callable[[np.ndarray, np.ndarray | None], Sequence[np.ndarray]]


class Memory(Protocol):
    """What a policy with memory (a recurrent one) is told by whoever plays its episodes: how
    many copies play side by side, where a copy's episode starts anew, and which copies the
    next call acts for (its rows, in that order)."""

    def begin(self, copies: int) -> None: ...

    def restart(self, copies: Sequence[int]) -> None: ...

    def acting(self, copies: Sequence[int]) -> None: ...

    # optional: ``back(copy, agents)``, the agents (a mask over all of them) of ``copy``
    # present again after a step absent, whose state starts anew as in training


def memory_of(policy: Policy) -> Memory | None:
    """The policy's memory, where it has one (:class:`Memory`)."""
    return policy if hasattr(policy, "restart") else None  # type: ignore[return-value]


def group_returns(agent_returns: np.ndarray, group: Group) -> dict[str, float]:
    """From per-episode, per-agent returns ``[N, A]``: a group's return per episode summed over
    its agents (``return_sum``) and averaged over them (``return_mean``), each averaged over
    the episodes."""
    r = agent_returns[:, list(group.indices)]
    return {"return_sum": float(r.sum(1).mean()), "return_mean": float(r.mean(1).mean())}


@dataclass
class EvalResult:
    return_sum: list[float] = field(default_factory=list)  # per episode, sum over agents
    return_mean: list[float] = field(default_factory=list)  # per episode, mean over agents
    length: list[int] = field(default_factory=list)
    agent_returns: list[list[float]] = field(default_factory=list)  # per episode, per agent
    # per episode: it ended at a terminal state (for VMAS: the scenario's done(), which in
    # navigation, transport or dispersion is the task's success) rather than being cut off
    terminated: list[bool] = field(default_factory=list)
    # episodes that the evaluation cut at eval.max_episode_steps, the env having not ended them
    cut: int = 0
    # a turn-based game's evaluation: per episode, the one seat the evaluated policy played
    # (the others' returns are zero there, not the policy's); None: it played every agent
    seats: list[int] | None = None

    @classmethod
    def of(cls, returns: np.ndarray, lengths: np.ndarray, terminated: np.ndarray, cut: int = 0,
           seats: np.ndarray | None = None) -> EvalResult:
        """From per-episode, per-agent returns ``[N, A]``, lengths and terminal flags ``[N]``;
        ``seats [N]``: the seat the evaluated policy played in each episode, whose return is
        then the episode's, summed and averaged over the policy's agents alike."""
        if seats is not None:
            own = returns[np.arange(len(returns)), seats]
            return cls(return_sum=own.tolist(), return_mean=own.tolist(),
                       length=lengths.tolist(), agent_returns=returns.tolist(),
                       terminated=terminated.tolist(), cut=cut, seats=seats.tolist())
        return cls(return_sum=returns.sum(axis=1).tolist(),
                   return_mean=returns.mean(axis=1).tolist(), length=lengths.tolist(),
                   agent_returns=returns.tolist(), terminated=terminated.tolist(), cut=cut)

    @property
    def mean(self) -> float:
        """The headline figure: mean over episodes of the return summed over agents."""
        return float(np.mean(self.return_sum))

    def __add__(self, other: EvalResult) -> EvalResult:
        """This evaluation's episodes followed by ``other``'s."""
        seats = (self.seats + other.seats if self.seats is not None and other.seats is not None
                 else None)
        return EvalResult(self.return_sum + other.return_sum, self.return_mean + other.return_mean,
                          self.length + other.length, self.agent_returns + other.agent_returns,
                          self.terminated + other.terminated, self.cut + other.cut, seats)

    def _group_rows(self, group: Group) -> np.ndarray:
        """Per episode of the group's, its agents' returns: every episode, or in a game the
        episodes the policy played at one of the group's seats, that seat's return alone."""
        per_agent = np.asarray(self.agent_returns)
        if self.seats is None:
            return per_agent[:, list(group.indices)]
        seats = np.asarray(self.seats)
        mine = np.isin(seats, list(group.indices))
        return per_agent[mine, seats[mine]][:, None]

    def group_returns(self, group: Group) -> dict[str, float]:
        if self.seats is None:
            return group_returns(np.asarray(self.agent_returns), group)
        r = self._group_rows(group)
        mean = float(r.mean()) if r.size else float("nan")
        return {"return_sum": mean, "return_mean": mean}

    def summary(self, groups: Sequence[Group] = (), step: int | None = None) -> dict[str, Any]:
        """The one record of an evaluation, wherever it is kept (summary.json's final, best and
        random-policy entries, periodic evaluations, ``ppo-eval``'s report): the headline
        (``return_mean`` / ``return_std``: the return summed over agents, over episodes), the
        spread of the return summed and averaged over agents, the mean length, and each
        group's returns; ``step``: the env step of a periodic evaluation."""
        def stats(x: Sequence[float]) -> dict[str, float]:
            a = np.asarray(x, dtype=float)
            if not a.size:  # a game's seat that no episode of this evaluation played
                return dict.fromkeys(("mean", "std", "min", "max"), float("nan"))
            return {"mean": float(a.mean()), "std": float(a.std()), "min": float(a.min()),
                    "max": float(a.max())}

        out: dict[str, Any] = {} if step is None else {"step": step}
        out.update({
            "episodes": len(self.return_sum),
            "return_mean": self.mean,
            "return_std": float(np.std(self.return_sum)),
            "episode_return_sum": stats(self.return_sum),
            "episode_return_mean": stats(self.return_mean),
            "episode_length_mean": float(np.mean(self.length)),
            # the share of episodes that ended in a terminal state rather than cut off (VMAS
            # navigation: every agent on its goal)
            "terminated_rate": float(np.mean(self.terminated)) if self.terminated else None,
        })
        if self.cut:  # the env ended none of these: they stopped at eval.max_episode_steps
            out["episodes_cut"] = self.cut
        if groups:
            out["groups"] = {g.name: {**self.group_returns(g), "episode_return_sum": stats(
                self._group_rows(g).sum(1).tolist())} for g in groups}
        return out


def evaluate(policy: Policy, envs: Sequence[AgentEnv], episodes: int, seed: int,
             check: Callable[[], None] | None = None, max_steps: int | None = None
             ) -> EvalResult:
    """Run ``episodes`` episodes, episode ``j`` reset with ``seed + j``, on the given copies
    (``check()`` before each step: a stop asked raises there); an episode still running after
    ``max_steps`` steps is cut there (counted in :attr:`EvalResult.cut`).

    Copies step side by side (copy ``k`` plays episodes ``k, k + P, ...``) so that the policy
    sees one batch per step; the result lists episodes in order of ``j``.
    """
    P = min(len(envs), episodes)
    queues = [list(range(k, episodes, P)) for k in range(P)]
    returns = np.zeros((episodes, len(envs[0].agents)))
    lengths = np.zeros(episodes, dtype=np.int64)
    terminated = np.zeros(episodes, dtype=bool)
    current: dict[int, int] = {}
    cut = 0
    obs = np.zeros((P, len(envs[0].agents), envs[0].obs_dim), dtype=np.float32)
    memory = memory_of(policy)
    if memory is not None:
        memory.begin(P)
    back = getattr(memory, "back", None)
    absent = np.zeros((P, len(envs[0].agents)), dtype=bool)  # each copy's, after its last step
    for k in range(P):
        j = queues[k].pop(0)
        current[k] = j
        obs[k] = envs[k].reset(seed=seed + j)[0]
    while current:
        if check is not None:
            check()
        active = sorted(current)
        masks = (np.stack([envs[k].action_mask for k in active])  # type: ignore[misc]
                 if envs[0].has_action_mask else None)
        if memory is not None:
            memory.acting(active)
        actions = policy(obs[active], masks)
        for row, k in enumerate(active):
            s = envs[k].step([x[row] for x in actions])
            j = current[k]
            returns[j] += s.reward
            lengths[j] += 1
            capped = not s.done and max_steps is not None and lengths[j] >= max_steps
            if s.done or capped:
                terminated[j] = s.done and bool(np.any(s.terminated))
                cut += int(capped)
                if queues[k]:
                    current[k] = queues[k].pop(0)
                    obs[k] = envs[k].reset(seed=seed + current[k])[0]
                    absent[k] = False
                    if memory is not None:
                        memory.restart([k])
                else:
                    del current[k]
            else:
                obs[k] = s.obs
                alive = np.asarray(s.alive, dtype=bool)
                if back is not None and (absent[k] & alive).any():
                    back(k, absent[k] & alive)
                absent[k] = ~alive
    return EvalResult.of(returns, lengths, terminated, cut)


def evaluate_batch(policy: Policy, venv: Any, episodes: int, seed: int, first: int = 0,
                   check: Callable[[], None] | None = None, max_steps: int | None = None
                   ) -> EvalResult:
    """Episodes ``first .. first + episodes - 1`` on a batched env (VMAS, or a Gymnasium env's
    own vectorized implementation) of ``B`` copies: episode ``j`` is the first episode of copy
    ``j % B`` after the batch is reset with seed ``seed + j // B``, so that it is the same
    episode whichever call plays it. The copies of a block step as one batch; a copy's later
    episodes are not counted. An episode still running after ``max_steps`` steps is cut there
    (counted in :attr:`EvalResult.cut`)."""
    B, A = venv.num_envs, venv.num_agents
    memory = memory_of(policy)
    returns = np.zeros((episodes, A))
    lengths = np.zeros(episodes, dtype=np.int64)
    terminated = np.zeros(episodes, dtype=bool)
    cut = 0
    for block in range(first // B, (first + episodes - 1) // B + 1):
        # this block's episodes: copy i plays episode block * B + i
        pending = {j - block * B for j in range(max(first, block * B),
                                                min(first + episodes, (block + 1) * B))}
        obs = venv.reset([seed + block])[0]
        if memory is not None:
            memory.begin(B)
            memory.acting(range(B))
        steps = 0
        running: Any = None  # a pending copy's return so far (its first episode's)
        while pending:
            if check is not None:
                check()
            step = venv.step(policy(obs, None))
            steps += 1
            if max_steps is not None:  # on the env's own device: no copy to the host per step
                running = step.reward if running is None else running + step.reward
            if memory is not None:  # the copies that ended began their next episode
                memory.restart([e.index for e in step.episodes])
            for e in step.episodes:
                if e.index in pending:
                    pending.discard(e.index)
                    j = block * B + e.index - first
                    returns[j], lengths[j], terminated[j] = e.returns, e.length, e.terminated
            if max_steps is not None and steps >= max_steps and pending:
                so_far = np.asarray(running.cpu() if hasattr(running, "cpu") else running,
                                    dtype=np.float64)  # a tensor (VMAS) or numpy
                for i in sorted(pending):
                    j = block * B + i - first
                    returns[j], lengths[j] = so_far[i], steps
                cut += len(pending)
                pending = set()
            obs = step.obs
    return EvalResult.of(returns, lengths, terminated, cut)


# copies of a batched evaluation env: episodes are played in blocks of this many
EVAL_BLOCK = 100


class Evaluator:
    """Seeded evaluation episodes of one env config: ``copies`` env copies stepping side by side
    (:func:`evaluate`, episode ``j`` reset with ``seed + j``), or, where the env evaluates in
    a batch (:func:`~ppo_cli.envs.evaluates_in_batch`: VMAS, ``env.vectorization=native``),
    one vector env of ``EVAL_BLOCK`` copies on ``device`` (:func:`evaluate_batch`).
    ``max_steps``: where an episode that the env has not ended is cut
    (``eval.max_episode_steps``)."""

    def __init__(self, env_cfg: Any, copies: int, device: Any = "cpu",
                 max_steps: int | None = None):
        from ppo_cli.envs import evaluates_in_batch, make_env, make_vector_env

        self.batch = (make_vector_env(env_cfg, EVAL_BLOCK, device)
                      if evaluates_in_batch(env_cfg) else None)
        self.copies = [] if self.batch is not None else [make_env(env_cfg)
                                                           for _ in range(copies)]
        first = self.batch if self.batch is not None else self.copies[0]
        self.agents: list[str] = list(first.agents)
        self.observation_spaces = first.observation_spaces
        self.action_spaces = first.action_spaces
        self.check: Callable[[], None] | None = None  # before each step (a stop asked raises)
        self.max_steps = max_steps

    def __call__(self, policy: Policy, episodes: int, seed: int, first: int = 0) -> EvalResult:
        """Episodes ``first .. first + episodes - 1`` of the evaluation seeded with ``seed``."""
        if self.batch is not None:
            return evaluate_batch(policy, self.batch, episodes, seed, first, self.check,
                                  self.max_steps)
        return evaluate(policy, self.copies, episodes, seed + first, self.check, self.max_steps)

    def close(self) -> None:
        for env in [self.batch] if self.batch is not None else self.copies:
            env.close()


def random_policy(action_spaces: Sequence[gym.Space[Any]], seed: int) -> Policy:
    """Uniformly random (legal, where masked) actions for every agent, from copies of the
    agents' spaces seeded with ``seed + i``."""
    spaces = [copy.deepcopy(space) for space in action_spaces]
    for i, space in enumerate(spaces):
        space.seed(seed + i)

    def act(obs: np.ndarray, masks: np.ndarray | None) -> list[np.ndarray]:
        out = []
        for i, space in enumerate(spaces):
            n = int(getattr(space, "n", 0))
            out.append(np.array([sample_action(space, None if masks is None else masks[p, i, :n])
                                 for p in range(len(obs))]))
        return out

    return act
