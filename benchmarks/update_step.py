"""Time of one PPO minibatch step (forward, backward, gradient clipping, Adam) on one thread.

    python benchmarks/update_step.py               # CartPole's shapes: 2 MLPs 64x64, 256 rows
    python benchmarks/update_step.py --rows 12800 --obs 18 --state 72 --actions 9 --agents 4
                                                   # a VMAS navigation minibatch (MAPPO)

Builds the learner's own network and Batch and runs ``ppo_update`` (one epoch of
``--minibatches`` steps) several times; prints milliseconds per minibatch step, the FLOPs of
the two networks' forward and backward passes, and the rate that makes.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import torch

from ppo_cli.config import AlgoConfig, ModelConfig
from ppo_cli.networks import ActorCritic
from ppo_cli.update import Batch, ppo_update


def mlp_macs(sizes: list[int]) -> int:
    return sum(a * b for a, b in zip(sizes[:-1], sizes[1:], strict=True))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rows", type=int, default=256, help="rows per minibatch")
    p.add_argument("--minibatches", type=int, default=4)
    p.add_argument("--obs", type=int, default=4)
    p.add_argument("--state", type=int, default=0, help="global critic input (0: local)")
    p.add_argument("--agents", type=int, default=1)
    p.add_argument("--actions", type=int, default=2)
    p.add_argument("--repeats", type=int, default=50)
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    algo = AlgoConfig(num_minibatches=args.minibatches, update_epochs=1,
                      separate_grad_clip=True, critic="global" if args.state else "local")
    # (runs against older versions of ppo_cli too, to measure before and after)
    shared = args.agents if args.state and args.agents > 1 else 1
    if hasattr(algo, "minibatch_by_step"):
        algo.minibatch_by_step = bool(args.state)
    else:
        shared = 1
    model = ModelConfig()
    agent = ActorCritic(args.obs, args.state or args.obs, args.agents,
                        gym.spaces.Discrete(args.actions), model, critic=algo.critic)
    optimizer = torch.optim.Adam(agent.parameters(), lr=2.5e-4, eps=1e-5, fused=True)
    n = args.rows * args.minibatches
    obs = torch.randn(n, args.obs)
    critic_in = torch.randn(n // shared, args.state) if args.state else obs
    batch = Batch(actor_in=obs, critic_in=critic_in, actions=torch.randint(args.actions, (n,)),
                  logprobs=torch.full((n,), -0.7), advantages=torch.randn(n),
                  returns=torch.randn(n), values=torch.randn(n), mask=torch.ones(n),
                  **({"critic_shared": shared} if shared > 1 else {}))
    g = torch.Generator().manual_seed(0)
    ppo_update(agent, optimizer, batch, algo, 0.2, g)  # warm-up
    t0 = time.perf_counter()
    for _ in range(args.repeats):
        ppo_update(agent, optimizer, batch, algo, 0.2, g)
    ms = (time.perf_counter() - t0) / (args.repeats * args.minibatches) * 1e3
    actor = mlp_macs([args.obs, *model.actor_hidden, args.actions])
    critic = mlp_macs([args.state or args.obs, *model.critic_hidden, 1])
    flops = 6 * args.rows * (actor + critic / shared)  # forward 2, backward 4 per MAC
    print(f"{args.rows} rows: {ms:.3f} ms per minibatch step; {flops / 1e6:.1f} MFLOP "
          f"(forward + backward), {flops / ms / 1e6:.1f} GFLOP/s")


if __name__ == "__main__":
    main()
