"""EPyMARL's benchmark tasks: MAPPO and IPPO over seeds on LBF and RWARE tasks, one table.

    python benchmarks/epymarl.py [--seeds 0-2] [--steps 200000] [--algos mappo ippo]
                                 [--tasks lbf8 lbf10 lbf15 rware_tiny rware_small]
                                 [--out outputs/epymarl] [--docs docs/seeds] [--reuse]

Each (task, algo, seed) is ``ppo-train env=<lbf|rware> env.id=<task> algo=<algo> seed=S
total_timesteps=STEPS`` with the presets' EPyMARL values (configs/tuned/_epymarl.yaml), run one
after another in ``<out>/<task>_<algo>/s<S>``. It writes ``<docs>/epymarl_tasks.md``: per task
and algo the last policy's final 100-episode evaluation per seed, sampled (EPyMARL's test
protocol: its soft_policies selector samples in test mode) and greedy, the random policy's
return, the mean wall time and env steps/s, and EPyMARL's published maximum return where
there is one (its paper's figures were reached after 20M env steps for on-policy algorithms,
40M on RWARE).
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from seeds import parse_seeds, run_seed  # noqa: E402

# label: (env preset, env.id, {algo: EPyMARL's maximum return (paper, Table 3; 5 seeds)})
TASKS: dict[str, tuple[str, str, dict[str, float]]] = {
    "lbf8": ("lbf", "lbforaging:Foraging-8x8-2p-2f-coop-v3", {"mappo": 1.00}),
    "lbf10": ("lbf", "lbforaging:Foraging-10x10-3p-3f-v3", {"mappo": 0.99}),
    "lbf15": ("lbf", "lbforaging:Foraging-15x15-4p-3f-v3", {"mappo": 0.96}),
    "rware_tiny": ("rware", "rware:rware-tiny-2ag-v2", {}),
    "rware_small": ("rware", "rware:rware-small-4ag-v2", {}),
}


def cells(summaries: list[dict[str, Any]], key: str) -> tuple[str, float]:
    xs = [s[key]["return_mean"] for s in summaries]
    return " / ".join(f"{x:.2f}" for x in xs), statistics.mean(xs)


def table(runs: dict[tuple[str, str], list[dict[str, Any]]], steps: int) -> str:
    seeds = sorted({s["seed"] for ss in runs.values() for s in ss})
    lines = [
        "# EPyMARL's tasks: MAPPO and IPPO on LBF and RWARE", "",
        f"`python benchmarks/epymarl.py --seeds {seeds[0]}-{seeds[-1]} --steps {steps}`: "
        f"{steps:,} env steps per run (EPyMARL's paper: 20M for on-policy algorithms, 40M on "
        "RWARE), the presets' EPyMARL values (`configs/tuned/_epymarl.yaml`). Returns are "
        "summed over agents (LBF: 1 = all the food collected; RWARE: shelves delivered in "
        "500 steps), each the mean of the last policy's final 100-episode evaluation; "
        "*sampled* is EPyMARL's test protocol, *greedy* the presets' headline. Machine: "
        f"{platform.machine()}, {platform.python_version()}.", "",
        "| task | algo | sampled, per seed | sampled mean | greedy, per seed | greedy mean "
        "| random | EPyMARL (max return) | wall time (s) | env steps/s |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    notes = [
        "", "- EPyMARL's column: MAPPO's maximum return in its paper's Table 3 (Papoudakis et al., "
        "NeurIPS 2021 Datasets and Benchmarks; 5 seeds, the evaluation with the highest mean "
        "over seeds, after 20M env steps), as a third-party README quotes it "
        "(1461192/MARL-Experiments, `lbf_bench/README.md`); IPPO's and the RWARE figures "
        "were not read.",
        "- lbforaging 2.0 draws a food's level from 1..S where 1.x drew it from 1..S-1 on the "
        "tasks without `-coop` (here 10x10-3p-3f and 15x15-4p-3f): their food can need more "
        "agents than in the paper, so their figures do not compare one to one. The `-coop` "
        "task (8x8-2p-2f-coop) is not affected: its food needs every agent.",
        "- RWARE: a robot gets 1 for each requested shelf it delivers; 500-step episodes.",
    ]
    for (task, algo), ss in runs.items():
        sampled, s_mean = cells(ss, "final_eval_sampled")
        greedy, g_mean = cells(ss, "final_eval_greedy")
        rnd = statistics.mean(s["random_policy"]["return_mean"] for s in ss)
        paper = TASKS[task][2].get(algo)
        wall = statistics.mean(s["wall_time_s"] for s in ss)
        sps = statistics.mean(s["sps"] for s in ss)
        lines.append(f"| {TASKS[task][1].split(':')[1]} | {algo} | {sampled} | {s_mean:.2f} | "
                     f"{greedy} | {g_mean:.2f} | {rnd:.2f} | "
                     f"{'-' if paper is None else f'{paper:.2f}'} | {wall:.0f} | {sps:,.0f} |")
    return "\n".join(lines + notes) + "\n"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="0-2")
    p.add_argument("--steps", type=int, default=200_000)
    p.add_argument("--algos", nargs="+", default=["mappo", "ippo"])
    p.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(TASKS))
    p.add_argument("--out", type=Path, default=Path("outputs/epymarl"))
    p.add_argument("--docs", type=Path, default=Path("docs/seeds"))
    p.add_argument("--reuse", action="store_true")
    args = p.parse_args()
    runs: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for task in args.tasks:
        preset, env_id, _ = TASKS[task]
        for algo in args.algos:
            overrides = [f"env={preset}", f"env.id={env_id}", f"algo={algo}",
                         f"total_timesteps={args.steps}"]
            runs[task, algo] = [run_seed(args.out / f"{task}_{algo}" / f"s{seed}", seed,
                                         overrides, args.reuse)
                                for seed in parse_seeds(args.seeds)]
            text = table(runs, args.steps)  # rewritten as runs finish: a partial table survives
            args.docs.mkdir(parents=True, exist_ok=True)
            (args.docs / "epymarl_tasks.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
