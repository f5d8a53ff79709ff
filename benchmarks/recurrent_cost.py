"""What a recurrent policy costs: the update's and the rollout's time per env step, recurrent
against the MLP, on one thread, with the same preset values.

    python benchmarks/recurrent_cost.py                         # env=cartpole_novel
    python benchmarks/recurrent_cost.py --preset algo=rmappo env=simple_spread

For each model (``model.recurrent`` = the preset's, and null), builds the trainer's learner
for the composed config and collects rollouts on the preset's envs as the trainer does
(actions, env steps, bootstrap, episode ends), with ``update()`` after each, over the
preset's whole budget (``--steps`` for less), so that the episodes lengthen as the policies
learn, as they do in a training run. The two models take turns, ``--block`` rollouts each,
so that a machine that slows down or speeds up during the run slows both alike. Prints
microseconds per env step of the rollout's acting and of the update, the ratio of the
recurrent update's time to the MLP's over the run, and the spread of that ratio over the
turns (each turn's ratio against the MLP's neighbouring turn), and the recurrent layers'
own share: their forward and backward alone (``torch.nn.LSTM`` / ``GRU`` on the sequences'
shapes that each update drew, times the epochs: each epoch runs every sequence once), the part
of the update that no rearrangement of the rest can remove.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import statistics
import time

import torch

from ppo_cli.api import compose
from ppo_cli.config import TrainConfig
from ppo_cli.envs import make_vector_env
from ppo_cli.groups import make_groups
from ppo_cli.learner import Pieces, make_learners


class Runner:
    """One model's envs and learners, stepped a few rollouts at a time."""

    def __init__(self, cfg: TrainConfig):
        self.cfg = cfg
        torch.manual_seed(cfg.seed)
        self.envs = make_vector_env(cfg.env)
        envs = self.envs
        groups = make_groups(envs.agents, envs.observation_spaces, envs.action_spaces,
                             cfg.algo.parameter_sharing, cfg.algo.groups)
        self.learners = make_learners(envs, groups, cfg, torch.device("cpu"))
        obs, state, alive = envs.reset([cfg.seed + i for i in range(cfg.env.num_envs)])
        for g in self.learners:
            g.receive(obs, state, alive, envs.action_mask)
        self.generator = torch.Generator().manual_seed(cfg.seed)
        # per learner, how many updates drew each (length, sequences) batch shape
        self.shapes: list[collections.Counter[tuple[int, int]]] = [
            collections.Counter() for _ in self.learners]

    def rollouts(self, n: int) -> tuple[float, float]:
        """(acting, update) seconds of ``n`` rollouts, each followed by its update."""
        cfg, envs = self.cfg, self.envs
        T, E, A = cfg.algo.num_steps, cfg.env.num_envs, envs.num_agents
        acting = updating = 0.0
        for _ in range(n):
            rew = torch.zeros(T, E, A)
            term = torch.zeros(T, E, A, dtype=torch.bool)
            trunc = torch.zeros(T, E, A, dtype=torch.bool)
            done = torch.zeros(T, E, dtype=torch.bool)
            for t in range(T):
                start = time.perf_counter()
                actions: list = [None] * A
                for g in self.learners:
                    a = g.act(t).numpy()
                    for j, i in enumerate(g.group.indices):
                        actions[i] = a[:, j]
                acting += time.perf_counter() - start
                step = envs.step(actions)
                rew[t], term[t] = torch.as_tensor(step.reward), torch.as_tensor(step.terminated)
                trunc[t], done[t] = torch.as_tensor(step.truncated), torch.as_tensor(step.done)
                ended = term[t] | trunc[t] | done[t][:, None]
                for g in self.learners:
                    if trunc[t][:, g.sel].any():
                        g.bootstrap(t, step.final_obs, step.final_state)
                    g.receive(step.obs, step.state, step.alive, envs.action_mask, ended)
            for g, shapes in zip(self.learners, self.shapes, strict=True):
                if g.recurrent:
                    length = cfg.algo.chunk_length or T
                    shapes[(length, len(Pieces(g.starts, length).begin))] += 1
            start = time.perf_counter()
            for g in self.learners:
                g.update(rew, term, trunc, done, cfg.algo.lr, cfg.algo.clip_coef,
                         self.generator)
            updating += time.perf_counter() - start
        return acting, updating


