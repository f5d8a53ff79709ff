"""Callbacks: what happens around the loop, each in a room of its own.

A callback implements any of five events (the rest are inherited no-ops from
:class:`Callback`, or simply left out): ``on_start`` once before the first env step,
``on_update`` after each group's update with its statistics, ``on_iteration_end`` after each
iteration with its ``charts/`` and ``perf/`` metrics (returning True asks the run to stop
there: last.pt is written and the run finishes as ``status: "stopped"``), ``on_exception``
when the run fails, and ``on_end`` with the summary. The trainer's own features are
callbacks too: the NaN stop, periodic evaluation with best.pt and ``reached``, checkpoints
and the progress bar
(:func:`default_callbacks`); a caller of :func:`ppo_cli.run` adds its own after them, a
:class:`StopRequest` for a stop asked from outside the loop.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ppo_cli.errors import RunError
from ppo_cli.learner import GroupLearner
from ppo_cli.loggers import tags
from ppo_cli.session import Run


class Callback:
    """The protocol, with no-op defaults; override the events you need."""

    def on_start(self, run: Run) -> None:
        pass

    def on_update(self, run: Run, learner: GroupLearner, stats: Mapping[str, float]) -> None:
        pass

    def on_iteration_end(self, run: Run, metrics: Mapping[str, float]) -> bool:
        return False

    def on_exception(self, run: Run, error: BaseException) -> None:
        pass

    def on_end(self, run: Run, summary: Mapping[str, Any]) -> None:
        pass


class CallbackList(Callback):
    """Several callbacks as one, called in order; a stop asked by any of them is kept, and
    every callback still sees the iteration's end."""

    def __init__(self, callbacks: Sequence[Callback]):
        self.callbacks = list(callbacks)

    def _each(self, event: str) -> list[Any]:
        """The callbacks' handlers of ``event``: a callback that does not subclass
        :class:`Callback` may leave events out."""
        return [h for h in (getattr(c, event, None) for c in self.callbacks) if h is not None]

    def on_start(self, run: Run) -> None:
        for handler in self._each("on_start"):
            handler(run)

    def on_update(self, run: Run, learner: GroupLearner, stats: Mapping[str, float]) -> None:
        for handler in self._each("on_update"):
            handler(run, learner, stats)

    def on_iteration_end(self, run: Run, metrics: Mapping[str, float]) -> bool:
        stops = [bool(handler(run, metrics)) for handler in self._each("on_iteration_end")]
        return any(stops)

    def on_exception(self, run: Run, error: BaseException) -> None:
        for handler in self._each("on_exception"):
            handler(run, error)

    def on_end(self, run: Run, summary: Mapping[str, Any]) -> None:
        for handler in self._each("on_end"):
            handler(run, summary)


LOSSES = ("policy_loss", "value_loss", "entropy")


class NanStop(Callback):
    """A loss that is not finite spoils the weights: stop there, keeping the checkpoints as
    they are (the error names the last good one, and says a resume would meet it again)."""

    def on_update(self, run: Run, learner: GroupLearner, stats: Mapping[str, float]) -> None:
        bad = [k for k in LOSSES if stats["epochs"] and not np.isfinite(stats[k])]
        if not bad:
            return
        kept = next((p for p in (run.ckpt_dir / "last.pt", run.ckpt_dir / "best.pt")
                     if p.is_file()), None)
        tag = next(iter(tags("losses", {bad[0]: 0.0},
                             learner.group.name if run.grouped else None)))
        raise RunError(f"{tag} is {stats[bad[0]]} at iteration {run.iteration} (env step "
                       f"{run.global_step}); the update stopped there", kept, resumable=False)


class PeriodicEval(Callback):
    """Every ``eval.every`` iterations: the seeded evaluation, its ``eval/`` scalars, the env
    step where ``eval.target_return`` was first reached, and best.pt where the policy beats
    the best so far (a candidate is scored on ``eval.best_episodes`` episodes before it
    replaces the best)."""

    def on_iteration_end(self, run: Run, metrics: Mapping[str, float]) -> bool:
        ev = run.cfg.eval
        if not ev.every or run.iteration % ev.every:
            return False
        start = time.time()
        result = run.evaluate(ev.episodes)
        record = result.summary(run.groups, step=run.global_step)
        run.progress.evals.append(record)
        run.logger.log(eval_metrics(record, run.grouped), run.global_step)
        progress = run.progress
        if (ev.target_return is not None and progress.reached is None
                and result.mean >= ev.target_return):
            progress.reached, progress.reached_time_s = run.global_step, run.clock.now()
        if progress.best is None or result.mean > progress.best["return_mean"]:
            if ev.best_episodes > ev.episodes:
                result = result + run.evaluate(ev.best_episodes - ev.episodes,
                                               first=ev.episodes)
            if progress.best is None or result.mean > progress.best["return_mean"]:
                progress.best = result.summary(run.groups, step=run.global_step)
                run.save("best")
        progress.eval_time_s += time.time() - start
        return False


