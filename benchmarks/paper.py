"""The seed paper's experiments, end to end, as a user runs them (docs/results.md).

    python benchmarks/paper.py [--out outputs/paper] [--seeds 0,1,2,3,4] [--figures docs/figures]

Runs ``ppo-train -m experiment=<name> seed=<seeds>`` for each experiment of
``configs/experiment/`` (Simple before the transfer that starts from it), times each sweep,
then ``ppo-plot`` for each experiment, for PPO against A2C on CartPole, and for MAPPO from
scratch against MAPPO from Simple's weights on Simple Spread. Prints, per experiment, each
seed's final 100-episode evaluation beside the random policy's, and the wall time.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

EXPERIMENTS = ("paper_cartpole_ppo", "paper_cartpole_a2c", "paper_simple_ppo",
               "paper_spread_mappo", "paper_spread_transfer")


def tool(name: str) -> str:
    return str(Path(sys.executable).parent / name)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--out", type=Path, default=Path("outputs/paper"))
    p.add_argument("--seeds", default="0,1,2,3,4")
    p.add_argument("--figures", type=Path, default=Path("docs/figures"))
    p.add_argument("--only", nargs="*", default=list(EXPERIMENTS))
    args = p.parse_args()
    args.figures.mkdir(parents=True, exist_ok=True)
    for name in args.only:
        sweep = args.out / name.removeprefix("paper_")
        start = time.time()
        subprocess.run([tool("ppo-train"), "-m", f"experiment={name}", f"seed={args.seeds}",
                        "progress=false", f"hydra.sweep.dir={sweep}"], check=True,
                       stdout=subprocess.DEVNULL)
        wall = time.time() - start
        rows = []
        for summary in sorted(sweep.glob("s*/summary.json")):
            s = json.loads(summary.read_text())
            rows.append((s["seed"], s["final_eval"]["return_mean"],
                         s["random_policy"]["return_mean"], s["wall_time_s"],
                         s["total_timesteps"]))
        finals = [r[1] for r in rows]
        print(f"\n## {name}: {len(rows)} seeds, {rows[0][4]} env steps each, sweep wall time "
              f"{wall:.0f} s")
        print("| seed | final (100 episodes) | random | run wall time (s) |\n|---|---|---|---|")
        for seed, final, rand, run_wall, _ in rows:
            print(f"| {seed} | {final:.2f} | {rand:.2f} | {run_wall:.0f} |")
        print(f"| mean ± std | {statistics.mean(finals):.2f} ± {statistics.pstdev(finals):.2f}"
              f" | {statistics.mean(r[2] for r in rows):.2f} | |", flush=True)
        subprocess.run([tool("ppo-plot"), str(sweep), "--out",
                        str(args.figures / name.removeprefix("paper_")),
                        "--title", name], check=True, stdout=subprocess.DEVNULL)
    pairs = {"cartpole_ppo_vs_a2c": ("cartpole_ppo", "cartpole_a2c"),
             "spread_scratch_vs_transfer": ("spread_mappo", "spread_transfer")}
    for fig, (a, b) in pairs.items():
        if (args.out / a).is_dir() and (args.out / b).is_dir():
            out = subprocess.run([tool("ppo-plot"), str(args.out / a), str(args.out / b),
                                  "--by", "experiment", "--out", str(args.figures / fig),
                                  "--title", fig.replace("_", " ")],
                                 check=True, capture_output=True, text=True).stdout
            print(f"\n## {fig}\n{out}")


if __name__ == "__main__":
    main()
