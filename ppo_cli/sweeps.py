"""Multirun jobs that fail alone, sweeps that can be run again, and the sweep's end.

Hydra's launchers (basic, joblib, submitit, ray) and the Optuna sweeper stop a sweep at its
first failed job. Here a job never raises: :func:`run_job` records what happened in the job's
``status.json`` (``finished`` with the objective, or ``failed`` with the error line) and gives
the sweeper the objective, NaN for a failed job (Optuna counts it as a failed trial). A sweep
run again in the same ``hydra.sweep.dir`` skips its finished jobs and resumes killed ones from
their ``checkpoints/last.pt``. :class:`SweepEnd` (a Hydra callback) then says how many jobs
finished and failed, and makes the command exit 1 if any failed.
"""

from __future__ import annotations

import json
import logging
import math
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback

STATUS = "status.json"
log = logging.getLogger("ppo_cli")


def read_status(run_dir: Path) -> dict[str, Any] | None:
    path = Path(run_dir) / STATUS
    if not path.is_file():
        return None
    data: dict[str, Any] = json.loads(path.read_text())
    return data


def write_status(run_dir: Path, **fields: Any) -> None:
    from ppo_cli.train import write_json

    write_json(Path(run_dir) / STATUS, {"time": time.strftime("%Y-%m-%dT%H:%M:%S"), **fields})


def objective(summary: dict[str, Any]) -> float:
    """What a sweeper maximizes: the final evaluation's mean return (summed over agents)."""
    return float(summary["final_eval"]["return_mean"])


def prepare(run_dir: Path) -> str:
    """What to do with a job dir of a sweep run again: ``skip`` (finished), ``resume`` (killed
    after a checkpoint) or ``start`` (new, or killed before its first checkpoint: the partial
    events and checkpoints of that attempt are removed)."""
    if (run_dir / "summary.json").is_file():
        return "skip"
    if (run_dir / "checkpoints" / "last.pt").is_file():
        return "resume"
    for stale in run_dir.glob("events.out.tfevents.*"):
        stale.unlink()
    shutil.rmtree(run_dir / "checkpoints", ignore_errors=True)
    return "start"


def run_job(run_dir: Path, overrides: list[str], job: Callable[[str], dict[str, Any]]) -> float:
    """Run one job of a sweep (``job(action)`` trains and returns the summary); never
    raises for the job's own failure."""
    action = prepare(run_dir)
    if action == "skip":
        from ppo_cli.runs import read_summary

        summary = read_summary(run_dir)
        log.info(f"ppo-train: {run_dir}: finished in an earlier run of this sweep; skipped")
        return objective(summary)
    try:
        summary = job(action)
    except SystemExit as e:  # a one-line error already printed; exit code 2 or 1
        error = getattr(e, "message", None) or f"exit code {e.code}"
        write_status(run_dir, status="failed", error=error, overrides=overrides)
        return math.nan
    write_status(run_dir, status="finished", objective=objective(summary), overrides=overrides)
    return objective(summary)


class JobFailed(SystemExit):
    """A job's one-line error, already printed; carries the line for status.json."""

    def __init__(self, code: int, message: str):
        super().__init__(code)
        self.message = message


class SweepEnd(Callback):
    """At the end of a multirun: how many jobs finished and failed; exit code 1 if any
    failed (after every job ran)."""

    def on_multirun_end(self, config: Any, **kwargs: Any) -> None:
        sweep_dir = Path(str(config.hydra.sweep.dir))
        statuses = [(p.parent, read_status(p.parent))
                    for p in sorted(sweep_dir.glob(f"*/{STATUS}"))]
        failed = [(d, s) for d, s in statuses if s and s["status"] == "failed"]
        done = len(statuses) - len(failed)
        print(f"ppo-train: sweep {sweep_dir}: {done} jobs finished, {len(failed)} failed"
              + (f"; ppo-summary {sweep_dir} shows them" if failed else ""))
        for d, s in failed:
            print(f"ppo-train: failed job {d.name}: {s['error']}",
                  file=sys.stderr)
        if failed:
            raise SystemExit(1)
