"""Stable-Baselines3 PPO with rl-baselines3-zoo's tuned values, seed by seed, scored as
``benchmarks/seeds.py`` scores ppo_cli: the last policy's greedy return over 100 episodes,
episode j reset with seed j (ppo_cli's ``eval.seed=0``), observations normalized with the
statistics the run ended with.

The zoo publishes one run per env; this puts a spread over seeds beside it, on the same seeds
and budget as the seeds pages, so that a preset that misses the zoo's figure can be compared
with what the zoo's own values give here.

    pip install -c constraints.txt torch==2.13.0 -e '.[bench]'
    python benchmarks/zoo_sb3.py mountaincar_continuous --seeds 0-4 [--steps 50000]
    python benchmarks/zoo_sb3.py mountaincar --seeds 0-4

The values are those of the zoo's ``hyperparams/ppo.yml`` (its ``normalize: true`` is
VecNormalize on observations and rewards, with the run's gamma, as the zoo builds it);
``--no-norm-reward`` normalizes observations alone.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from seeds import parse_seeds  # noqa: E402

# rl-baselines3-zoo hyperparams/ppo.yml; steps is the budget of the env's seeds page
# (docs/seeds/), which may exceed the zoo's n_timesteps
ZOO: dict[str, dict[str, Any]] = {
    "mountaincar_continuous": {
        "id": "MountainCarContinuous-v0", "n_envs": 1, "steps": 50_000,
        "ppo": dict(batch_size=256, n_steps=8, gamma=0.9999, learning_rate=7.77e-5,
                    ent_coef=0.00429, clip_range=0.1, n_epochs=10, gae_lambda=0.9,
                    max_grad_norm=5, vf_coef=0.19, use_sde=True,
                    policy_kwargs=dict(log_std_init=-3.29, ortho_init=False)),
    },
    "mountaincar": {
        "id": "MountainCar-v0", "n_envs": 16, "steps": 1_000_000,
        "ppo": dict(n_steps=16, gae_lambda=0.98, gamma=0.99, n_epochs=4, ent_coef=0.0),
    },
}


def evaluate(model: Any, venv: Any, env_id: str, episodes: int) -> float:
    """The mean greedy return over ``episodes``, episode j reset with seed j."""
    import gymnasium as gym

    env = gym.make(env_id)
    returns = []
    for j in range(episodes):
        obs, _ = env.reset(seed=j)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(venv.normalize_obs(obs[None]), deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action[0])
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    env.close()
    return statistics.mean(returns)


def run(name: str, seed: int, steps: int, norm_reward: bool, episodes: int) -> dict[str, float]:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(1)
    spec = ZOO[name]
    gamma = spec["ppo"].get("gamma", 0.99)
    venv = VecNormalize(make_vec_env(spec["id"], n_envs=spec["n_envs"], seed=seed),
                        norm_obs=True, norm_reward=norm_reward, gamma=gamma)
    model = PPO("MlpPolicy", venv, seed=seed, device="cpu", **spec["ppo"])
    model.set_logger(Logger(folder=None, output_formats=[]))  # no SB3-<date> dir in /tmp
    start = time.time()
    model.learn(total_timesteps=steps)
    wall = time.time() - start
    venv.training = False
    return {"last": evaluate(model, venv, spec["id"], episodes), "wall": wall,
            "sps": model.num_timesteps / wall}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("name", choices=list(ZOO))
    p.add_argument("--seeds", type=parse_seeds, default=parse_seeds("0-4"))
    p.add_argument("--steps", type=int, default=None,
                   help="env steps per run (default: the budget of the env's seeds page)")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--no-norm-reward", action="store_true")
    args = p.parse_args(argv)
    steps = args.steps or ZOO[args.name]["steps"]
    print(f"SB3 PPO, rl-baselines3-zoo's values for {ZOO[args.name]['id']}, {steps} env steps, "
          f"reward normalization {'off' if args.no_norm_reward else 'on'}\n")
    print("| seed | last greedy | wall time (s) | env steps/s |\n|---|---|---|---|")
    lasts = []
    for seed in args.seeds:
        r = run(args.name, seed, steps, not args.no_norm_reward, args.episodes)
        lasts.append(r["last"])
        print(f"| {seed} | {r['last']:.2f} | {r['wall']:.0f} | {r['sps']:,.0f} |", flush=True)
    if len(lasts) > 1:
        print(f"| **mean** | {statistics.mean(lasts):.2f} | | |\n"
              f"| **min** | {min(lasts):.2f} | | |")


if __name__ == "__main__":
    main()
