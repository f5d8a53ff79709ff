"""VMAS benchmarks: throughput, BenchMARL side by side, and a task solved.

    python benchmarks/vmas_bench.py throughput             # raw VMAS vs MAPPO training, env steps/s
    python benchmarks/vmas_bench.py compare --frames 300000 --seeds 0 1
                                                     # BenchMARL's MAPPO vs ours, same task,
                                                     # frames and seeds (needs the benchmarl
                                                     # extra)
    python benchmarks/vmas_bench.py compare --frames 96000 --repeats 3 --variant "" \
        --variant "env.num_envs=480 algo.num_steps=25"   # two of ours beside each BenchMARL run
    python benchmarks/vmas_bench.py solve --seeds 0 1 2    # navigation: wall time to 90% success

Install: ``pip install torch==2.13.0 -e '.[vmas]'`` (``.[benchmarl]`` for compare). Every
figure is from one process on this machine's CPU; env steps count one step of all copies'
agents once per copy (VMAS frames, as BenchMARL counts them).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from mpe import config  # noqa: E402  (the benchmarks' own helper: compose a TrainConfig)

from ppo_cli.runs import read_scalar_events  # noqa: E402
from ppo_cli.train import train  # noqa: E402

SCENARIOS = ("simple_spread", "navigation", "balance")


def raw_vmas_sps(scenario: str, num_envs: int = 512, steps: int = 200, threads: int = 1
                 ) -> float:
    """VMAS alone: random discrete actions, ``num_envs`` copies, one torch thread."""
    import vmas

    torch.set_num_threads(threads)
    env = vmas.make_env(scenario, num_envs=num_envs, continuous_actions=False, seed=0,
                        max_steps=100, terminated_truncated=True)
    env.reset()
    actions = [env.get_random_action(a) for a in env.agents]
    t0 = time.time()
    for t in range(steps):
        if t % 100 == 0:
            actions = [env.get_random_action(a) for a in env.agents]
        env.step(actions)
        if t % 100 == 99:
            env.reset()
    return num_envs * steps / (time.time() - t0)


def throughput(tmp: Path, iterations: int) -> None:
    print("| scenario | raw VMAS, 512 copies, random actions, 1 thread | MAPPO training "
          "(_vmas.yaml's values) | ratio |\n|---|---|---|---|")
    for sc in SCENARIOS:
        raw = raw_vmas_sps(sc)
        # _vmas.yaml's 512 copies and 4 epochs for every scenario (simple_spread's tuned file
        # trains on 64 copies with 10 epochs)
        s = train(config([f"env=vmas_{sc}", "algo=mappo", "env.num_envs=512",
                          "algo.update_epochs=4",
                          f"total_timesteps={iterations * 51200}", "eval.every=0",
                          "eval.final_episodes=10"]), tmp / f"tp_{sc}")
        print(f"| {sc} | {raw:.0f} | {s['sps']:.0f} | {s['sps'] / raw:.2f} |", flush=True)


# our side of the comparison: VMAS simple_spread with continuous actions, as BenchMARL's
# defaults play it (prefer_continuous_actions), and 120 copies (12,000 frames per update, so
# that the frames of both sides can be equal: BenchMARL collects 6,000 per batch), with the
# 4 epochs of _vmas.yaml that the comparison was measured with
OURS = ["algo=mappo", "env=vmas_simple_spread", "env.num_envs=120", "algo.update_epochs=4",
        "env.kwargs.continuous_actions=true", "eval.every=0"]


def compare(tmp: Path, frames: int, seeds: list[int], threads: int,
            variants: list[list[str]] | None = None, repeats: int = 1
            ) -> list[dict[str, Any]]:
    """BenchMARL's MAPPO (its defaults) and ours on VMAS simple_spread, the same frames and
    seeds, one after the other; ours once per variant (overrides added to ``OURS``), beside
    one BenchMARL run per seed. Returns per agent (VMAS gives each agent the shared reward),
    deterministic evaluation. Ours takes seconds where BenchMARL takes minutes, so one run
    of ours can fall into a slow minute of a machine whose speed drifts: with ``repeats``,
    ours is trained that many times (the same seed gives the same run) and its frames/s is
    the median."""
    from benchmarl_runner import run_benchmarl

    rows = []
    for seed in seeds:
        runs = []
        for k, extra in enumerate(variants or [[]]):
            t0 = time.time()
            fps = []
            for rep in range(repeats):
                s = train(config([*OURS, *extra, f"total_timesteps={frames}", f"seed={seed}",
                                  f"torch_threads={threads}"]), tmp / f"ours{seed}_{k}_{rep}")
                fps.append(s["sps"])
            runs.append({"variant": " ".join(extra) or "-", "frames": s["total_timesteps"],
                         "wall_s": (time.time() - t0) / repeats,
                         "fps": statistics.median(fps), "fps_runs": fps,
                         "final_eval_return": s["final_eval"]["episode_return_mean"]["mean"],
                         "final_sampled_return":
                             s["final_eval_sampled"]["episode_return_mean"]["mean"],
                         "random_return": s["random_policy"]["episode_return_mean"]["mean"],
                         "eval_episodes": s["final_eval"]["episodes"]})
        bm = run_benchmarl("simple_spread", frames, seed, tmp / f"bm{seed}", threads=threads)
        for ours in runs:
            row = {"seed": seed, "ours": ours, "benchmarl": {k: bm[k] for k in (
                "frames", "wall_s", "fps", "final_eval_return", "final_train_return",
                "n_evaluations", "error")}}
            rows.append(row)
            print(json.dumps(row), flush=True)
    print("\n| seed | ours: extra overrides | frames (ours / BenchMARL) | frames/s ours "
          "| frames/s BenchMARL | speed-up | final return ours, deterministic (sampled) "
          "| BenchMARL: last evaluation, deterministic (last training batch) | random |"
          "\n|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        o, b = r["ours"], r["benchmarl"]
        bm_eval = "-" if b["final_eval_return"] is None else f"{b['final_eval_return']:.1f}"
        bm_train = "-" if b["final_train_return"] is None else f"{b['final_train_return']:.1f}"
        note = f" [{b['error']}]" if b["error"] else ""
        print(f"| {r['seed']} | {o['variant']} | {o['frames']} / {b['frames']} | "
              f"{o['fps']:.0f} | {b['fps']:.0f} | {o['fps'] / b['fps']:.1f}x | "
              f"{o['final_eval_return']:.1f} ({o['final_sampled_return']:.1f}) | "
              f"{bm_eval} ({bm_train}){note} | {o['random_return']:.1f} |")
    return rows


def solve(tmp: Path, seeds: list[int], steps: int, threshold: float) -> None:
    """MAPPO's navigation preset until a greedy evaluation over 100 episodes has every agent
    on its goal (the scenario's done) in ``threshold`` of them; the env steps and the wall
    time (from the start of train(), evaluations included) when that first happened."""
    print(f"navigation, 4 agents: first periodic evaluation (100 episodes, greedy) with "
          f">= {threshold:.0%} of episodes done before the 100-step horizon\n")
    print("| seed | env steps | wall time | success then | final success | final return |"
          "\n|---|---|---|---|---|---|")
    for seed in seeds:
        t0 = time.time()
        run_dir = tmp / f"nav{seed}"
        s = train(config(["algo=mappo", "env=vmas_navigation", f"seed={seed}",
                          f"total_timesteps={steps}", "eval.every=1"]), run_dir)
        events = read_scalar_events(run_dir).get("eval/terminated_rate", [])
        hit = next(((step, wall, v) for step, wall, v in events if v >= threshold), None)
        final = s["final_eval"]
        when = (f"{hit[0]} | {hit[1] - t0:.0f} s | {hit[2]:.0%}" if hit
                else "not reached | - | -")
        print(f"| {seed} | {when} | {final['terminated_rate']:.0%} | "
              f"{final['return_mean']:.2f} |", flush=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("what", choices=["throughput", "compare", "solve"])
    p.add_argument("--iterations", type=int, default=4, help="throughput: updates per scenario")
    p.add_argument("--frames", type=int, default=300_000, help="compare: frames per run")
    p.add_argument("--steps", type=int, default=1_536_000, help="solve: env steps")
    p.add_argument("--threshold", type=float, default=0.9, help="solve: success share")
    p.add_argument("--threads", type=int, default=2, help="compare: torch threads, both")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    p.add_argument("--repeats", type=int, default=1,
                   help="compare: runs of ours per seed and variant (median frames/s)")
    p.add_argument("--variant", action="append", default=None,
                   help="compare: overrides added to ours, space-separated (repeat the flag "
                        "for several variants beside the same BenchMARL runs)")
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        if args.what == "throughput":
            throughput(tmp, args.iterations)
        elif args.what == "compare":
            variants = [v.split() for v in args.variant] if args.variant else None
            rows = compare(tmp, args.frames, args.seeds, args.threads, variants, args.repeats)
            for v in sorted({r["ours"]["variant"] for r in rows}):
                speedups = [r["ours"]["fps"] / r["benchmarl"]["fps"] for r in rows
                            if r["ours"]["variant"] == v]
                print(f"speed-up ({v}): mean {statistics.mean(speedups):.1f}x")
        else:
            solve(tmp, args.seeds, args.steps, args.threshold)


if __name__ == "__main__":
    main()
