"""The training loop: collect -> advantages -> update -> log -> evaluate -> checkpoint.

PPO, IPPO, MAPPO and A2C are all this loop; they differ in config values only (what the critic
reads, clipping, epochs). A single-agent env is the one-agent case.
"""

from __future__ import annotations

import copy
import json
import random
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np
import torch
from torch.utils.tensorboard import SummaryWriter
from tqdm import tqdm

from ppo_cli import checkpoint
from ppo_cli.config import TrainConfig
from ppo_cli.envs import make_vector_env
from ppo_cli.errors import ConfigError, EnvError, RemoteError, RunError
from ppo_cli.evaluate import EvalResult, Evaluator, Policy, group_returns, random_policy
from ppo_cli.groups import Group, make_groups
from ppo_cli.learner import GroupLearner, as_tensor, joint_actions, learners_policy
from ppo_cli.normalization import RewardScaler


@dataclass
class Progress:
    """What a run has seen so far; saved in every checkpoint."""

    evals: list[dict[str, Any]] = field(default_factory=list)  # {step, return_mean, ...}
    best: dict[str, Any] | None = None
    reached: int | None = None
    reached_time_s: float | None = None
    random_policy: dict[str, Any] | None = None
    wall_time_s: float = 0.0
    eval_time_s: float = 0.0  # of wall_time_s, spent in periodic evaluations
    init_from: dict[str, Any] | None = None  # what a transfer copied (ppo_cli.transfer)


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def write_json(path: Path, data: dict[str, Any]) -> None:
    """Atomic JSON write (:func:`ppo_cli.checkpoint.atomic_write`)."""

    def dump(f: IO[Any]) -> None:
        json.dump(data, f, indent=2)
        f.write("\n")

    checkpoint.atomic_write(path, dump, binary=False)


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


def _best_on_disk(path: Path, best: dict[str, Any] | None) -> dict[str, Any] | None:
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


def eval_record(result: EvalResult, step: int, groups: Sequence[Group]) -> dict[str, Any]:
    """A periodic evaluation's (or the best policy's) entry in ``Progress``; per-group returns
    where there are several groups."""
    record: dict[str, Any] = {"step": step, "return_mean": result.mean,
                              "return_std": float(np.std(result.return_sum)),
                              "episode_return_mean": float(np.mean(result.return_mean)),
                              "episodes": len(result.return_sum)}
    # the share of episodes that ended in a terminal state rather than cut off (VMAS
    # navigation: every agent on its goal)
    record["terminated_rate"] = (float(np.mean(result.terminated)) if result.terminated
                                 else None)
    if len(groups) > 1:
        record["groups"] = {g.name: result.group_returns(g) for g in groups}
    return record


