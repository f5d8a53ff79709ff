"""Data-parallel throughput: the same run on one process and on N torchrun ranks, back to back.

    python benchmarks/distributed.py [--ranks 2] [--steps 40000] [--envs 8,16]
                                     [--rounds 1] [--gloo] [--out outputs/bench_distributed]
                                     -- OVERRIDE...

For each ``env.num_envs`` E of ``--envs``, runs ``ppo-train OVERRIDE... env.num_envs=E`` as
one process, then under ``torchrun --nproc-per-node=N`` with the same E copies split among the
ranks (E/N each: the same batch per update), then with E copies on each rank (N x E in all:
each rank does the one process's work, and the update's batch is N times larger), periodic
evaluation off. ``--gloo`` adds the last case with every sum through torch.distributed's gloo
(``PPO_CLI_SHARED_MEMORY=0``) in place of the ranks' shared memory. Prints a Markdown table of
the training env steps per second of each (summary.json's ``sps``: evaluations excluded) and
their ratios to the one process; ``--rounds`` repeats the table's runs, taking turns, and
gives each ratio's median and range. Runs one after another: two at once would share the
cores they are measured on.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from seeds import ppo_train  # noqa: E402


def run(out: Path, ranks: int, overrides: list[str], gloo: bool = False) -> float:
    if out.exists():
        shutil.rmtree(out)
    env = {**os.environ, "PPO_CLI_SHARED_MEMORY": "0"} if gloo else None
    subprocess.run([*ppo_train(ranks), "progress=false", "eval.every=0", *overrides,
                    f"hydra.run.dir={out}"], check=True, capture_output=True, env=env)
    return float(json.loads((out / "summary.json").read_text())["sps"])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ranks", type=int, default=2)
    p.add_argument("--steps", type=int, default=40000)
    p.add_argument("--envs", default="8,16")
    p.add_argument("--rounds", type=int, default=1)
    p.add_argument("--gloo", action="store_true",
                   help="also the E-per-rank case with every sum through gloo")
    p.add_argument("--out", type=Path, default=Path("outputs/bench_distributed"))
    argv = sys.argv[1:]
    cut = argv.index("--") if "--" in argv else len(argv)
    args = p.parse_args(argv[:cut])
    overrides = argv[cut + 1:] or ["algo=mappo", "env=simple_spread"]
    n = args.ranks
    cases = {"1 process": (1, 1, False), f"{n} ranks, E/{n} each": (n, 1, False),
             f"{n} ranks, E each": (n, n, False)}
    if args.gloo:
        cases[f"{n} ranks, E each, gloo"] = (n, n, True)
    header = " | ".join(cases)
    lines = [f"`{' '.join(overrides)}`, {args.steps} env steps per run; training env steps/s "
             f"(median of {args.rounds}); in brackets, the ratio to the one process "
             "(median, range)", "", f"| E | {header} |", "|---" * (len(cases) + 1) + "|"]
    for envs in [int(e) for e in args.envs.split(",")]:
        sps: dict[str, list[float]] = {name: [] for name in cases}
        for r in range(args.rounds):
            for name, (ranks, per, gloo) in cases.items():
                cfg = [*overrides, f"env.num_envs={envs * per}", f"total_timesteps={args.steps}"]
                tag = f"e{envs}_r{ranks}x{per}{'_gloo' if gloo else ''}_{r}"
                sps[name].append(run(args.out / tag, ranks, cfg, gloo))
            print(f"E={envs} round {r + 1}: " + ", ".join(f"{k} {v[-1]:.0f}"
                                                            for k, v in sps.items()), flush=True)
        one = sps["1 process"]
        cells = []
        for name, values in sps.items():
            ratios = [v / o for v, o in zip(values, one, strict=True)]
            cell = f"{statistics.median(values):.0f}"
            if name != "1 process":
                cell += (f" ({statistics.median(ratios):.2f}x" +
                         (f", {min(ratios):.2f}-{max(ratios):.2f}" if args.rounds > 1 else "")
                         + ")")
            cells.append(cell)
        lines.append(f"| {envs} | " + " | ".join(cells) + " |")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
