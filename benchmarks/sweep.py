"""The same 8-job CartPole sweep with Hydra's basic launcher and with joblib over both cores.

    pip install -c constraints.txt torch==2.13.0 -e '.[sweep]' && python benchmarks/sweep.py

Each job is the default preset (PPO, CartPole-v1, 99,328 env steps) with its own seed; the
wall time of each sweep is measured around the whole ``ppo-train -m`` command.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def sweep(out: Path, launcher: list[str], seeds: str) -> tuple[float, list[float]]:
    start = time.time()
    subprocess.run([str(Path(sys.executable).parent / "ppo-train"), "-m", f"seed={seeds}",
                    "progress=false", *launcher, f"hydra.sweep.dir={out}"], check=True,
                   stdout=subprocess.DEVNULL)
    wall = time.time() - start
    finals = [json.loads(p.read_text())["final_eval"]["return_mean"]
              for p in sorted(out.glob("*/summary.json"))]
    return wall, finals


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--jobs", type=int, default=8)
    p.add_argument("--n-jobs", type=int, default=2, help="joblib workers")
    args = p.parse_args()
    seeds = ",".join(str(s) for s in range(1, args.jobs + 1))
    with tempfile.TemporaryDirectory() as tmp:
        rows = {}
        parallel = ["hydra/launcher=parallel", f"hydra.launcher.n_jobs={args.n_jobs}"]
        for name, launcher in (("basic", []), (f"joblib (n_jobs={args.n_jobs})", parallel)):
            wall, finals = sweep(Path(tmp) / name.split()[0], launcher, seeds)
            rows[name] = wall
            print(f"{name}: {args.jobs} jobs in {wall:.0f} s; final evaluations "
                  f"{statistics.mean(finals):.1f} mean ({len(finals)} jobs)", flush=True)
        basic = rows["basic"]
        for name, wall in rows.items():
            print(f"| {name} | {wall:.0f} s | {basic / wall:.2f}x |")


if __name__ == "__main__":
    main()