def train(cfg: TrainConfig, run_dir: Path, resume_from: dict[str, Any] | None = None,
          on_start: Callable[[], None] | None = None,
          init: Callable[[Sequence[GroupLearner]], dict[str, Any]] | None = None
          ) -> dict[str, Any]:
    """Train per ``cfg``, writing TensorBoard events, checkpoints and summary.json in ``run_dir``.

    ``resume_from`` is a loaded checkpoint of this run to continue from; ``on_start`` is
    called once the envs and networks are built, before the first env step; ``init`` (a new
    run only) sets the freshly built networks' weights, for example from another run
    (:func:`ppo_cli.transfer.initializer`), and returns what it did, for the summary.
    Returns the summary.
    """
    run_dir.mkdir(parents=True, exist_ok=True)
    ckpt_dir = run_dir / "checkpoints"
    torch.set_num_threads(cfg.torch_threads)
    device = resolve_device(cfg.device)
    seed_everything(cfg.seed)
    a = cfg.algo
    T, E = a.num_steps, cfg.env.num_envs

    envs = make_vector_env(cfg.env, device=device)
    ev = cfg.eval
    most = max(ev.episodes, ev.final_episodes, ev.best_episodes)
    try:
        evaluator = Evaluator(cfg.env, min(ev.num_envs, most), device)
    except BaseException:
        envs.close()
        raise
    A = envs.num_agents
    groups = make_groups(envs.agents, envs.observation_spaces, envs.action_spaces,
                         a.parameter_sharing, a.groups)
    learners = [
        GroupLearner(g, envs.obs_dims[g.indices[0]], envs.state_dim,
                     envs.action_spaces[g.agents[0]], envs.has_action_mask, cfg, device)
        for g in groups
    ]
    agent_spaces = [envs.action_spaces[name] for name in envs.agents]  # in agent order
    reward_scaler = RewardScaler((E, A), a.gamma, a.clip_reward) if a.norm_reward else None
    generator = torch.Generator().manual_seed(cfg.seed)
    progress = Progress()
    start_iteration, global_step = 0, 0

    if init is not None and resume_from is None:
        try:
            progress.init_from = init(learners)
        except BaseException:
            envs.close()
            evaluator.close()
            raise
    if resume_from is not None:
        for learner in learners:
            learner.load_state_dict(resume_from["groups"][learner.group.name])
        if reward_scaler is not None and resume_from.get("reward_scaler") is not None:
            reward_scaler.load_state_dict(resume_from["reward_scaler"])
        checkpoint.set_rng_state(resume_from["rng"])
        generator.set_state(resume_from["rng"]["generator"])
        progress = Progress(**copy.deepcopy(resume_from["progress"]))
        start_iteration, global_step = resume_from["iteration"], resume_from["global_step"]
        for stale in ckpt_dir.glob(".*.tmp"):  # a save the kill interrupted
            stale.unlink()
        progress.best = _best_on_disk(ckpt_dir / "best.pt", progress.best)

    def payload(iteration: int) -> dict[str, Any]:
        return {
            "config": cfg.to_dict(),
            # per group: its agents, model, optimizer, value_norm and obs_norm state
            "groups": {g.group.name: g.state_dict() for g in learners},
            "reward_scaler": reward_scaler.state_dict() if reward_scaler is not None else None,
            "iteration": iteration,
            "global_step": global_step,
            "rng": {**checkpoint.rng_state(), "generator": generator.get_state()},
            "progress": progress.__dict__.copy(),
            "agents": list(envs.agents),
        }

    completed = (start_iteration, global_step)  # the last iteration done, and its env steps

    def env_failed(e: Exception, call: str, at_step: int) -> EnvError:
        """An env raised: keep the last completed iteration in last.pt, and say what failed."""
        nonlocal global_step
        iteration, steps = completed
        if iteration > start_iteration:
            global_step = steps
            checkpoint.save(ckpt_dir / "last.pt", payload(iteration))
        last = ckpt_dir / "last.pt"
        what = (str(e) if isinstance(e, RemoteError) else f"{type(e).__name__}: {e}")
        what = what.strip().splitlines()[0]
        return EnvError(f"env.id={cfg.env.id!r}: {call} raised {what} (at env step {at_step})",
                        last if last.is_file() else None)

    def run_eval(episodes: int, policy: Policy | None = None, first: int = 0,
                 deterministic: bool = ev.deterministic) -> EvalResult:
        """Episodes ``first .. first + episodes - 1`` of the seeded evaluation episodes."""
        for learner in learners:
            learner.train(False)
        pol = policy or learners_policy(learners, A, deterministic)
        try:
            result = evaluator(pol, episodes, ev.seed, first)
        except Exception as e:
            raise env_failed(e, "an evaluation env", global_step) from e
        for learner in learners:
            learner.train(True)
        return result

    if on_start is not None:
        on_start()
    if progress.random_policy is None:
        rand = random_policy(agent_spaces, cfg.seed)
        progress.random_policy = run_eval(ev.final_episodes, rand).summary(groups)

    writer = SummaryWriter(str(run_dir), purge_step=global_step + 1 if resume_from else None)
    if resume_from is None:
        writer.add_text("hyperparameters", hparams_markdown(cfg))

    # env outputs of one rollout [T, E, A], on the run's device; each learner keeps its own
    # model inputs/outputs
    rewards = torch.zeros((T, E, A), device=device)
    terms = torch.zeros((T, E, A), dtype=torch.bool, device=device)
    truncs = torch.zeros((T, E, A), dtype=torch.bool, device=device)
    dones = torch.zeros((T, E), dtype=torch.bool, device=device)

    reset_seeds = [cfg.seed + i + 7919 * start_iteration for i in range(E)]
    try:
        obs, state, alive = envs.reset(reset_seeds)
    except Exception as e:
        raise env_failed(e, "reset()", global_step) from e
    for learner in learners:
        learner.receive(obs, state, alive, envs.action_mask)

    def tag(section: str, name: str, group: str) -> str:
        """``section/name``, or ``section/<group>/name`` where there are several groups."""
        return f"{section}/{group}/{name}" if len(learners) > 1 else f"{section}/{name}"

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
        clip_now = a.clip_coef * frac if (a.anneal_clip and a.clip_coef) else a.clip_coef

        episodes = []
        for t in range(T):
            actions = joint_actions(learners, [g.act(t) for g in learners], A)
            try:
                step = envs.step(actions)
            except Exception as e:
                raise env_failed(e, "step()", global_step) from e
            global_step += E
            # numpy arrays (Python envs) are wrapped without a copy on the CPU; a VMAS env's
            # tensors are on the device already
            reward, trunc = as_tensor(step.reward, device), as_tensor(step.truncated, device)
            rewards[t], terms[t], truncs[t], dones[t] = (
                reward, as_tensor(step.terminated, device), trunc, as_tensor(step.done, device))
            if reward_scaler is not None:
                ended = terms[t] | truncs[t] | dones[t][:, None]
                rewards[t] = reward_scaler(reward, as_tensor(alive, device), ended)
            for learner in learners:
                if trunc[:, learner.sel].any():
                    learner.bootstrap(t, step.final_obs, step.final_state)
                learner.receive(step.obs, step.state, step.alive, envs.action_mask)
            alive = step.alive
            episodes += step.episodes

        for learner in learners:
            stats = learner.update(rewards, terms, truncs, dones, lr_now, clip_now, generator)
            name = learner.group.name
            bad = [k for k in ("policy_loss", "value_loss", "entropy")
                   if stats["epochs"] and not np.isfinite(stats[k])]
            if bad:  # the weights are spoilt: keep the checkpoints as they are
                kept = next((p for p in (ckpt_dir / "last.pt", ckpt_dir / "best.pt")
                             if p.is_file()), None)
                raise RunError(f"{tag('losses', bad[0], name)} is {stats[bad[0]]} at iteration "
                               f"{iteration} (env step {global_step}); the update stopped there",
                               kept, resumable=False)
            for k in ("policy_loss", "value_loss", "entropy", "approx_kl", "clipfrac",
                      "explained_variance"):
                writer.add_scalar(tag("losses", k, name), stats[k], global_step)
            writer.add_scalar(tag("losses", "update_epochs", name), stats["epochs"], global_step)

        elapsed = time.time() - loop_start - (progress.eval_time_s - eval_before)
        sps = (global_step - steps_before) / max(elapsed, 1e-9)
        writer.add_scalar("charts/learning_rate", lr_now, global_step)
        writer.add_scalar("perf/sps", sps, global_step)
        if episodes:
            writer.add_scalar("charts/episode_return_sum",
                              float(np.mean([e.return_sum for e in episodes])), global_step)
            writer.add_scalar("charts/episode_return_mean",
                              float(np.mean([e.return_mean for e in episodes])), global_step)
            writer.add_scalar("charts/episode_length",
                              float(np.mean([e.length for e in episodes])), global_step)
            if len(learners) > 1:
                per_agent = np.stack([e.returns for e in episodes])
                for g in groups:
                    for k, v in group_returns(per_agent, g).items():
                        writer.add_scalar(f"charts/{g.name}/episode_{k}", v, global_step)

        if ev.every and iteration % ev.every == 0:
            eval_start = time.time()
            result = run_eval(ev.episodes)
            record = eval_record(result, global_step, groups)
            progress.evals.append(record)
            writer.add_scalar("eval/episode_return_sum", result.mean, global_step)
            writer.add_scalar("eval/episode_return_mean", record["episode_return_mean"],
                              global_step)
            writer.add_scalar("eval/episode_length", float(np.mean(result.length)), global_step)
            if record["terminated_rate"] is not None:
                writer.add_scalar("eval/terminated_rate", record["terminated_rate"], global_step)
            if len(learners) > 1:
                for g in groups:
                    for k, v in record["groups"][g.name].items():
                        writer.add_scalar(f"eval/{g.name}/episode_{k}", v, global_step)
            target = ev.target_return
            if target is not None and progress.reached is None and result.mean >= target:
                progress.reached = global_step
                progress.reached_time_s = wall_before + time.time() - loop_start
            if progress.best is None or result.mean > progress.best["return_mean"]:
                # a candidate: scored on eval.best_episodes episodes before it replaces the best
                if ev.best_episodes > ev.episodes:
                    result = result + run_eval(ev.best_episodes - ev.episodes, first=ev.episodes)
                if progress.best is None or result.mean > progress.best["return_mean"]:
                    progress.best = eval_record(result, global_step, groups)
                    progress.wall_time_s = wall_before + time.time() - loop_start
                    checkpoint.save(ckpt_dir / "best.pt", payload(iteration))
            progress.eval_time_s += time.time() - eval_start
            bar.set_postfix(sps=f"{sps:.0f}", eval=f"{record['return_mean']:.1f}")
        else:
            bar.set_postfix(sps=f"{sps:.0f}", eval=(f"{progress.evals[-1]['return_mean']:.1f}"
                                                     if progress.evals else "-"))
        bar.update(global_step - bar.n)

        if cfg.checkpoint.every and iteration % cfg.checkpoint.every == 0:
            progress.wall_time_s = wall_before + time.time() - loop_start
            data = payload(iteration)
            checkpoint.save(ckpt_dir / f"iter_{iteration:06d}.pt", data)
            checkpoint.save(ckpt_dir / "last.pt", data)
        completed = (iteration, global_step)

    bar.close()
    train_time = time.time() - loop_start
    progress.wall_time_s = wall_before + train_time
    checkpoint.save(ckpt_dir / "last.pt", payload(num_iterations))

    # the last policy, both greedy and sampled (the headline is the mode eval.deterministic
    # names; the other is run second)
    mode = "greedy" if ev.deterministic else "sampled"
    finals: dict[str, dict[str, Any]] = {}
    for m in sorted(("greedy", "sampled"), key=lambda m: m != mode):
        result = run_eval(ev.final_episodes, deterministic=m == "greedy")
        finals[m] = {**result.summary(groups), "mode": m}
        writer.add_scalar(f"eval/final_{m}_episode_return_sum", result.mean, global_step)
    final_summary = finals[mode]
    writer.add_scalar("eval/final_episode_return_sum", final_summary["return_mean"], global_step)
    vs_random: dict[str, dict[str, float]] = {}
    if len(learners) > 1:  # each group's own policy, the other agents acting at random
        for g, learner in zip(groups, learners, strict=True):
            others = random_policy(agent_spaces, cfg.seed)  # the same stream for each group
            mixed = learners_policy([learner], A, ev.deterministic, others)
            vs_random[g.name] = run_eval(ev.final_episodes, mixed).group_returns(g)
    # the best policy, again over the final evaluation's episodes (headline mode)
    best_final: dict[str, Any] | None = None
    if progress.best is not None and (ckpt_dir / "best.pt").is_file():
        saved = checkpoint.load(ckpt_dir / "best.pt")["groups"]
        for learner in learners:
            learner.load_state_dict(saved[learner.group.name])
        best = run_eval(ev.final_episodes)
        best_final = {**best.summary(groups), "mode": mode, "step": progress.best["step"]}
        writer.add_scalar("eval/best_final_episode_return_sum", best.mean, global_step)
    writer.close()
    envs.close()
    evaluator.close()
    wall = wall_before + time.time() - loop_start
    summary = {
        "env": cfg.env.id,
        "env_preset": cfg.env.name,
        "algo": a.name,
        "seed": cfg.seed,
        "agents": list(envs.agents),
        "parameter_sharing": a.parameter_sharing,
        # per group of agents sharing a network: its agents and final-evaluation returns
        # (return_sum: summed over the group's agents; return_mean: averaged over them)
        "groups": {g.name: {"agents": list(g.agents), **final_summary["groups"][g.name],
                            "random_return_sum":
                                progress.random_policy["groups"][g.name]["return_sum"],
                            "random_return_mean":
                                progress.random_policy["groups"][g.name]["return_mean"],
                            **{f"vs_random_{k}": v for k, v in vs_random.get(g.name, {}).items()}}
                   for g in groups},
        "total_timesteps": global_step,
        "num_iterations": num_iterations,
        "wall_time_s": wall,
        # training throughput: env steps per second of the loop, periodic evaluations excluded
        "sps": (global_step - steps_before)
        / max(train_time - (progress.eval_time_s - eval_before), 1e-9),
        "eval_time_s": progress.eval_time_s,
        # the last policy over eval.final_episodes: the headline (eval.deterministic's mode),
        # and greedy and sampled
        "final_eval": final_summary,
        "final_eval_greedy": finals["greedy"],
        "final_eval_sampled": finals["sampled"],
        # best.pt's policy (the best periodic evaluation, scored on eval.best_episodes) over
        # the final evaluation's episodes, headline mode; null without periodic evaluations
        "best_final_eval": best_final,
        "random_policy": progress.random_policy,
        "best_eval": progress.best,
        "target_return": ev.target_return,
        "reached": progress.reached,
        "reached_time_s": progress.reached_time_s,
        "evals": progress.evals,
        "init_from": progress.init_from,
        "checkpoints": {"last": "checkpoints/last.pt",
                        "best": "checkpoints/best.pt" if progress.best else None},
    }
    write_json(run_dir / "summary.json", summary)
    return summary
