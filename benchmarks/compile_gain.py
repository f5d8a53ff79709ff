"""What ``algo.compile`` buys a whole run: each preset trained with and without it, back to back.

    python benchmarks/compile_gain.py                       # the default list below
    python benchmarks/compile_gain.py --runs "env=cartpole" "env=lunarlander total_timesteps=200000"

Each run is ``ppo-train seed=0 progress=false RUN``, once as it is and once with
``algo.compile=true``, one after the other (the machine's drift then slows both alike), in
``--out``. Prints per run the training env steps/s (summary.json's ``sps``: the compile is
inside it, at the first update), the wall time, and their ratios, as a Markdown table. The
inductor cache (``TORCHINDUCTOR_CACHE_DIR``) is pointed at an empty folder per compiled run,
so each pays the compile as a first run on a machine would.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

DEFAULT_RUNS = [
    "env=cartpole",
    "env=lunarlander total_timesteps=200000",
    "env=bipedalwalker total_timesteps=262144 eval.every=0",
    "algo=mappo env=simple_spread",
]


def train(run_dir: Path, args: list[str], compiled: bool) -> dict[str, Any]:
    exe = Path(sys.executable).parent / "ppo-train"
    env = dict(os.environ)
    with tempfile.TemporaryDirectory() as cache:
        if compiled:
            env["TORCHINDUCTOR_CACHE_DIR"] = cache
        subprocess.run([str(exe), "seed=0", "progress=false", *args,
                        *(["algo.compile=true"] if compiled else []),
                        f"hydra.run.dir={run_dir}"], check=True, env=env,
                       stdout=subprocess.DEVNULL)
    return dict(json.loads((run_dir / "summary.json").read_text()))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", nargs="+", default=DEFAULT_RUNS,
                   help="each a string of ppo-train overrides")
    p.add_argument("--out", type=Path, default=Path("outputs/compile_gain"))
    args = p.parse_args()
    print("| run | env steps/s, eager / compiled | ratio | wall s, eager / compiled | ratio | "
          "final return, eager / compiled |")
    print("|---|---|---|---|---|---|")
    for i, run in enumerate(args.runs):
        overrides = run.split()
        out = {}
        for compiled in (False, True):
            run_dir = args.out / f"{i}_{'compiled' if compiled else 'eager'}"
            if run_dir.exists():
                sys.exit(f"{run_dir}: exists; remove it")
            out[compiled] = train(run_dir, overrides, compiled)
        e, c = out[False], out[True]
        print(f"| `{run}` | {e['sps']:,.0f} / {c['sps']:,.0f} | {c['sps'] / e['sps']:.2f}x | "
              f"{e['wall_time_s']:.0f} / {c['wall_time_s']:.0f} | "
              f"{c['wall_time_s'] / e['wall_time_s']:.2f} | "
              f"{e['final_eval']['return_mean']:.2f} / {c['final_eval']['return_mean']:.2f} |",
              flush=True)


if __name__ == "__main__":
    main()
