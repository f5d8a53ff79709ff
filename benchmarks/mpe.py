"""MPE (mpe2) benchmarks for the multi-agent path.

    python benchmarks/mpe.py throughput        # env steps/s: raw env, MAPPO sync vs subprocess,
                                               # taking turns for --rounds rounds (3)
    python benchmarks/mpe.py paper             # the paper's budgets: simple 25k, spread 150k
    python benchmarks/mpe.py compare           # MAPPO vs IPPO on simple_spread, 3 seeds
    python benchmarks/mpe.py long --steps N    # MAPPO on simple_spread with a larger budget
    python benchmarks/mpe.py envs [--envs ...] # MAPPO on the heterogeneous / competitive /
                                               # continuous envs, per group, at their presets
    python benchmarks/mpe.py transfer --seeds 0 1 2 --agents 3 4 [--variants copy head_fresh]
                                     [--as-tuned]  # Simple -> simple_spread with N agents,
                                               # against the same run from scratch

The README's figures were measured in an environment installed with
``pip install -c constraints.txt torch==2.13.0 -e '.[test,bench]'`` (the exact package
versions, listed in that file: mpe2 1.2.0, PettingZoo 1.28.0, gymnasium 1.4.0, torch 2.13.0).

Returns are the final 100-episode evaluation, summed over agents and the 25 steps (the
paper's metric), beside the uniformly random policy over the same seeded episodes. The
reference points (random about -80 / -40, a hand-written controller about -28 / -7.5 on
simple_spread / simple) come from the project's reference script.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra

from ppo_cli.cli import config_dir, register_schema
from ppo_cli.config import TrainConfig, from_omegaconf
from ppo_cli.train import train


def config(overrides: list[str]) -> TrainConfig:
    GlobalHydra.instance().clear()
    register_schema()
    with initialize_config_dir(str(config_dir()), version_base=None):
        return from_omegaconf(compose("config", overrides=["progress=false", *overrides]))


def run(overrides: list[str], out: Path) -> dict[str, Any]:
    s = train(config(overrides), out)
    f, r = s["final_eval"], s["random_policy"]
    print(f"  {' '.join(overrides)}: final {f['return_mean']:.2f} ± {f['return_std']:.2f} "
          f"(per agent {f['episode_return_mean']['mean']:.2f}), random {r['return_mean']:.2f}, "
          f"{s['total_timesteps']} steps, {s['wall_time_s']:.0f} s, {s['sps']:.0f} steps/s",
          flush=True)
    return s


ENVS = ("simple_speaker_listener", "simple_adversary", "simple_tag", "simple_spread_continuous",
        "multiwalker")


def envs_table(tmp: Path, names: list[str], seeds: list[int], steps: int | None) -> None:
    """One Markdown row per env, seed and group: the group's return summed over its agents
    (final 100-episode evaluation) with every group trained, with only this group trained and
    the other agents random, and with all random; budget and wall time."""
    rows = []
    for name in names:
        for seed in seeds:
            extra = [f"total_timesteps={steps}"] if steps else []
            s = run([f"env={name}", "algo=mappo", f"seed={seed}", *extra], tmp / f"{name}{seed}")
            for group, g in s["groups"].items():
                vs = g.get("vs_random_return_sum")
                rows.append(f"| {name} | {seed} | {group} ({len(g['agents'])}) | "
                            f"{g['return_sum']:.2f} | {'-' if vs is None else f'{vs:.2f}'} | "
                            f"{g['random_return_sum']:.2f} | "
                            f"{s['total_timesteps'] // 1000}k | {s['wall_time_s']:.0f} s |")
    print("| env | seed | group (agents) | trained | trained, others random | random | "
          "env steps | wall time |")
    print("|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))


# the feature maps of docs/transfer.md (Simple's velocity and landmark into agent 0's
# velocity and first landmark), then what each variant changes
TRANSFER_MAPS = ["transfer.checkpoint=last", "transfer.obs_map.self_vel=self_vel",
                 "transfer.obs_map.nearest_landmark=landmark",
                 "transfer.state_map.agent_0_self_vel=self_vel",
                 "transfer.state_map.agent_0_nearest_landmark=landmark"]
# the MAPPO simple_spread values the transfer table of docs/transfer.md was measured with:
# the truncation bootstrapped and lambda 0.95 (the tuned file before its horizon fix), and no
# time column (the tuned file before env.time_feature)
TRANSFER_PINNED = ["algo.bootstrap_truncated=true", "algo.gae_lambda=0.95",
                   "env.time_feature=false"]
# simple_spread's observations in mpe2's world order (the preset sorts them nearest first)
WORLD_ORDER = ["env.kwargs.num_landmark_neighbors=null", "env.kwargs.num_agent_neighbors=null"]
VARIANTS = {"copy": [], "head_fresh": ["transfer.head=fresh"],
            "head_fresh_critic_fresh": ["transfer.head=fresh", "transfer.critic=fresh"],
            "first_layer": ["transfer.layers=first"],
            "first_layer_critic_fresh": ["transfer.layers=first", "transfer.critic=fresh"],
            # every layer copied, the head a quarter the source's (logits toward uniform)
            "head_quarter_critic_fresh": ["transfer.head_share=0.25", "transfer.critic=fresh"],
            "head_half_critic_fresh": ["transfer.head_share=0.5", "transfer.critic=fresh"],
            "head_tenth_critic_fresh": ["transfer.head_share=0.1", "transfer.critic=fresh"],
            # Simple's landmark columns on every landmark of the target, not the nearest alone:
            # the copied first layer then reads the landmarks' sum, singling none out
            "every_landmark_critic_fresh": ["transfer.layers=first", "transfer.critic=fresh"]}


def variant_overrides(variant: str, n: int) -> list[str]:
    """The overrides of ``variant`` for simple_spread with ``n`` agents (and landmarks)."""
    extra = []
    if variant.startswith("every_landmark"):
        for i in range(1, n):  # the i-th nearest landmark's slot (the preset names the first)
            extra.append(f'+env.obs_features.landmark_{i}="{4 + 2 * i}:{6 + 2 * i}"')
            extra.append(f"transfer.obs_map.landmark_{i}=landmark")
    return [*VARIANTS[variant], *extra]


def transfer_table(tmp: Path, seeds: list[int], agents: list[int], variants: list[str],
                   steps: int, as_tuned: bool = False, world_order: bool = False,
                   scratch: bool = True) -> None:
    """Per seed: PPO on Simple (its preset, 25k env steps), then MAPPO on simple_spread with N
    agents for ``steps`` env steps from scratch and from Simple's last weights (each variant);
    one Markdown row per N and seed, and the mean over seeds. The simple_spread runs pin
    TRANSFER_PINNED (the values the docs' first table was measured with), or with
    ``as_tuned`` take MAPPO's tuned file as it is (its time column included); ``world_order``
    lists simple_spread's landmarks and agents in mpe2's order, not nearest first; without
    ``scratch`` the runs from scratch are left out (a table that has them already)."""
    finals: dict[tuple[int, str], list[float]] = {}
    rows = []
    for seed in seeds:
        source = tmp / f"simple{seed}"
        run(["env=simple", "algo=ppo", f"seed={seed}"], source)
        for n in agents:
            base = ["env=simple_spread", "algo=mappo", f"env.kwargs.N={n}", f"seed={seed}",
                    f"total_timesteps={steps}", *([] if as_tuned else TRANSFER_PINNED),
                    *(WORLD_ORDER if world_order else [])]
            runs = {"scratch": run(base, tmp / f"scratch{n}_{seed}")} if scratch else {}
            for v in variants:
                runs[v] = run([*base, f"init_from={source}", *TRANSFER_MAPS,
                               *variant_overrides(v, n)], tmp / f"{v}{n}_{seed}")
            got = {k: r["final_eval"]["return_mean"] for k, r in runs.items()}
            for k, x in got.items():
                finals.setdefault((n, k), []).append(x)
            random = next(iter(runs.values()))["random_policy"]["return_mean"]  # same episodes
            rows.append(f"| {n} | {seed} | " + " | ".join(f"{got[k]:.2f}" for k in got)
                        + f" | {random:.2f} |")
    cols = ["scratch", *variants] if scratch else variants
    print(f"| N | seed | {' | '.join(cols)} | random |")
    print("|---|---" + "|---" * len(cols) + "|---|")
    print("\n".join(rows))
    for n in agents:
        print(f"| {n} | **mean** | " + " | ".join(
            f"{statistics.mean(finals[(n, k)]):.2f}" for k in cols) + " | |")


def raw_env_sps(steps: int = 20_000, fast: bool = False) -> float:
    """simple_spread alone, random actions: its ``parallel_env()``, or (``fast``) the raw env
    stepped for all agents at once, as the adapter runs it (ppo_cli.envs.mpe2_fast); with
    the preset's kwargs (its nearest-first observations)."""
    from mpe2 import simple_spread_v4

    kwargs = config(["env=simple_spread", "algo=mappo"]).env.kwargs
    if fast:
        from ppo_cli.envs.mpe2_fast import FastMpe2Env

        env: Any = FastMpe2Env(simple_spread_v4.raw_env(**kwargs))
    else:
        env = simple_spread_v4.parallel_env(**kwargs)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    t0 = time.time()
    for _ in range(steps):
        if not env.agents:
            env.reset()
        env.step({a: int(rng.integers(5)) for a in env.agents})
    return steps / (time.time() - t0)


def throughput(tmp: Path, steps: int, rounds: int,
               vectorizations: tuple[str, ...] = ("sync", "subprocess")) -> None:
    """The raw env and MAPPO training, taking turns for ``rounds`` rounds, so that a machine
    whose speed drifts (these vary by a fifth, on some machines by 2x, from one minute to
    the next) slows both alike: each training is divided by the mean of the raw env's
    figures just before and just after it, and the table gives the medians over rounds."""
    rows: dict[str, list[float]] = {"raw": [], "fast": [], **{v: [] for v in vectorizations}}
    per: dict[str, list[float]] = {"fast": [], **{v: [] for v in vectorizations}}
    for r in range(rounds):
        rows["fast"].append(raw_env_sps(fast=True))
        before = raw_env_sps()
        rows["raw"].append(before)
        per["fast"].append(rows["fast"][-1] / before)
        for vec in vectorizations:
            s = train(config(["env=simple_spread", "algo=mappo", f"env.vectorization={vec}",
                              f"total_timesteps={steps}", "eval.every=0",
                              "eval.final_episodes=10"]), tmp / f"{vec}{r}")
            after = raw_env_sps()
            rows[vec].append(s["sps"])
            per[vec].append(s["sps"] / ((before + after) / 2))
            before = after
        print(f"round {r + 1}: " + ", ".join(f"{k} {v[-1]:.0f}" for k, v in rows.items()),
              flush=True)

    def ratio(name: str) -> str:
        shares = per[name]
        return (f"{statistics.median(shares):.0%} (rounds: {min(shares):.0%}-"
                f"{max(shares):.0%})" if rounds > 1 else f"{shares[0]:.0%}")

    names = {
        "raw": "raw simple_spread parallel_env(), random actions, one process",
        "fast": "raw simple_spread, all agents stepped at once (the adapter's path)",
        "sync": "MAPPO training, env.vectorization=sync",
        "subprocess": "MAPPO training, env.vectorization=subprocess",
    }
    print(f"| what | env steps/s (median of {rounds}) | of the raw parallel_env, same round |")
    print("|---|---|---|")
    for k in rows:
        print(f"| {names[k]} | {statistics.median(rows[k]):.0f} | "
              f"{'100%' if k == 'raw' else ratio(k)} |")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("what", choices=["throughput", "paper", "compare", "long", "envs", "transfer"])
    p.add_argument("--agents", type=int, nargs="+", default=[3, 4],
                   help="simple_spread's N (transfer)")
    p.add_argument("--variants", nargs="+", default=["copy", "head_fresh"],
                   choices=list(VARIANTS), help="transfer options to run (transfer)")
    p.add_argument("--envs", nargs="+", default=list(ENVS), help="env presets (envs)")
    p.add_argument("--steps", type=int, default=None, help="env steps (throughput, long)")
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    p.add_argument("--rounds", type=int, default=3,
                   help="throughput: rounds of raw env and training, taking turns")
    p.add_argument("--vectorization", nargs="+", default=["sync", "subprocess"],
                   choices=["sync", "subprocess"], help="throughput: which trainings")
    p.add_argument("--as-tuned", action="store_true",
                   help="transfer: MAPPO's tuned values as they are, not TRANSFER_PINNED")
    p.add_argument("--world-order", action="store_true",
                   help="transfer: simple_spread's observations in mpe2's world order (the "
                        "preset's neighbour caps off), as docs/transfer.md's older tables")
    p.add_argument("--no-scratch", action="store_true",
                   help="transfer: leave out the runs from scratch (the same seed gives the "
                        "same run, so an earlier table's column stands)")
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        if args.what == "throughput":
            throughput(tmp, args.steps or 30_000, args.rounds, tuple(args.vectorization))
        elif args.what == "paper":
            print("PPO on simple, 25k env steps (100 iterations x 10 episodes):")
            simple = [run(["env=simple", "algo=ppo", f"seed={s}"], tmp / f"simple{s}")
                      for s in args.seeds]
            print("MAPPO on simple_spread, 150k env steps (150 iterations x 40 episodes):")
            spread = [run(["env=simple_spread", "algo=mappo", f"seed={s}"], tmp / f"spread{s}")
                      for s in args.seeds]
            for name, rs in (("simple", simple), ("simple_spread", spread)):
                finals = [r["final_eval"]["return_mean"] for r in rs]
                print(f"{name}: median final {statistics.median(finals):.2f} over "
                      f"{len(finals)} seeds: {', '.join(f'{x:.2f}' for x in finals)}")
        elif args.what == "compare":
            finals: dict[str, list[float]] = {"mappo": [], "ippo": []}
            for s in args.seeds:
                for algo in finals:
                    r = run(["env=simple_spread", f"algo={algo}", f"seed={s}"],
                            tmp / f"{algo}{s}")
                    finals[algo].append(r["final_eval"]["return_mean"])
            for algo, xs in finals.items():
                print(f"{algo}: mean {statistics.mean(xs):.2f}, seeds "
                      f"{', '.join(f'{x:.2f}' for x in xs)}")
        elif args.what == "envs":
            envs_table(tmp, args.envs, args.seeds, args.steps)
        elif args.what == "transfer":
            transfer_table(tmp, args.seeds, args.agents, args.variants, args.steps or 150_000,
                           args.as_tuned, args.world_order, not args.no_scratch)
        else:
            steps = args.steps or 1_000_000
            for s in args.seeds:
                run(["env=simple_spread", "algo=mappo", f"seed={s}",
                     f"total_timesteps={steps}"], tmp / f"long{s}")


if __name__ == "__main__":
    main()