def layer_seconds(runner: Runner, repeats: int = 5) -> float:
    """Seconds that the recurrent layers' forward and backward alone take over the run's
    updates: each learner's layers on each distinct ``(length, sequences)`` shape that its
    updates drew, timed ``repeats`` times on random inputs, weighted by how often it was
    drawn, times the epochs."""
    total = 0.0
    for g, shapes in zip(runner.learners, runner.shapes, strict=True):
        layers = [m.rnn for m in (g.agent.actor_memory, g.agent.critic_memory) if m is not None]
        for (length, n), times in shapes.items():
            per = []
            for _ in range(repeats):
                start = time.perf_counter()
                for rnn in layers:
                    x = torch.randn(length, n, rnn.input_size, requires_grad=True)
                    y, _ = rnn(x)
                    y.sum().backward()
                per.append(time.perf_counter() - start)
            total += statistics.median(per) * times * runner.cfg.algo.update_epochs
    return total


def mean_sequences(runner: Runner) -> float:
    """Sequences per update, on average over the learners' updates."""
    drawn = sum(runner.shapes, collections.Counter())
    return sum(n * times for (_, n), times in drawn.items()) / max(sum(drawn.values()), 1)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--preset", nargs="*", default=["env=cartpole_novel"],
                   help="ppo-train overrides (default: env=cartpole_novel)")
    p.add_argument("--steps", type=int, default=None,
                   help="env steps per model (default: the preset's total_timesteps)")
    p.add_argument("--block", type=int, default=10, help="rollouts per turn")
    args = p.parse_args()
    torch.set_num_threads(1)
    cfg = compose(args.preset)
    if cfg.model.recurrent is None:
        raise SystemExit(f"{' '.join(args.preset)}: not a recurrent preset")
    per_rollout = cfg.algo.num_steps * cfg.env.num_envs
    total = (args.steps or cfg.total_timesteps) // per_rollout
    names = (cfg.model.recurrent, "mlp")
    runners = {cfg.model.recurrent: Runner(cfg),
               "mlp": Runner(dataclasses.replace(
                   cfg, model=dataclasses.replace(cfg.model, recurrent=None)))}
    for r in runners.values():  # a warm-up rollout each, not counted
        r.rollouts(1)
        for shapes in r.shapes:
            shapes.clear()
    sums = {n: [0.0, 0.0] for n in names}
    turns: dict[str, list[float]] = {n: [] for n in names}
    done = 0
    while done < total:
        k = min(args.block, total - done)
        for n in names:
            act, upd = runners[n].rollouts(k)
            sums[n][0] += act
            sums[n][1] += upd
            turns[n].append(upd)
        done += k
    for r in runners.values():
        r.envs.close()
    steps = done * per_rollout
    layers = layer_seconds(runners[names[0]])
    print(f"{' '.join(args.preset)}: {done} rollouts of {cfg.algo.num_steps} x "
          f"{cfg.env.num_envs} env steps per model ({steps} env steps), "
          f"{cfg.algo.update_epochs} epochs x {cfg.algo.num_minibatches} minibatches, "
          f"chunk_length={cfg.algo.chunk_length}, turns of {args.block} rollouts")
    print("| model | acting (us / env step) | update (us / env step) |")
    print("|---|---|---|")
    for n in names:
        print(f"| {n} | {sums[n][0] / steps * 1e6:.1f} | {sums[n][1] / steps * 1e6:.1f} |")
    rec, mlp = sums[names[0]], sums["mlp"]
    ratios = [a / b for a, b in zip(turns[names[0]], turns["mlp"], strict=True)]
    print(f"recurrent / MLP over the run: update {rec[1] / mlp[1]:.2f}x, acting "
          f"{rec[0] / mlp[0]:.2f}x; update ratio per turn: median "
          f"{statistics.median(ratios):.2f}x, range {min(ratios):.2f}-{max(ratios):.2f}x")
    print(f"the recurrent layers' forward and backward alone: {layers / steps * 1e6:.1f} us / "
          f"env step ({layers / mlp[1]:.2f}x the MLP's whole update), on "
          f"{mean_sequences(runners[names[0]]):.1f} sequences of "
          f"{cfg.algo.chunk_length or cfg.algo.num_steps} steps per update on average")


if __name__ == "__main__":
    main()
