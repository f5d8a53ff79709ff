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
import torch

from ppo_cli.callbacks import Callback, CallbackList, default_callbacks
from ppo_cli.config import TrainConfig
from ppo_cli.distributed import PeerLost, World
from ppo_cli.envs.types import Episode
from ppo_cli.evaluate import group_returns, random_policy
from ppo_cli.files import write_json
from ppo_cli.interrupts import Abort, Interrupted, Interrupts, signal_name
from ppo_cli.loggers import Logger, SweepInfo, hparams_markdown, tags
from ppo_cli.rollout import Rollout
from ppo_cli.session import Init, Run

log = logging.getLogger(__name__)

UPDATE_STATS = ("policy_loss", "value_loss", "entropy", "approx_kl", "clipfrac",
                "explained_variance")


def train(cfg: TrainConfig, run_dir: Path, resume_from: dict[str, Any] | None = None, *,
          init: Init | None = None, callbacks: Sequence[Callback] = (),
          loggers: Sequence[Logger] = (), sweep: SweepInfo | None = None,
          interrupts: Interrupts | None = None, command: Sequence[str] | None = None,
          world: World | None = None,
          origin: tuple[Mapping[str, str | None], Sequence[str]] | None = None
          ) -> dict[str, Any]:
    """Train per ``cfg``, writing TensorBoard events, checkpoints and summary.json in ``run_dir``.

    ``resume_from``: a loaded checkpoint of this run to continue from; ``init`` (a new run
    only): sets the freshly built networks' weights and returns what it did, for the summary
    (a new run whose ``cfg.init_from`` is set and that gets no ``init`` takes
    :func:`ppo_cli.transfer.initializer`'s);
    ``callbacks`` and ``loggers`` run beside the trainer's own; ``sweep``: the sweep this run
    is a job of; ``interrupts``: the stop mark (:mod:`ppo_cli.interrupts`) that signal
    handlers set, checked at every env step and minibatch: a stop raises
    :class:`~ppo_cli.interrupts.Interrupted` after last.pt and summary.json are written;
    ``command``: the command line, and ``origin``: the presets and overrides the config was
    composed from (where no Hydra job in ``run_dir`` says), for run.json
    (:mod:`ppo_cli.provenance`); ``world``: this
    process's rank of a data-parallel run (:mod:`ppo_cli.distributed`; the other ranks get
    none of the caller's callbacks and loggers, and return an empty summary). Returns the
    summary.
    """
    from ppo_cli import provenance
    from ppo_cli.finals import final_evaluations, summary

    if (init is None and cfg.init_from is not None and resume_from is None
            and (world is None or world.main)):  # the other ranks take the main rank's weights
        from ppo_cli.transfer import initializer

        init = initializer(cfg)  # a new run with init_from: its weights come from there
    with Run(cfg, run_dir, resume_from, init, loggers, sweep, interrupts, world) as run:
        if not run.world.main:
            return follow(run)
        log.info(plan_line(cfg, run.run_dir, run.global_step if run.resumed else None,
                           run.world.size))
        provenance.start(run.run_dir, device=str(run.device), threads=torch.get_num_threads(),
                         command=command, ranks=run.world.size, resumed=run.resumed,
                         presets=origin[0] if origin else None,
                         overrides=origin[1] if origin else None)
        events = CallbackList([*default_callbacks(), *callbacks])
        try:
            stopped = loop(run, events)
            run.end_training()
            out = summary(run, final_evaluations(run), "stopped" if stopped else "completed")
            write_json(run.run_dir / "summary.json", out)
            run.logger.finish(out)
        except Interrupted as stop:
            try:
                interrupted(run, stop)
            finally:  # also where a second signal (Abort) cuts the save short
                events.on_exception(run, stop)
                provenance.end(run.run_dir, "interrupted", signal_name(stop.signum))
            raise
        except BaseException as e:
            if isinstance(e, PeerLost):  # another rank stopped: keep the last whole iteration
                e.checkpoint = run.save_boundary(before_first=False)
            events.on_exception(run, e)
            provenance.end(run.run_dir, *ended(e))
            raise
        events.on_end(run, out)
        provenance.end(run.run_dir, "stopped" if stopped else "finished")
    return out


