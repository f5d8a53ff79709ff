"""Run BenchMARL's MAPPO on a VMAS task with BenchMARL's own default configs.

    python benchmarks/benchmarl_runner.py simple_spread --frames 6000 --seed 0 --out /tmp/bm

The configs are BenchMARL's yaml defaults (``benchmarl/conf/experiment/base_experiment.yaml``,
``algorithm/mappo.yaml``, ``task/vmas/<task>.yaml``, ``model/layers/mlp.yaml`` for the actor
and the critic). Only what is needed to run here and to measure is changed: ``max_n_frames``,
the devices (cpu), the loggers (csv only, under ``out_dir``), no checkpoints, no marl-eval json,
no rendering, and ``evaluation_interval`` when the default would not evaluate at the end.

BenchMARL 1.5.2 defaults (installed package), as used here:
    on_policy_collected_frames_per_batch 6000, on_policy_n_envs_per_worker 10 (600 steps each),
    on_policy_minibatch_size 400, on_policy_n_minibatch_iters 45 (45 x 15 = 675 Adam steps
    per batch), lr 5e-5, adam_eps 1e-6, clip_grad_norm 5, gamma 0.99, MAPPO lmbda 0.9,
    clip_epsilon 0.2, entropy_coef 0.0, critic_coef 1.0, l2 critic loss, share_param_critic
    True, share_policy_params True, prefer_continuous_actions True (tanh-normal policy,
    biased_softplus_1.0 scale), minibatch_advantage False; MLP [256, 256] with Tanh for the
    actor and the critic; evaluation every 120_000 frames over 10 episodes with deterministic
    actions; VMAS max_steps 100 (simple_spread, navigation, balance).

BenchMARL's fine-tuned VMAS config is not shipped in the installed package; it lives in the
repository at ``fine_tuned/vmas/conf/config.yaml`` (facebookresearch/BenchMARL, commit 89c30bf).
It keeps the defaults above except:
    gamma 0.9 (default 0.99), max_n_frames 10_000_000 (default 3_000_000),
    on_policy_collected_frames_per_batch 60_000 (6000), on_policy_n_envs_per_worker 600 (10),
    on_policy_minibatch_size 4096 (400), off_policy_n_envs_per_worker 60 (10),
    evaluation_episodes 200 (10), exploration_anneal_frames 1_000_000 (null), devices cuda,
    loggers [wandb];
    unchanged: lr 5e-5, on_policy_n_minibatch_iters 45, clip_grad_val 5, evaluation_interval
    120_000, share_policy_params True, prefer_continuous_actions True, algorithm, task and
    model configs (MLP [256, 256] Tanh) at their defaults.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import pathlib
import time
from typing import Any

import torch
from benchmarl.algorithms import MappoConfig
from benchmarl.environments import VmasTask
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.models.mlp import MlpConfig

EVAL_KEY = "eval_reward_episode_reward_mean"
TRAIN_KEY = "collection_reward_episode_reward_mean"

RETURN_NOTE = (
    "final_eval_return is BenchMARL's eval/reward/episode_reward_mean (csv "
    "eval_reward_episode_reward_mean) at the last evaluation: for each of the "
    "{episodes} evaluation episodes (one vectorised VMAS env each, deterministic actions, cut "
    "at the first done, at most max_steps={max_steps} steps), every agent's undiscounted reward "
    "is summed over time, then averaged over the agents of the group, then over groups; the "
    "number is the mean of that over the {episodes} episodes. So it is a per-agent (agent-mean) "
    "return, not summed over agents; where VMAS gives every agent the same shared reward (e.g. "
    "simple_spread, balance) it equals the team's episode return. final_train_return is the "
    "same agent-mean return (collection/reward/episode_reward_mean) over the training episodes "
    "that ended in the last collected batch (stochastic actions)."
)


def _name(obj: Any) -> str:
    return getattr(obj, "__name__", str(obj))


def _last_value(scalars_dir: pathlib.Path, key: str) -> float | None:
    path = scalars_dir / f"{key}.csv"
    if not path.is_file():
        return None
    with path.open(newline="") as f:
        rows = [row for row in csv.reader(f) if row]
    return float(rows[-1][1]) if rows else None


def _n_rows(scalars_dir: pathlib.Path, key: str) -> int:
    path = scalars_dir / f"{key}.csv"
    if not path.is_file():
        return 0
    with path.open(newline="") as f:
        return sum(1 for row in csv.reader(f) if row)


def run_benchmarl(
    task: str, frames: int, seed: int, out_dir: pathlib.Path, threads: int = 1
) -> dict[str, Any]:
    """Train BenchMARL's MAPPO (default configs) on VMAS ``task`` for ``frames`` frames."""
    torch.set_num_threads(threads)
    out_dir = pathlib.Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)

    task_config = getattr(VmasTask, task.upper()).get_from_yaml()
    algorithm_config = MappoConfig.get_from_yaml()
    model_config = MlpConfig.get_from_yaml()
    critic_model_config = MlpConfig.get_from_yaml()
    config = ExperimentConfig.get_from_yaml()

    config.max_n_frames = frames
    config.sampling_device = "cpu"
    config.train_device = "cpu"
    config.buffer_device = "cpu"
    config.loggers = ["csv"]
    config.save_folder = str(out_dir)
    config.checkpoint_interval = 0
    config.checkpoint_at_end = False
    config.create_json = False
    config.render = False
    config.evaluation = True
    # BenchMARL runs ceil(max_n_frames / batch) iterations and evaluates after the first one and
    # whenever total_frames % evaluation_interval == 0 (validate() requires evaluation_interval
    # to be a multiple of the batch). Keep the default interval when it divides the frames
    # collected, otherwise evaluate only after the first and the last batch.
    batch = config.on_policy_collected_frames_per_batch
    collected = math.ceil(frames / batch) * batch
    if collected % config.evaluation_interval != 0:
        # half-way and at the end where the batches allow, else at the end only
        half = collected // 2
        config.evaluation_interval = half if half % batch == 0 else collected

    experiment = Experiment(
        task=task_config,
        algorithm_config=algorithm_config,
        model_config=model_config,
        critic_model_config=critic_model_config,
        seed=seed,
        config=config,
    )
    start = time.time()
    error = None
    try:
        experiment.run()
    except Exception as e:  # e.g. NaN actions from a diverged policy: reported, not raised
        error = f"{type(e).__name__}: {e}".strip().splitlines()[0]
        for line in reversed(__import__("traceback").format_exc().splitlines()):
            if line.strip().startswith("File "):
                error += f" (at {line.strip()})"
                break
    wall_s = time.time() - start

    scalars_dir = experiment.folder_name / experiment.name / "scalars"
    max_steps = task_config.config["max_steps"]
    settings: dict[str, Any] = {
        "on_policy_collected_frames_per_batch": batch,
        "on_policy_n_envs_per_worker": config.on_policy_n_envs_per_worker,
        "on_policy_minibatch_size": config.on_policy_minibatch_size,
        "on_policy_n_minibatch_iters": config.on_policy_n_minibatch_iters,
        "optimizer_steps_per_batch": config.on_policy_n_minibatch_iters
        * math.ceil(batch / config.on_policy_minibatch_size),
        "lr": config.lr,
        "adam_eps": config.adam_eps,
        "clip_grad_norm": config.clip_grad_norm,
        "clip_grad_val": config.clip_grad_val,
        "gamma": config.gamma,
        "lmbda": algorithm_config.lmbda,
        "clip_epsilon": algorithm_config.clip_epsilon,
        "entropy_coef": algorithm_config.entropy_coef,
        "critic_coef": algorithm_config.critic_coef,
        "loss_critic_type": algorithm_config.loss_critic_type,
        "minibatch_advantage": algorithm_config.minibatch_advantage,
        "use_tanh_normal": algorithm_config.use_tanh_normal,
        "scale_mapping": algorithm_config.scale_mapping,
        "share_param_critic": algorithm_config.share_param_critic,
        "share_policy_params": config.share_policy_params,
        "prefer_continuous_actions": config.prefer_continuous_actions,
        "continuous_actions": experiment.continuous_actions,
        "task_config": dict(task_config.config),
        "max_steps": max_steps,
        "actor_mlp": {
            "num_cells": list(model_config.num_cells),
            "activation": _name(model_config.activation_class),
        },
        "critic_mlp": {
            "num_cells": list(critic_model_config.num_cells),
            "activation": _name(critic_model_config.activation_class),
        },
        "evaluation_interval": config.evaluation_interval,
        "evaluation_episodes": config.evaluation_episodes,
        "evaluation_deterministic_actions": config.evaluation_deterministic_actions,
        "torch_threads": threads,
    }
    return {
        "task": task,
        "seed": seed,
        "frames": experiment.total_frames,
        "wall_s": wall_s,
        "fps": experiment.total_frames / wall_s,
        "final_eval_return": _last_value(scalars_dir, EVAL_KEY),
        "n_evaluations": _n_rows(scalars_dir, EVAL_KEY),
        "final_train_return": _last_value(scalars_dir, TRAIN_KEY),
        "n_train_rows": _n_rows(scalars_dir, TRAIN_KEY),
        "error": error,
        "return_note": RETURN_NOTE.format(episodes=config.evaluation_episodes, max_steps=max_steps),
        "settings": settings,
        "csv_dir": str(scalars_dir),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("task", help="VMAS task, e.g. simple_spread, navigation, balance")
    parser.add_argument("--frames", type=int, default=6000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("benchmarl_runs"))
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    result = run_benchmarl(args.task, args.frames, args.seed, args.out, threads=args.threads)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
