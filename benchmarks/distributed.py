"""Data-parallel throughput: the same run on one process and on N torchrun ranks, back to back.

    python benchmarks/distributed.py [--ranks 2] [--steps 40000] [--envs 8,16,32]
                                     [--out outputs/bench_distributed] -- OVERRIDE...

For each ``env.num_envs`` of ``--envs``, runs ``ppo-train OVERRIDE... env.num_envs=E`` once as
one process and once under ``torchrun --nproc-per-node=N`` (periodic evaluation off), and
prints a Markdown table of the training env steps per second of each (summary.json's
``sps``: evaluations excluded) and their ratio. Runs one after another: two at once would
share the cores they are measured on.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from seeds import ppo_train  # noqa: E402


def run(out: Path, ranks: int, overrides: list[str]) -> float:
    if out.exists():
        shutil.rmtree(out)
    subprocess.run([*ppo_train(ranks), "progress=false", "eval.every=0", *overrides,
                    f"hydra.run.dir={out}"], check=True, capture_output=True)
    return float(json.loads((out / "summary.json").read_text())["sps"])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ranks", type=int, default=2)
    p.add_argument("--steps", type=int, default=40000)
    p.add_argument("--envs", default="8,16,32")
    p.add_argument("--out", type=Path, default=Path("outputs/bench_distributed"))
    argv = sys.argv[1:]
    cut = argv.index("--") if "--" in argv else len(argv)
    args = p.parse_args(argv[:cut])
    overrides = argv[cut + 1:] or ["algo=mappo", "env=simple_spread"]
    lines = [f"`{' '.join(overrides)}`, {args.steps} env steps per run; training env steps/s",
             "", f"| env.num_envs | 1 process | {args.ranks} ranks | ratio |", "|---|---|---|---|"]
    for envs in [int(e) for e in args.envs.split(",")]:
        cfg = [*overrides, f"env.num_envs={envs}", f"total_timesteps={args.steps}"]
        one = run(args.out / f"e{envs}_r1", 1, cfg)
        many = run(args.out / f"e{envs}_r{args.ranks}", args.ranks, cfg)
        lines.append(f"| {envs} | {one:.0f} | {many:.0f} | {many / one:.2f} |")
        print(lines[-1], flush=True)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
