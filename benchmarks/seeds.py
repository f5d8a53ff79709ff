"""Seed tables: N seeds of one preset, one line per seed and the spread over seeds, as Markdown.

    python benchmarks/seeds.py NAME [--seeds 0-9] [--out outputs/seeds] [--docs docs/seeds]
                               [--target 475] [--reuse] [--ranks 2] -- OVERRIDE...

Runs ``ppo-train seed=S OVERRIDE...`` for each seed, one after another (a run uses both cores'
worth of this machine's time; two at once would distort the wall times), in
``<out>/<NAME>/s<S>``, and writes ``<docs>/<NAME>.md``: per seed the last policy's final
evaluation (headline, greedy and sampled), the best policy's (best.pt re-evaluated over the
same episodes), the random policy's, the env step of best.pt, the run's wall time and its
training env steps per second (summary.json's sps); then the mean, std, min and max over
seeds of each column, on how many seeds the last policy scored above the random one, and,
with ``--target``, how many seeds reached it. ``--reuse`` keeps runs that already finished
(their summary.json) and runs only the missing seeds, so a table can be rebuilt or extended.
``--ranks N`` runs each seed as a data-parallel run on N torchrun ranks
(:mod:`ppo_cli.distributed`).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any


def parse_seeds(text: str) -> list[int]:
    """``0-9`` or ``0,2,5`` (or a mix: ``0-3,7``)."""
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi) + 1)) if hi else [int(lo)]
    return out


def ppo_train(ranks: int = 1) -> list[str]:
    """The command that starts ``ppo-train`` (beside this interpreter), on ``ranks`` torchrun
    ranks where more than one."""
    bin_dir = Path(sys.executable).parent
    launcher = ([] if ranks == 1 else [str(bin_dir / "torchrun"), "--standalone",
                                       f"--nproc-per-node={ranks}", "--no-python"])
    return [*launcher, str(bin_dir / "ppo-train")]


def run_seed(run_dir: Path, seed: int, overrides: list[str], reuse: bool, ranks: int = 1
             ) -> dict[str, Any]:
    summary = run_dir / "summary.json"
    if reuse and summary.is_file():
        return dict(json.loads(summary.read_text()))
    if run_dir.exists():
        sys.exit(f"{run_dir}: exists; remove it or pass --reuse")
    start = time.time()
    subprocess.run([*ppo_train(ranks), f"seed={seed}", "progress=false", *overrides,
                    f"hydra.run.dir={run_dir}"], check=True)
    print(f"seed {seed}: {time.time() - start:.0f} s", flush=True)
    return dict(json.loads(summary.read_text()))


COLUMNS = ("last", "last greedy", "last sampled", "best", "random")


def row_of(s: dict[str, Any]) -> dict[str, float | None]:
    best = s.get("best_final_eval")
    return {"last": s["final_eval"]["return_mean"],
            "last greedy": s["final_eval_greedy"]["return_mean"],
            "last sampled": s["final_eval_sampled"]["return_mean"],
            "best": best["return_mean"] if best else None,
            "random": s["random_policy"]["return_mean"]}


def table(name: str, overrides: list[str], summaries: list[dict[str, Any]],
          target: float | None, command: str = "ppo-train") -> str:
    s0 = summaries[0]
    mode = s0["final_eval"]["mode"]
    lines = [f"## {name}", "",
             f"`{command} {' '.join(overrides)}` (env {s0['env']}, algo {s0['algo']}), "
             f"{s0['total_timesteps']} env steps per run, {len(summaries)} seeds. Returns are "
             f"summed over agents, each the mean over the final evaluation's "
             f"{s0['final_eval']['episodes']} episodes; *last* is the last policy "
             f"({mode}, the headline), *best* best.pt's policy ({mode}) on the same episodes.",
             "", "| seed | last | last greedy | last sampled | best | random | best.pt step | "
                 "wall time (s) | env steps/s |", "|---|---|---|---|---|---|---|---|---|"]
    rows = [row_of(s) for s in summaries]

    def fmt(x: float | None) -> str:
        return "-" if x is None else f"{x:.2f}"

    for s, r in zip(summaries, rows, strict=True):
        step = (s.get("best_final_eval") or {}).get("step", "-")
        lines.append(f"| {s['seed']} | " + " | ".join(fmt(r[c]) for c in COLUMNS)
                     + f" | {step} | {s['wall_time_s']:.0f} | {s['sps']:,.0f} |")
    for label, fn in (("mean", statistics.mean), ("std", statistics.pstdev), ("min", min),
                      ("max", max)):
        cells = []
        for c in COLUMNS:
            xs = [r[c] for r in rows if r[c] is not None]
            cells.append(fmt(fn(xs)) if xs else "-")
        wall = fn([s["wall_time_s"] for s in summaries])
        sps = fn([s["sps"] for s in summaries])
        lines.append(f"| **{label}** | " + " | ".join(cells) + f" | | {wall:.0f} | {sps:,.0f} |")
    above = sum(r["last"] is not None and r["last"] > r["random"] for r in rows)
    lines += ["", f"- last above the random policy: {above} of {len(rows)} seeds"]
    if target is not None:
        for c in ("last", "best"):
            xs = [r[c] for r in rows]
            hit = sum(x is not None and x >= target for x in xs)
            lines.append(f"- {c}: {hit} of {len(xs)} seeds reach {target:g}")
    return "\n".join(lines) + "\n"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("name")
    p.add_argument("--seeds", default="0-9")
    p.add_argument("--out", type=Path, default=Path("outputs/seeds"))
    p.add_argument("--docs", type=Path, default=Path("docs/seeds"))
    p.add_argument("--target", type=float, default=None)
    p.add_argument("--reuse", action="store_true")
    p.add_argument("--ranks", type=int, default=1,
                   help="run each seed on this many torchrun ranks (data-parallel)")
    argv = sys.argv[1:]
    cut = argv.index("--") if "--" in argv else len(argv)
    args = p.parse_args(argv[:cut])
    args.overrides = argv[cut + 1:]
    summaries = [run_seed(args.out / args.name / f"s{seed}", seed, args.overrides, args.reuse,
                          args.ranks) for seed in parse_seeds(args.seeds)]
    command = ("ppo-train" if args.ranks == 1 else
               f"torchrun --standalone --nproc-per-node={args.ranks} --no-python ppo-train")
    text = table(args.name, args.overrides, summaries, args.target, command)
    args.docs.mkdir(parents=True, exist_ok=True)
    (args.docs / f"{args.name}.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
