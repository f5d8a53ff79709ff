"""Time of one PPO minibatch step (forward, backward, gradient clipping, Adam) on one thread.

    python benchmarks/update_step.py               # CartPole's shapes: 2 MLPs 64x64, 256 rows
    python benchmarks/update_step.py --rows 12800 --obs 18 --state 72 --actions 9 --agents 4
                                                   # a VMAS navigation minibatch (MAPPO)
    python benchmarks/update_step.py --compile     # the same step through algo.compile

Builds the learner's own network and Batch and runs ``ppo_update`` (one epoch of
``--minibatches`` steps) several times; prints milliseconds per minibatch step, the FLOPs of
the two networks' forward and backward passes, and the rate that makes. Beside it, the
compute limit of the same FLOPs: the step's matrix products alone (for each layer the
forward product, the weight gradient's and, past the first layer, the input gradient's, of
the same shapes, into preallocated outputs), the hidden layers' tanh alone (forward), and a
large square matmul's rate as the thread's peak.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import gymnasium as gym
import torch

from ppo_cli.config import AlgoConfig, ModelConfig
from ppo_cli.networks import ActorCritic
from ppo_cli.update import Batch, ppo_update


def mlp_macs(sizes: list[int]) -> int:
    return sum(a * b for a, b in zip(sizes[:-1], sizes[1:], strict=True))


def per_call_ms(fn: Callable[[], object], repeats: int) -> float:
    fn()  # warm-up
    t0 = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - t0) / repeats * 1e3


def matmuls_of(rows: int, sizes: list[int]) -> list[tuple[torch.Tensor, torch.Tensor,
                                                          torch.Tensor]]:
    """``(a, b, out)`` of every matrix product that one minibatch step of an MLP of ``sizes``
    makes on ``rows`` rows: forward ``[rows, i] @ [i, o]``, the weight gradient ``[o, rows] @
    [rows, i]``, and the input gradient ``[rows, o] @ [o, i]`` past the first layer (the
    observations need none)."""
    out = []
    for layer, (i, o) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        shapes = [(rows, i, o), (o, rows, i)] + ([(rows, o, i)] if layer else [])
        out += [(torch.randn(m, k), torch.randn(k, n), torch.empty(m, n)) for m, k, n in shapes]
    return out


def compute_limit(rows: int, actor: list[int], critic: list[int], critic_rows: int,
                  repeats: int) -> tuple[float, float, float]:
    """Milliseconds of the step's matrix products alone, of the hidden layers' tanh alone,
    and the GFLOP/s of a 512 x 512 x 512 matmul."""
    products = matmuls_of(rows, actor) + matmuls_of(critic_rows, critic)

    def mm() -> None:
        for a, b, c in products:
            torch.mm(a, b, out=c)

    hidden = ([torch.randn(rows, h) for h in actor[1:-1]]
              + [torch.randn(critic_rows, h) for h in critic[1:-1]])

    def tanh() -> None:
        for h in hidden:
            torch.tanh(h)

    big = torch.randn(512, 512)
    peak_ms = per_call_ms(lambda: torch.mm(big, big), 20)
    return (per_call_ms(mm, repeats * 4), per_call_ms(tanh, repeats * 4),
            2 * 512**3 / peak_ms / 1e6)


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
    p.add_argument("--compile", action="store_true",
                   help="the step's forward and loss through torch.compile (algo.compile)")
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
    try:  # the learner's Adam (torch's, without the torch._dynamo import)
        from ppo_cli.optim import Adam
    except ImportError:  # an older ppo_cli: torch's own
        Adam = torch.optim.Adam  # type: ignore[misc,assignment]
    optimizer = Adam(agent.parameters(), lr=2.5e-4, eps=1e-5, fused=True)
    n = args.rows * args.minibatches
    obs = torch.randn(n, args.obs)
    critic_in = torch.randn(n // shared, args.state) if args.state else obs
    batch = Batch(actor_in=obs, critic_in=critic_in, actions=torch.randint(args.actions, (n,)),
                  logprobs=torch.full((n,), -0.7), advantages=torch.randn(n),
                  returns=torch.randn(n), values=torch.randn(n), mask=torch.ones(n),
                  **({"critic_shared": shared} if shared > 1 else {}))
    g = torch.Generator().manual_seed(0)
    extra = {}
    if args.compile:
        from ppo_cli.update import compiled_loss

        extra["loss_fn"] = compiled_loss(torch.device("cpu"))
    t0 = time.perf_counter()
    ppo_update(agent, optimizer, batch, algo, 0.2, g, **extra)  # warm-up (and compile)
    if args.compile:
        print(f"compiled in {time.perf_counter() - t0:.1f} s")
    t0 = time.perf_counter()
    for _ in range(args.repeats):
        ppo_update(agent, optimizer, batch, algo, 0.2, g, **extra)
    ms = (time.perf_counter() - t0) / (args.repeats * args.minibatches) * 1e3
    actor_sizes = [args.obs, *model.actor_hidden, args.actions]
    critic_sizes = [args.state or args.obs, *model.critic_hidden, 1]
    actor, critic = mlp_macs(actor_sizes), mlp_macs(critic_sizes)
    flops = 6 * args.rows * (actor + critic / shared)  # forward 2, backward 4 per MAC
    print(f"{args.rows} rows: {ms:.3f} ms per minibatch step; {flops / 1e6:.1f} MFLOP "
          f"(forward + backward), {flops / ms / 1e6:.1f} GFLOP/s")
    mm_ms, tanh_ms, peak = compute_limit(args.rows, actor_sizes, critic_sizes,
                                         args.rows // shared, args.repeats)
    print(f"compute limit: the same matrix products alone {mm_ms:.3f} ms ({ms / mm_ms:.1f}x "
          f"under the step); the hidden layers' tanh alone {tanh_ms:.3f} ms "
          f"({100 * tanh_ms / ms:.0f}% of the step); a 512^3 matmul {peak:.1f} GFLOP/s")


if __name__ == "__main__":
    main()
