"""The training loop: collect -> advantages -> update -> log -> evaluate -> checkpoint.

PPO, IPPO, MAPPO and A2C are all this loop; they differ in config values only (what the critic
reads, clipping, epochs). A single-agent env is the one-agent case.
"""

from __future__ import annotations

import json
import os
import random
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch.utils.tensorboard import SummaryWriter
from tqdm import tqdm

from ppo_cli import checkpoint
from ppo_cli.advantages import compute_gae
from ppo_cli.config import TrainConfig
from ppo_cli.envs import make_env, make_vector_env
from ppo_cli.envs.base import action_shape
from ppo_cli.errors import ConfigError
from ppo_cli.evaluate import EvalResult, agent_policy, evaluate, random_policy
from ppo_cli.networks import ActorCritic
from ppo_cli.normalization import ObsNormalizer, RewardScaler, RunningMeanStd
from ppo_cli.update import Batch, explained_variance, ppo_update


@dataclass
class Progress:
    """What a run has seen so far; saved in every checkpoint."""

    evals: list[dict[str, float]] = field(default_factory=list)  # {step, return_mean, ...}
    best: dict[str, float] | None = None
    reached: int | None = None
    reached_time_s: float | None = None
    random_policy: dict[str, Any] | None = None
    wall_time_s: float = 0.0
    eval_time_s: float = 0.0  # of wall_time_s, spent in periodic evaluations


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def write_json(path: Path, data: dict[str, Any]) -> None:
    """Atomic JSON write (temp file + rename)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(data, f, indent=2)
        f.write("\n")
    os.replace(tmp, path)


def hparams_markdown(cfg: TrainConfig) -> str:
    rows = ["|key|value|", "|-|-|"]

    def walk(prefix: str, value: Any) -> None:
        if isinstance(value, dict):
            for k, v in value.items():
                walk(f"{prefix}.{k}" if prefix else k, v)
        else:
            rows.append(f"|{prefix}|{value}|")

    walk("", cfg.to_dict())
    return "\n".join(rows)


def team_reward(reward: torch.Tensor, alive: torch.Tensor, mode: str) -> torch.Tensor:
    """Per-agent rewards ``[E, A]`` -> what each agent trains on (``individual|sum|mean``)."""
    if mode == "individual":
        return reward
    team = reward.sum(-1, keepdim=True)
    if mode == "mean":
        team = team / alive.sum(-1, keepdim=True).clamp(min=1)
    return team.expand_as(reward)


def _best_on_disk(path: Path, best: dict[str, float] | None) -> dict[str, float] | None:
    """The best record that ``best.pt`` holds, where it is better than ``best``: a killed run
    may have written a better best.pt after its last.pt."""
    if not path.is_file():
        return best
    try:
        on_disk = checkpoint.load(path)["progress"]["best"]
    except ConfigError:
        return best
    if on_disk is not None and (best is None or on_disk["return_mean"] > best["return_mean"]):
        return dict(on_disk)
    return best


def train(cfg: TrainConfig, run_dir: Path, resume_from: dict[str, Any] | None = None
          ) -> dict[str, Any]:
    """Train per ``cfg``, writing TensorBoard events, checkpoints and summary.json in ``run_dir``.

    ``resume_from`` is a loaded checkpoint of this run to continue from. Returns the summary.
    """
    run_dir.mkdir(parents=True, exist_ok=True)
    ckpt_dir = run_dir / "checkpoints"
    torch.set_num_threads(cfg.torch_threads)
    device = resolve_device(cfg.device)
    seed_everything(cfg.seed)
    a = cfg.algo
    T, E = a.num_steps, cfg.env.num_envs

    envs = make_vector_env(cfg.env)
    eval_envs = [make_env(cfg.env) for _ in range(
        min(cfg.eval.num_envs, max(cfg.eval.episodes, cfg.eval.final_episodes)))]
    A = envs.num_agents
    agent = ActorCritic(envs.obs_dim, envs.state_dim, A, envs.action_space, cfg.model,
                        critic=a.critic, agent_id=a.agent_id).to(device)
    # fused Adam: one kernel for all parameters (CPU and CUDA, torch >= 2.4)
    optimizer = torch.optim.Adam(agent.parameters(), lr=a.lr, eps=a.adam_eps, fused=True)
    value_norm = RunningMeanStd() if a.value_norm else None
    obs_norm = ObsNormalizer(envs.obs_dim, envs.state_dim, a.clip_obs) if a.norm_obs else None
    reward_scaler = RewardScaler((E, A), a.gamma, a.clip_reward) if a.norm_reward else None
    generator = torch.Generator().manual_seed(cfg.seed)
    progress = Progress()
    start_iteration, global_step = 0, 0

    if resume_from is not None:
        agent.load_state_dict(resume_from["model"])
        optimizer.load_state_dict(resume_from["optimizer"])
        for part, key in ((value_norm, "value_norm"), (obs_norm, "obs_norm"),
                          (reward_scaler, "reward_scaler")):
            if part is not None and resume_from.get(key) is not None:
                part.load_state_dict(resume_from[key])
        checkpoint.set_rng_state(resume_from["rng"])
        generator.set_state(resume_from["rng"]["generator"])
        progress = Progress(**resume_from["progress"])
        start_iteration, global_step = resume_from["iteration"], resume_from["global_step"]
        for stale in ckpt_dir.glob(".*.tmp"):  # a save the kill interrupted
            stale.unlink()
        progress.best = _best_on_disk(ckpt_dir / "best.pt", progress.best)

    def payload(iteration: int) -> dict[str, Any]:
        return {
            "config": cfg.to_dict(),
            "model": agent.state_dict(),
            "optimizer": optimizer.state_dict(),
            "value_norm": value_norm.state_dict() if value_norm is not None else None,
            "obs_norm": obs_norm.state_dict() if obs_norm is not None else None,
            "reward_scaler": reward_scaler.state_dict() if reward_scaler is not None else None,
            "iteration": iteration,
            "global_step": global_step,
            "rng": {**checkpoint.rng_state(), "generator": generator.get_state()},
            "progress": progress.__dict__.copy(),
            "agents": list(envs.agents),
        }

    def run_eval(episodes: int, policy: Any = None) -> EvalResult:
        agent.eval()
        pol = policy or agent_policy(agent, device, cfg.eval.deterministic,
                                     obs_norm.obs if obs_norm is not None else None)
        result = evaluate(pol, eval_envs, episodes, cfg.eval.seed)
        agent.train()
        return result

    if progress.random_policy is None:
        rand = random_policy(envs.action_space, A, cfg.seed)  # legal actions where masked
        progress.random_policy = run_eval(cfg.eval.final_episodes, rand).summary()

    writer = SummaryWriter(str(run_dir), purge_step=global_step + 1 if resume_from else None)
    if resume_from is None:
        writer.add_text("hyperparameters", hparams_markdown(cfg))

    # rollout storage [T, E, A, ...]: model inputs and outputs as tensors, env outputs in numpy
    obs_buf = torch.zeros((T, E, A, envs.obs_dim), device=device)
    state_buf = torch.zeros((T, E, envs.state_dim), device=device)
    alive_buf = torch.zeros((T, E, A), device=device)
    act_shape = action_shape(envs.action_space)
    continuous = isinstance(envs.action_space, gym.spaces.Box)
    actions_buf = torch.zeros((T, E, A, *act_shape), device=device,
                              dtype=torch.float32 if continuous else torch.long)
    logprobs_buf = torch.zeros((T, E, A), device=device)
    values_buf = torch.zeros((T, E, A), device=device)  # in return units (denormalized)
    raw_values_buf = torch.zeros((T, E, A), device=device)  # the critic's own outputs
    final_values_buf = torch.zeros((T, E, A), device=device)
    n_actions = int(getattr(envs.action_space, "n", 1))
    masks_buf = (torch.ones((T, E, A, n_actions), dtype=torch.bool, device=device)
                 if envs.has_action_mask else None)
    rewards_np = np.zeros((T, E, A), dtype=np.float32)
    term_np = np.zeros((T, E, A), dtype=bool)
    trunc_np = np.zeros((T, E, A), dtype=bool)
    done_np = np.zeros((T, E), dtype=bool)

    def values_of(obs: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(value in return units, the critic's raw output)."""
        v = agent.value(agent.critic_input(obs, state))
        return (value_norm.denormalize(v) if value_norm is not None else v), v

    def inputs(obs: np.ndarray, state: np.ndarray, alive: np.ndarray | None
               ) -> tuple[torch.Tensor, torch.Tensor]:
        """Env arrays as network inputs: normalized (statistics updated when ``alive`` is
        given: training data) where ``algo.norm_obs`` is on."""
        o = torch.as_tensor(obs, device=device)
        st = torch.as_tensor(state, device=device)
        if obs_norm is None:
            return o, st
        update = alive is not None
        mask = torch.as_tensor(alive, device=device) if update else None
        return obs_norm.obs(o, mask, update), obs_norm.state(st, update)

    reset_seeds = [cfg.seed + i + 7919 * start_iteration for i in range(E)]
    o, s, al = envs.reset(reset_seeds)
    next_obs, next_state = inputs(o, s, al)
    next_alive = torch.as_tensor(al, dtype=torch.float32, device=device)

    def current_mask() -> torch.Tensor | None:
        m = envs.action_mask
        return None if m is None else torch.as_tensor(m, device=device)

    next_mask = current_mask()

    num_iterations = cfg.num_iterations
    bar = tqdm(total=num_iterations * cfg.batch_size, initial=global_step, unit="step",
               disable=not cfg.progress, dynamic_ncols=True, desc=f"{cfg.env.name}/{a.name}")
    loop_start = time.time()
    wall_before = progress.wall_time_s
    eval_before = progress.eval_time_s
    steps_before = global_step
    for iteration in range(start_iteration + 1, num_iterations + 1):
        frac = 1.0 - (iteration - 1.0) / num_iterations
        lr_now = a.lr * frac if a.anneal_lr else a.lr
        for group in optimizer.param_groups:
            group["lr"] = lr_now
        clip_now = a.clip_coef * frac if (a.anneal_clip and a.clip_coef) else a.clip_coef

        episodes = []
        for t in range(T):
            obs_buf[t], state_buf[t], alive_buf[t] = next_obs, next_state, next_alive
            if masks_buf is not None and next_mask is not None:
                masks_buf[t] = next_mask
            with torch.no_grad():
                dist = agent.dist(agent.actor_input(next_obs), next_mask)
                action = dist.sample()
                logprobs_buf[t] = dist.log_prob(action)
                values_buf[t], raw_values_buf[t] = values_of(next_obs, next_state)
            actions_buf[t] = action
            step = envs.step(action.cpu().numpy())
            global_step += E
            rewards_np[t], term_np[t], trunc_np[t], done_np[t] = (
                step.reward, step.terminated, step.truncated, step.done)
            if reward_scaler is not None:
                ended = step.terminated | step.truncated | step.done[:, None]
                rewards_np[t] = reward_scaler(torch.as_tensor(step.reward), alive_buf[t],
                                              torch.as_tensor(ended)).numpy()
            if step.truncated.any():
                with torch.no_grad():
                    final_values_buf[t] = values_of(
                        *inputs(step.final_obs, step.final_state, None))[0]
            next_obs, next_state = inputs(step.obs, step.state, step.alive)
            next_alive = torch.as_tensor(step.alive, dtype=torch.float32, device=device)
            next_mask = current_mask()
            episodes += step.episodes

        with torch.no_grad():
            rewards = team_reward(torch.as_tensor(rewards_np, device=device), alive_buf, a.reward)
            terminated = torch.as_tensor(term_np, device=device)
            truncated = torch.as_tensor(trunc_np, device=device)
            done = torch.as_tensor(done_np, device=device)
            episode_end = terminated | truncated | done[..., None]
            last_values = values_of(next_obs, next_state)[0]
            next_values = torch.cat([values_buf[1:], last_values[None]])
            next_values = torch.where(truncated, final_values_buf, next_values)
            advantages, returns = compute_gae(rewards, values_buf, next_values, terminated,
                                              episode_end, a.gamma, a.gae_lambda)
            mask = alive_buf.reshape(-1)
            flat_returns = returns.reshape(-1)
            flat_values = values_buf.reshape(-1)
            ev = explained_variance(flat_values, flat_returns, mask)
            if value_norm is not None:
                # the critic learns normalized targets; value clipping is centred on its own
                # old outputs, as in the official MAPPO code
                value_norm.update(flat_returns[mask > 0])
                flat_returns = value_norm.normalize(flat_returns)
                flat_values = raw_values_buf.reshape(-1)
            batch = Batch(
                actor_in=agent.actor_input(obs_buf).reshape(T * E * A, -1),
                critic_in=agent.critic_input(obs_buf, state_buf).reshape(T * E * A, -1),
                actions=actions_buf.reshape(T * E * A, *act_shape),
                logprobs=logprobs_buf.reshape(-1),
                advantages=advantages.reshape(-1),
                returns=flat_returns,
                values=flat_values,
                mask=mask,
                action_mask=None if masks_buf is None else masks_buf.reshape(T * E * A, -1),
            )
        stats = ppo_update(agent, optimizer, batch, a, clip_now, generator)

        elapsed = time.time() - loop_start - (progress.eval_time_s - eval_before)
        sps = (global_step - steps_before) / max(elapsed, 1e-9)
        for k in ("policy_loss", "value_loss", "entropy", "approx_kl", "clipfrac"):
            writer.add_scalar(f"losses/{k}", stats[k], global_step)
        writer.add_scalar("losses/explained_variance", ev, global_step)
        writer.add_scalar("losses/update_epochs", stats["epochs"], global_step)
        writer.add_scalar("charts/learning_rate", lr_now, global_step)
        writer.add_scalar("perf/sps", sps, global_step)
        if episodes:
            writer.add_scalar("charts/episode_return_sum",
                              float(np.mean([e.return_sum for e in episodes])), global_step)
            writer.add_scalar("charts/episode_return_mean",
                              float(np.mean([e.return_mean for e in episodes])), global_step)
            writer.add_scalar("charts/episode_length",
                              float(np.mean([e.length for e in episodes])), global_step)

        if cfg.eval.every and iteration % cfg.eval.every == 0:
            eval_start = time.time()
            result = run_eval(cfg.eval.episodes)
            progress.eval_time_s += time.time() - eval_start
            record = {"step": global_step, "return_mean": result.mean,
                      "return_std": float(np.std(result.return_sum)),
                      "episode_return_mean": float(np.mean(result.return_mean))}
            progress.evals.append(record)
            writer.add_scalar("eval/episode_return_sum", result.mean, global_step)
            writer.add_scalar("eval/episode_return_mean", record["episode_return_mean"],
                              global_step)
            writer.add_scalar("eval/episode_length", float(np.mean(result.length)), global_step)
            target = cfg.eval.target_return
            if target is not None and progress.reached is None and result.mean >= target:
                progress.reached = global_step
                progress.reached_time_s = wall_before + time.time() - loop_start
            if progress.best is None or result.mean > progress.best["return_mean"]:
                progress.best = record
                progress.wall_time_s = wall_before + time.time() - loop_start
                checkpoint.save(ckpt_dir / "best.pt", payload(iteration))
            bar.set_postfix(sps=f"{sps:.0f}", eval=f"{result.mean:.1f}")
        else:
            bar.set_postfix(sps=f"{sps:.0f}", eval=(f"{progress.evals[-1]['return_mean']:.1f}"
                                                     if progress.evals else "-"))
        bar.update(global_step - bar.n)

        if cfg.checkpoint.every and iteration % cfg.checkpoint.every == 0:
            progress.wall_time_s = wall_before + time.time() - loop_start
            data = payload(iteration)
            checkpoint.save(ckpt_dir / f"iter_{iteration:06d}.pt", data)
            checkpoint.save(ckpt_dir / "last.pt", data)

    bar.close()
    train_time = time.time() - loop_start
    progress.wall_time_s = wall_before + train_time
    checkpoint.save(ckpt_dir / "last.pt", payload(num_iterations))

    final = run_eval(cfg.eval.final_episodes)
    writer.add_scalar("eval/final_episode_return_sum", final.mean, global_step)
    writer.close()
    envs.close()
    for env in eval_envs:
        env.close()
    wall = wall_before + time.time() - loop_start
    summary = {
        "env": cfg.env.id,
        "env_preset": cfg.env.name,
        "algo": a.name,
        "seed": cfg.seed,
        "agents": list(envs.agents),
        "total_timesteps": global_step,
        "num_iterations": num_iterations,
        "wall_time_s": wall,
        # training throughput: env steps per second of the loop, periodic evaluations excluded
        "sps": (global_step - steps_before)
        / max(train_time - (progress.eval_time_s - eval_before), 1e-9),
        "eval_time_s": progress.eval_time_s,
        "final_eval": final.summary(),
        "random_policy": progress.random_policy,
        "best_eval": progress.best,
        "target_return": cfg.eval.target_return,
        "reached": progress.reached,
        "reached_time_s": progress.reached_time_s,
        "evals": progress.evals,
        "checkpoints": {"last": "checkpoints/last.pt",
                        "best": "checkpoints/best.pt" if progress.best else None},
    }
    write_json(run_dir / "summary.json", summary)
    return summary
