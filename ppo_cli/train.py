"""The training loop: collect -> update -> log -> callbacks, then the final evaluations.

PPO, IPPO, MAPPO and A2C are all this loop; they differ in config values only (what the critic
reads, clipping, epochs). A single-agent env is the one-agent case. The rooms it reads as an
outline of: :mod:`ppo_cli.session` (what a run owns, its state and checkpoints),
:mod:`ppo_cli.rollout` (T env steps), :mod:`ppo_cli.learner` (advantages and the update),
:mod:`ppo_cli.loggers` (metrics), :mod:`ppo_cli.callbacks` (evaluation, checkpoints, the NaN
stop, the progress bar, stop requests) and :mod:`ppo_cli.finals` (the final evaluations and
the summary).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ppo_cli.callbacks import Callback, CallbackList, default_callbacks
from ppo_cli.config import TrainConfig
from ppo_cli.envs.types import Episode
from ppo_cli.evaluate import group_returns, random_policy
from ppo_cli.files import write_json
from ppo_cli.loggers import Logger, hparams_markdown, tags
from ppo_cli.rollout import Rollout
from ppo_cli.session import Init, Run

log = logging.getLogger(__name__)

UPDATE_STATS = ("policy_loss", "value_loss", "entropy", "approx_kl", "clipfrac",
                "explained_variance")


def train(cfg: TrainConfig, run_dir: Path, resume_from: dict[str, Any] | None = None, *,
          init: Init | None = None, callbacks: Sequence[Callback] = (),
          loggers: Sequence[Logger] = ()) -> dict[str, Any]:
    """Train per ``cfg``, writing TensorBoard events, checkpoints and summary.json in ``run_dir``.

    ``resume_from``: a loaded checkpoint of this run to continue from; ``init`` (a new run
    only): sets the freshly built networks' weights, for example from another run
    (:func:`ppo_cli.transfer.initializer`), and returns what it did, for the summary;
    ``callbacks`` and ``loggers`` run beside the trainer's own. Returns the summary.
    """
    from ppo_cli.finals import final_evaluations, summary

    with Run(cfg, run_dir, resume_from, init, loggers) as run:
        log.info(plan_line(cfg, run.run_dir, run.global_step if run.resumed else None))
        events = CallbackList([*default_callbacks(), *callbacks])
        try:
            begin(run)
            rollout = Rollout(run)
            rollout.reset()
            events.on_start(run)
            run.clock.restart()
            stopped = False
            for _ in run.iterations():
                episodes = rollout.collect()
                lr, clip = run.schedule()
                for learner in run.learners:
                    stats = learner.update(*rollout.flags, lr, clip, run.generator)
                    events.on_update(run, learner, stats)
                    group = learner.group.name if run.grouped else None
                    run.logger.log(update_metrics(stats, group), run.global_step)
                metrics = iteration_metrics(run, episodes, lr)
                run.logger.log(metrics, run.global_step)
                stopped = events.on_iteration_end(run, metrics)
                run.completed = (run.iteration, run.global_step)
                if stopped:
                    break
            run.end_training()
            out = summary(run, final_evaluations(run), "stopped" if stopped else "completed")
            write_json(run.run_dir / "summary.json", out)
        except BaseException as e:
            events.on_exception(run, e)
            raise
        events.on_end(run, out)
    return out


def begin(run: Run) -> None:
    """Before the first env step: the random policy's evaluation (once per run, on the
    final evaluation's episodes) and the hyperparameters as text."""
    if run.progress.random_policy is None:
        rand = random_policy(run.agent_spaces, run.cfg.seed)
        result = run.evaluate(run.cfg.eval.final_episodes, rand)
        run.progress.random_policy = result.summary(run.groups)
    if not run.resumed:
        run.logger.text("hyperparameters", hparams_markdown(run.cfg.to_dict()))


def update_metrics(stats: Mapping[str, float], group: str | None) -> dict[str, float]:
    """One group's update statistics as ``losses/`` scalars."""
    return tags("losses", {**{k: stats[k] for k in UPDATE_STATS},
                           "update_epochs": stats["epochs"]}, group)


def iteration_metrics(run: Run, episodes: list[Episode], lr: float) -> dict[str, float]:
    """The iteration's ``charts/`` (training episodes that ended in it; per group where there
    are several) and ``perf/`` scalars."""
    out = {"charts/learning_rate": lr, "perf/sps": run.sps()}
    if episodes:
        out.update(tags("charts", {
            "episode_return_sum": float(np.mean([e.return_sum for e in episodes])),
            "episode_return_mean": float(np.mean([e.return_mean for e in episodes])),
            "episode_length": float(np.mean([e.length for e in episodes]))}))
        if run.grouped:
            per_agent = np.stack([e.returns for e in episodes])
            for g in run.groups:
                out.update(tags("charts", {f"episode_{k}": v for k, v in
                                           group_returns(per_agent, g).items()}, g.name))
    return out


def plan_line(cfg: TrainConfig, run_dir: Path, resume_at: int | None) -> str:
    """The first line of a run: what it trains, how many env steps, and where it writes."""
    steps = cfg.num_iterations * cfg.batch_size
    what = (f"{cfg.env.id} (env={cfg.env.name}), algo={cfg.algo.name}, seed {cfg.seed}: "
            f"{steps} env steps, {cfg.num_iterations} iterations of {cfg.batch_size} "
            f"(env.num_envs={cfg.env.num_envs} x algo.num_steps={cfg.algo.num_steps})")
    if steps != cfg.total_timesteps:
        what += f"; total_timesteps={cfg.total_timesteps} rounded down to whole iterations"
    if resume_at is not None:
        what += f"; resuming at env step {resume_at}"
    elif cfg.init_from is not None:
        what += f"; weights from {cfg.init_from}"
    return f"ppo-train: {what}; run dir: {run_dir}"
