"""Turn-based games: seeds of a game preset against the random legal policy, as a Markdown table.

    python benchmarks/games.py PRESET [--seeds 0-2] [--games 1000] [--out outputs/games]
                               [--docs docs/seeds] [--reuse] -- OVERRIDE...

Runs ``ppo-train env=PRESET seed=S eval.final_episodes=GAMES OVERRIDE...`` for each seed, one
after another, in ``<out>/<PRESET>/s<S>``; the final evaluation plays GAMES games at each
seat, greedy, against the random legal policy and against the run's reference snapshot
(summary.json's ``games``). Then it measures the raw env's env steps/s with random legal
moves (one copy, PettingZoo's own loop) and writes ``<docs>/<PRESET>.md``: per seed the win,
draw and loss rates and the mean return at each seat (as first and as second player where
the order is fixed), the training env
steps/s and wall time,
and the ratio of training to raw env steps/s.
"""

from __future__ import annotations

import argparse
import importlib
import json
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from seeds import parse_seeds, run_seed  # noqa: E402


def raw_env_sps(env_id: str, steps: int = 20_000, seed: int = 0, repeats: int = 3) -> float:
    """Moves per second of the raw AEC env (its own agent_iter loop) with uniformly random
    legal moves: the best of ``repeats`` timings."""
    return max(_raw_env_sps(env_id, steps, seed + k) for k in range(repeats))


def _raw_env_sps(env_id: str, steps: int, seed: int) -> float:
    env = importlib.import_module(env_id).env()
    rng = np.random.default_rng(seed)
    done, episode, start = 0, 0, time.perf_counter()
    while done < steps:
        env.reset(seed=episode)
        episode += 1
        for _agent in env.agent_iter():
            obs, _, term, trunc, _ = env.last()
            if term or trunc:
                env.step(None)
                continue
            env.step(int(rng.choice(np.flatnonzero(obs["action_mask"]))))
            done += 1
    return done / (time.perf_counter() - start)


def pct(x: float) -> str:
    return f"{100 * x:.1f}%"


def table(preset: str, runs: dict[int, dict[str, Any]], raw: float, games: int,
          overrides: list[str]) -> str:
    import torch

    first = next(iter(runs.values()))
    seats = list(first["games"]["vs_random"])
    lines = [f"# {preset}: PPO self-play against the random legal policy", "",
             "`" + " ".join(["ppo-train", f"env={preset}", *overrides]) + "`", "",
             f"{first['total_timesteps']:,} env steps (moves) per seed; {games:,} games at each "
             "seat per seed, greedy, against the uniformly random legal policy "
             "(`benchmarks/games.py`). Machine: "
             f"{platform.machine()}, {platform.python_version()}, torch {torch.__version__}, "
             "1 torch thread.", ""]
    head = ["seed"]
    for s in seats:
        order = first["games"]["vs_random"][s]["as"]
        head += [f"as {order}: won", "drawn", "lost", "mean return"]
    orders = [first["games"]["vs_random"][s]["as"] for s in seats[:2]]
    head += [f"vs snapshot as {orders[0]}: won / lost", f"as {orders[1]}: won / lost",
             "env steps/s", "wall (s)"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for seed, s in runs.items():
        row = [str(seed)]
        for seat in seats:
            r = s["games"]["vs_random"][seat]
            row += [pct(r["won"]), pct(r["drawn"]), pct(r["lost"]), f"{r['return_mean']:.3f}"]
        snap = s["games"].get("vs_snapshot") or {}
        for seat in seats[:2]:
            r = snap.get(seat)
            row.append(f"{pct(r['won'])} / {pct(r['lost'])}" if r else "-")
        row += [f"{s['sps']:.0f}", f"{s['wall_time_s']:.0f}"]
        lines.append("| " + " | ".join(row) + " |")
    sps = float(np.mean([s["sps"] for s in runs.values()]))
    lines += ["", "The raw env with random legal moves (PettingZoo's agent_iter loop, one copy, "
              f"the best of 3 timings): "
              f"{raw:,.0f} moves/s; training: {sps:,.0f} env steps/s, {sps / raw:.2f} of it.",
              *([] if orders == ["first", "second"] else [
                  "RLCard draws the first mover of each hand at random, so the seats are named "
                  "by agent, not\nby order (each moved first in about half of its hands)."]),
              "The snapshot is the run's reference (the policy at half of training, its moves "
              "sampled)."]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("preset")
    parser.add_argument("--seeds", default="0-2")
    parser.add_argument("--games", type=int, default=1000)
    parser.add_argument("--out", default="outputs/games")
    parser.add_argument("--docs", default="docs/seeds")
    parser.add_argument("--reuse", action="store_true")
    args, rest = parser.parse_known_args()
    overrides = [o for o in rest if o != "--"]
    runs = {}
    for seed in parse_seeds(args.seeds):
        run_dir = Path(args.out) / args.preset / f"s{seed}"
        runs[seed] = run_seed(run_dir, seed, [f"env={args.preset}",
                                              f"eval.final_episodes={args.games}", *overrides],
                              args.reuse)
    env_id = runs[next(iter(runs))]["env"]
    raw = raw_env_sps(env_id)
    text = table(args.preset, runs, raw, args.games, overrides)
    out = Path(args.docs) / f"{args.preset}.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(text)
    print(json.dumps({"raw_sps": raw}))


if __name__ == "__main__":
    main()
