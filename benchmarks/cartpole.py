"""CartPole-v1: ppo_cli (its default preset) against Stable-Baselines3 PPO with
rl-baselines3-zoo's tuned hyperparameters, on the same machine, in one run.

For each seed and each library it prints training throughput (env steps per second, periodic
evaluation excluded), the wall time and the env steps until a 20-episode deterministic
evaluation first reaches 475 (evaluation time included in that wall time, for both), then
medians and the ratios. Both evaluate every ``--eval-every`` env steps on separate env copies.

    pip install -c constraints.txt torch==2.13.0 -e '.[bench]'
    python benchmarks/cartpole.py --seeds 1 2 3 4 5

The README's figures were measured in an environment installed with ``-c constraints.txt``
(the exact package versions, listed in that file).

Also runs the paper's CartPole-v0 check (final 100-episode evaluation, target 195) unless
``--skip-v0``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra

from ppo_cli.cli import config_dir, register_schema
from ppo_cli.config import TrainConfig, from_omegaconf
from ppo_cli.train import train

TARGET = 475.0
EVAL_EPISODES = 20


def ppo_cli_config(overrides: list[str]) -> TrainConfig:
    GlobalHydra.instance().clear()
    register_schema()
    with initialize_config_dir(str(config_dir()), version_base=None):
        return from_omegaconf(compose("config", overrides=overrides))


def run_ppo_cli(seed: int, eval_every_steps: int, out: Path) -> dict[str, Any]:
    cfg = ppo_cli_config([f"seed={seed}", "progress=false"])
    every = max(1, eval_every_steps // cfg.batch_size)
    cfg.eval.every, cfg.eval.episodes, cfg.eval.target_return = every, EVAL_EPISODES, TARGET
    cfg.eval.final_episodes = 100
    s = train(cfg, out / f"ppo_cli_{seed}")
    return {"sps": s["sps"], "steps_to_target": s["reached"], "time_to_target": s["reached_time_s"],
            "final": s["final_eval"]["return_mean"], "total": s["total_timesteps"],
            "eval_every": every * cfg.batch_size}


def run_sb3(seed: int, eval_every_steps: int, total: int) -> dict[str, Any]:
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.logger import Logger

    def linear(start: float):
        return lambda progress_remaining: progress_remaining * start

    class Eval(BaseCallback):
        """20 deterministic episodes every eval_every_steps env steps; records the first hit."""

        def __init__(self) -> None:
            super().__init__()
            self.envs = [gym.make("CartPole-v1") for _ in range(EVAL_EPISODES)]
            self.next_eval = eval_every_steps
            self.eval_time = 0.0
            self.hit: tuple[int, float] | None = None
            self.start = time.time()

        def _on_step(self) -> bool:
            if self.num_timesteps < self.next_eval:
                return True
            self.next_eval += eval_every_steps
            t0 = time.time()
            obs = np.stack([e.reset(seed=j)[0] for j, e in enumerate(self.envs)])
            active = np.ones(len(self.envs), dtype=bool)
            returns = np.zeros(len(self.envs))
            while active.any():
                actions, _ = self.model.predict(obs, deterministic=True)
                for j in np.flatnonzero(active):
                    o, r, term, trunc, _ = self.envs[j].step(int(actions[j]))
                    returns[j] += r
                    obs[j] = o
                    if term or trunc:
                        active[j] = False
            self.eval_time += time.time() - t0
            if self.hit is None and returns.mean() >= TARGET:
                self.hit = (self.num_timesteps, time.time() - self.start)
            return True

    torch.set_num_threads(1)
    env = make_vec_env("CartPole-v1", n_envs=8, seed=seed)
    model = PPO("MlpPolicy", env, n_steps=32, batch_size=256, gamma=0.98, gae_lambda=0.8,
                n_epochs=20, ent_coef=0.0, learning_rate=linear(1e-3), clip_range=linear(0.2),
                seed=seed, device="cpu", verbose=0)
    model.set_logger(Logger(folder=None, output_formats=[]))  # no SB3-<date> dir in /tmp
    cb = Eval()
    t0 = time.time()
    model.learn(total, callback=cb)
    wall = time.time() - t0
    return {"sps": model.num_timesteps / (wall - cb.eval_time),
            "steps_to_target": cb.hit[0] if cb.hit else None,
            "time_to_target": cb.hit[1] if cb.hit else None, "final": float("nan"),
            "total": model.num_timesteps, "eval_every": eval_every_steps}


def median(values: list[float | None]) -> float | None:
    """Median over seeds; a seed that never reached the target counts as infinitely slow."""
    xs = [float("inf") if v is None else v for v in values]
    m = statistics.median(xs)
    return None if m == float("inf") else m


def fmt(v: float | None, spec: str = ".1f") -> str:
    return "never" if v is None else format(v, spec)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    p.add_argument("--eval-every", type=int, default=2048, help="env steps between evaluations")
    p.add_argument("--sb3-steps", type=int, default=100_000, help="SB3 budget (zoo: 1e5)")
    p.add_argument("--skip-sb3", action="store_true")
    p.add_argument("--skip-v0", action="store_true")
    args = p.parse_args()

    rows: dict[str, list[dict[str, Any]]] = {"ppo_cli": [], "sb3": []}
    with tempfile.TemporaryDirectory() as tmp:
        for seed in args.seeds:
            r = run_ppo_cli(seed, args.eval_every, Path(tmp))
            rows["ppo_cli"].append(r)
            print(f"ppo_cli seed {seed}: {r['sps']:.0f} steps/s, 475 at "
                  f"{fmt(r['steps_to_target'], 'd')} steps / {fmt(r['time_to_target'])} s, "
                  f"final 100-episode eval {r['final']:.1f}", flush=True)
            if not args.skip_sb3:
                r = run_sb3(seed, args.eval_every, args.sb3_steps)
                rows["sb3"].append(r)
                print(f"sb3     seed {seed}: {r['sps']:.0f} steps/s, 475 at "
                      f"{fmt(r['steps_to_target'], 'd')} steps / {fmt(r['time_to_target'])} s",
                      flush=True)

        print("\n| library | seeds reaching 475 | median steps/s | median steps to 475 | "
              "median wall s to 475 |")
        print("|---|---|---|---|---|")
        med: dict[str, dict[str, float | None]] = {}
        for lib, rs in rows.items():
            if not rs:
                continue
            med[lib] = {
                "sps": statistics.median(r["sps"] for r in rs),
                "steps": median([r["steps_to_target"] for r in rs]),
                "time": median([r["time_to_target"] for r in rs]),
            }
            hits = sum(r["steps_to_target"] is not None for r in rs)
            print(f"| {lib} | {hits}/{len(rs)} | {med[lib]['sps']:.0f} | "
                  f"{fmt(med[lib]['steps'], '.0f')} | {fmt(med[lib]['time'], '.2f')} |")
        if "sb3" in med:
            a, b = med["ppo_cli"], med["sb3"]
            print(f"\nthroughput ratio ppo_cli / sb3: {a['sps'] / b['sps']:.1f}x")  # type: ignore[operator]
            if a["time"] and b["time"]:
                print(f"wall time to 475, ppo_cli / sb3: {a['time'] / b['time']:.2f}")

        if not args.skip_v0:
            finals = []
            for seed in args.seeds:
                cfg = ppo_cli_config(["env=cartpole_v0", f"seed={seed}", "progress=false"])
                s = train(cfg, Path(tmp) / f"v0_{seed}")
                finals.append(s["final_eval"]["return_mean"])
                print(f"CartPole-v0 seed {seed}: final 100-episode evaluation "
                      f"{finals[-1]:.2f} ({s['total_timesteps']} steps, {s['wall_time_s']:.1f} s)",
                      flush=True)
            print(f"CartPole-v0 median final evaluation: {statistics.median(finals):.2f} "
                  "(target 195)")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