def eval_metrics(record: Mapping[str, Any], grouped: bool) -> dict[str, float]:
    """A periodic evaluation's ``eval/`` scalars."""
    out = tags("eval", {"episode_return_sum": record["return_mean"],
                        "episode_return_mean": record["episode_return_mean"]["mean"],
                        "episode_length": record["episode_length_mean"]})
    if record["terminated_rate"] is not None:
        out["eval/terminated_rate"] = record["terminated_rate"]
    if grouped:
        for name, g in record["groups"].items():
            out.update(tags("eval", {"episode_return_sum": g["return_sum"],
                                     "episode_return_mean": g["return_mean"]}, name))
    return out


def prune_iterations(ckpt_dir: Path, keep: int) -> None:
    """Delete all but the newest ``keep`` ``iter_<N>.pt`` of ``ckpt_dir`` (by N)."""
    numbered = sorted((int(p.stem[len("iter_"):]), p) for p in ckpt_dir.glob("iter_*.pt")
                      if p.stem[len("iter_"):].isdigit())
    for _, old in numbered[:-keep]:
        old.unlink(missing_ok=True)


class Checkpoints(Callback):
    """Every ``checkpoint.every`` iterations: ``iter_<N>.pt`` and last.pt (one payload), the
    newest ``checkpoint.keep`` of the ``iter_<N>.pt`` kept; and last.pt at the first
    iteration end ``checkpoint.every_minutes`` after the last one."""

    def on_start(self, run: Run) -> None:
        self.saved_at = time.monotonic()

    def on_iteration_end(self, run: Run, metrics: Mapping[str, float]) -> bool:
        ck = run.cfg.checkpoint
        if ck.every and run.iteration % ck.every == 0:
            run.save(f"iter_{run.iteration:06d}", "last")
            if ck.keep is not None and run.world.main:
                prune_iterations(run.ckpt_dir, ck.keep)
            self.saved_at = time.monotonic()
        elif ck.every_minutes and time.monotonic() - self.saved_at >= 60 * ck.every_minutes:
            run.save("last")
            self.saved_at = time.monotonic()
        return False


class ProgressBar(Callback):
    """tqdm over the run's env steps, with the training speed and the last evaluation
    (``progress=false`` turns it off)."""

    def on_start(self, run: Run) -> None:
        from tqdm import tqdm

        cfg = run.cfg
        self.bar = tqdm(total=cfg.num_iterations * cfg.batch_size, initial=run.global_step,
                        unit="step", disable=not cfg.progress, dynamic_ncols=True,
                        desc=f"{cfg.env.name}/{cfg.algo.name}")

    def on_iteration_end(self, run: Run, metrics: Mapping[str, float]) -> bool:
        evals = run.progress.evals
        self.bar.set_postfix(sps=f"{metrics['perf/sps']:.0f}",
                             eval=f"{evals[-1]['return_mean']:.1f}" if evals else "-")
        self.bar.update(run.global_step - self.bar.n)
        return False

    def close(self) -> None:
        if hasattr(self, "bar"):
            self.bar.close()

    def on_exception(self, run: Run, error: BaseException) -> None:
        self.close()

    def on_end(self, run: Run, summary: Mapping[str, Any]) -> None:
        self.close()


class StopRequest(Callback):
    """A stop asked from outside the loop (a signal handler, another thread): pass one in the
    run's callbacks and :meth:`request` a stop; the run stops at the end of the iteration
    (last.pt written, ``status: "stopped"``)."""

    def __init__(self) -> None:
        self.reason: str | None = None

    def request(self, reason: str = "requested") -> None:
        self.reason = reason

    def on_iteration_end(self, run: Run, metrics: Mapping[str, float]) -> bool:
        return self.reason is not None

    def on_end(self, run: Run, summary: Mapping[str, Any]) -> None:
        self.reason = None  # answered: the same object may serve a later run

    def on_exception(self, run: Run, error: BaseException) -> None:
        self.reason = None  # the run ended otherwise: a later run starts without the stop


class SelfPlaySnapshots(Callback):
    """A turn-based game's opponent pool takes its snapshots (:mod:`ppo_cli.selfplay`)."""

    def on_iteration_end(self, run: Run, metrics: Mapping[str, float]) -> bool:
        if run.selfplay is not None:
            run.selfplay.iteration_end(run.iteration)
        return False


def default_callbacks() -> list[Callback]:
    """The trainer's own callbacks, in the order they run at each iteration's end (a caller's
    callbacks, a :class:`StopRequest` among them, run after these)."""
    return [NanStop(), SelfPlaySnapshots(), PeriodicEval(), ProgressBar(), Checkpoints()]
