"""How often a trained policy makes each move, greedy and sampled, on a discrete action space.

    python benchmarks/action_counts.py RUN_DIR [--checkpoint last] [--episodes 4] [--seed 1000]

It loads the run's checkpoint through ``ppo_cli.runs``, plays ``--episodes`` episodes of the
run's own env once with the greedy actions and once with sampled ones (episode ``j`` reset
with ``seed + j``, as the evaluations do; torch seeded with ``seed``), and prints each mode's
mean return (summed over agents) and the share of every move over all agents and steps. A
greedy policy that makes one move everywhere while the sampled one scores (pistonball:
docs/benchmarks.md) shows here as a share of 1.00.
"""

from __future__ import annotations

import argparse
import collections
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from ppo_cli.games import make_evaluator
from ppo_cli.runs import checkpoint_path, load_agents, load_checkpoint


class Counting:
    """A policy that counts the moves of the one it wraps (and passes its memory calls on)."""

    def __init__(self, policy: Any):
        self.policy, self.counts = policy, collections.Counter()

    def __call__(self, obs: np.ndarray, masks: np.ndarray | None) -> list[np.ndarray]:
        actions = self.policy(obs, masks)
        for a in actions:
            self.counts.update(np.asarray(a).reshape(-1).tolist())
        return actions

    def __getattr__(self, name: str) -> Any:  # begin / restart / acting of a recurrent policy
        if name == "policy":  # not set yet (a copy being built): no recursion through it
            raise AttributeError(name)
        return getattr(self.policy, name)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run_dir", type=Path)
    p.add_argument("--checkpoint", default="last")
    p.add_argument("--episodes", type=int, default=4)
    p.add_argument("--seed", type=int, default=1000)
    args = p.parse_args()
    agents = load_agents(load_checkpoint(checkpoint_path(args.run_dir, args.checkpoint)))
    cfg = agents.config
    ev = make_evaluator(cfg.env, min(args.episodes, 4), max_steps=cfg.eval.max_episode_steps)
    try:
        spaces = [ev.action_spaces[a] for a in ev.agents]
        if not all(isinstance(s, gym.spaces.Discrete) for s in spaces):
            sys.exit(f"{args.run_dir}: action spaces {sorted(set(map(str, spaces)))}; only "
                     "Discrete moves are counted")
        moves = range(max(int(s.start) + int(s.n) for s in spaces))
        for deterministic in (True, False):
            torch.manual_seed(args.seed)  # the sampled moves, the same on every call
            policy = Counting(agents.policy(deterministic))
            result = ev(policy, args.episodes, args.seed)
            total = sum(policy.counts.values())
            shares = ", ".join(f"move {k}: {policy.counts[k] / total:.3f}" for k in moves)
            print(f"{'greedy' if deterministic else 'sampled'}: return "
                  f"{np.mean(result.return_sum):.2f} over {args.episodes} episodes; {total} "
                  f"moves: {shares}")
    finally:
        ev.close()


if __name__ == "__main__":
    main()