def loop(run: Run, events: Callback) -> bool:
    """The iterations: collect, update each group, log, the callbacks. Returns whether a
    callback asked to stop."""
    begin(run)
    rollout = Rollout(run)
    rollout.reset()
    run.mark()
    events.on_start(run)
    run.clock.restart()
    for _ in run.iterations():
        episodes = rollout.collect()
        lr, clip = run.schedule()
        for learner in run.learners:
            stats = learner.update(*rollout.flags, lr, clip, run.generator,
                                   run.interrupts.check, rollout.present)
            events.on_update(run, learner, stats)
            group = learner.group.name if run.grouped else None
            run.logger.log(update_metrics(stats, group), run.global_step)
        metrics = iteration_metrics(run, episodes, lr)
        run.logger.log(metrics, run.global_step)
        with run.world.alone():  # the main rank's evaluations: the others wait in agree
            asked = events.on_iteration_end(run, metrics)
        stopped = run.world.agree(asked)  # every rank stops
        run.mark()
        if stopped:
            return True
    return False


def follow(run: Run) -> dict[str, Any]:
    """A rank of a data-parallel run other than the main one: the iterations alone (its
    opponent pool too, in a turn-based game); the main rank evaluates, logs and writes."""
    from ppo_cli.callbacks import SelfPlaySnapshots

    loop(run, SelfPlaySnapshots())
    return {}


def ended(e: BaseException) -> tuple[str, str]:
    """(status, error line) of run.json for a run that raised."""
    from ppo_cli.commands import error_line

    if isinstance(e, Abort):
        return "interrupted", f"{signal_name(e.signum)} twice: stopped at once"
    return "failed", error_line(e)


def interrupted(run: Run, stop: Interrupted) -> None:
    """A stop on a signal: last.pt from the end of the last whole iteration, summary.json with
    ``status: "interrupted"``; the stop then carries the env step, last.pt and the summary."""
    from ppo_cli.finals import interrupted_summary

    stop.checkpoint = run.save_boundary()
    stop.summary = out = interrupted_summary(run, signal_name(stop.signum), stop.checkpoint)
    stop.step = out["total_timesteps"]
    if stop.checkpoint is None:  # stopped before its first env step: nothing to continue, and
        return  # the run dir may start the run again
    write_json(run.run_dir / "summary.json", out)
    run.logger.text("interrupted", f"{signal_name(stop.signum)} at env step {run.global_step}; "
                    f"last.pt holds env step {stop.step}")
    log.info(f"ppo-train: {signal_name(stop.signum)} at env step {run.global_step} (iteration "
             f"{run.iteration}); last.pt holds the end of iteration {out['iteration']} "
             f"(env step {stop.step})")
    try:
        run.logger.finish(out)
    except Exception:  # the stop is what the user asked for: a logger's failure is logged
        log.warning("ppo-train: a logger failed to record the stop", exc_info=True)


def begin(run: Run) -> None:
    """Before the first env step: the random policy's evaluation (once per run, on the
    final evaluation's episodes) and the hyperparameters as text: the main rank's."""
    if not run.world.main:
        run.world.agree(False)  # while the main rank evaluates the random policy
        return
    if run.progress.random_policy is None:
        rand = random_policy(run.agent_spaces, run.cfg.seed)
        with run.world.alone():
            result = run.evaluate(run.cfg.eval.final_episodes, rand)
        run.progress.random_policy = result.summary(run.groups)
    run.world.agree(False)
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


def plan_line(cfg: TrainConfig, run_dir: Path, resume_at: int | None, ranks: int = 1) -> str:
    """The first line of a run: what it trains, how many env steps, and where it writes."""
    steps = cfg.num_iterations * cfg.batch_size
    what = (f"{cfg.env.id} (env={cfg.env.name}), algo={cfg.algo.name}, seed {cfg.seed}: "
            f"{steps} env steps, {cfg.num_iterations} iterations of {cfg.batch_size} "
            f"(env.num_envs={cfg.env.num_envs} x algo.num_steps={cfg.algo.num_steps})")
    if ranks > 1:
        what += f" on {ranks} ranks of {cfg.env.num_envs // ranks} env copies each"
    if steps != cfg.total_timesteps:
        what += f"; total_timesteps={cfg.total_timesteps} rounded down to whole iterations"
    if resume_at is not None:
        what += f"; resuming at env step {resume_at}"
    elif cfg.init_from is not None:
        what += f"; weights from {cfg.init_from}"
    return f"ppo-train: {what}; run dir: {run_dir}"
