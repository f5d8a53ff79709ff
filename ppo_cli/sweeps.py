"""Multirun jobs that fail alone, sweeps that can be run again, and the sweep's end.

Hydra's launchers (basic, joblib, submitit, ray) and the Optuna sweeper stop a sweep at its
first failed job. Here a job never raises: :func:`run_job` records what happened in the job's
``status.json`` (``finished`` with the objective, ``failed`` with the error line, or
``interrupted`` by a signal, which stops the sweep) and gives
the sweeper the objective, NaN for a failed job (under Optuna the job raises, which it records
as a failed trial: :func:`ppo_cli.cli.run`). A sweep
run again in the same ``hydra.sweep.dir`` skips its finished jobs and resumes killed ones from
their ``checkpoints/last.pt``; a job dir that holds a run of another config, or that another
process is running, is ``refused`` and left as it is. :class:`SweepEnd` (a Hydra callback)
then says how many jobs finished and failed, and makes the command exit 1 if any failed.
"""

from __future__ import annotations

import logging
import math
import os
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback

from ppo_cli.config import NAMING_KEYS, is_execution_key
from ppo_cli.errors import ConfigError
from ppo_cli.interrupts import Interrupted, Interrupts, signal_name
from ppo_cli.locks import InUse, RunLock

STATUS = "status.json"
# the environment variable that names the sweep command a job runs under: its records carry
# it, so that the sweep's end counts its own jobs alone
COMMAND_VAR = "PPO_CLI_SWEEP_COMMAND"
PID_VAR = "PPO_CLI_SWEEP_PID"  # the sweep's process (cli.sweep_marks)
log = logging.getLogger(__name__)
# the stop mark of a sweep's own process, around its jobs (ppo-train's main holds it;
# forward: set for joblib's workers, SweepEnd)
SWEEP = Interrupts()


def read_status(run_dir: Path) -> dict[str, Any] | None:
    """The job's status.json; None where it is missing, or torn or edited into something
    that is not a status (the job is then judged by its checkpoints and summary alone)."""
    from ppo_cli.files import read_json

    data = read_json(Path(run_dir) / STATUS)
    return data if data is not None and isinstance(data.get("status"), str) else None


def stamped(**fields: Any) -> dict[str, Any]:
    """A job's record: its time and its sweep command's mark (:data:`COMMAND_VAR`), then
    ``fields``."""
    return {"time": time.strftime("%Y-%m-%dT%H:%M:%S"), "command": os.environ.get(COMMAND_VAR),
            **fields}


def write_status(run_dir: Path, **fields: Any) -> None:
    from ppo_cli.files import write_json

    write_json(Path(run_dir) / STATUS, stamped(**fields))


def objective(summary: dict[str, Any]) -> float:
    """What a sweeper maximizes: the final evaluation's mean return (summed over agents)."""
    return float(summary["final_eval"]["return_mean"])




def _differs(saved: dict[str, Any], wanted: dict[str, Any], prefix: str = "") -> str | None:
    """The first key whose value differs between two configs (as plain dicts), as text."""
    for key in sorted(set(saved) | set(wanted)):
        if is_execution_key(f"{prefix}{key}") or f"{prefix}{key}" in NAMING_KEYS:
            continue
        a, b = saved.get(key), wanted.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            found = _differs(a, b, f"{prefix}{key}.")
            if found:
                return found
        elif a != b:
            return f"{prefix}{key}={a!r} there, {b!r} here"
    return None


def _clear(run_dir: Path) -> None:
    """A failed attempt's events, checkpoints and summary (an interrupted one's, before it
    was resumed and failed), so that the job starts again in its dir."""
    for stale in run_dir.glob("events.out.tfevents.*"):
        stale.unlink()
    shutil.rmtree(run_dir / "checkpoints", ignore_errors=True)
    (run_dir / "summary.json").unlink(missing_ok=True)


def prepare(run_dir: Path, config: Callable[[], dict[str, Any]]) -> str:
    """What to do with a job dir of a sweep run again: ``skip`` (finished), ``resume`` (killed
    after a checkpoint) or ``start`` (new, failed, or killed before its first checkpoint: the
    events and checkpoints of that attempt are removed). A dir that holds a run of another
    config (``config()``: this job's) is refused, and nothing in it is touched."""
    last = run_dir / "checkpoints" / "last.pt"
    if last.is_file():
        from ppo_cli.runs import load_checkpoint, run_config

        # the checkpoint's config as this version reads it (as a resume= does): the keys an
        # older version took without effect dropped, the schema's newer keys at their defaults
        found = _differs(run_config(load_checkpoint(last)).to_dict(), config())
        if found:
            raise ConfigError(f"{run_dir}: holds a run of another config ({found}); give "
                              "this sweep another hydra.sweep.dir")
    from ppo_cli.runs import is_finished

    status = read_status(run_dir) or {}
    if is_finished(run_dir):
        return "skip"
    if status.get("status") == "failed" or not last.is_file():
        _clear(run_dir)
        return "start"
    return "resume"


IN_USE = ".ppo_cli_in_use"  # in the sweep dir: the jobs another process was running


def run_job(run_dir: Path, overrides: list[str], config: Callable[[], dict[str, Any]],
            job: Callable[[str], dict[str, Any]], sweep_dir: Path | None = None) -> float:
    """Run one job of a sweep (``job(action)`` trains and returns the summary; ``config()``
    is the job's config as a dict); never raises for the job's own failure. A job dir that
    another process holds is left alone (its status.json is that process's): the refusal is
    recorded in ``sweep_dir``'s :data:`IN_USE` for :class:`SweepEnd`."""
    try:
        with RunLock(run_dir, "this sweep's job"):
            action = prepare(run_dir, config)
            if action == "skip":
                from ppo_cli.runs import read_summary

                log.info(f"ppo-train: {run_dir}: finished in an earlier run of this sweep; "
                         "skipped")
                summary = read_summary(run_dir)
                write_status(run_dir, status="finished", objective=objective(summary),
                             overrides=overrides)
                return objective(summary)
            # a job killed from here on is resumed by the next run of the sweep, not cleared
            # as the failed attempt this dir's status may still name
            write_status(run_dir, status="running", overrides=overrides)
            summary = job(action)
    except Interrupted as stop:  # the sweep stops here; running it again resumes this job
        write_status(run_dir, status="interrupted", signal=signal_name(stop.signum),
                     step=stop.step, overrides=overrides)
        raise
    except InUse as e:  # another process runs this job: its dir is left as it is
        print(f"ppo-train: error: {e}", file=sys.stderr)
        if sweep_dir is not None:
            import hashlib

            from ppo_cli.files import write_json

            name = hashlib.sha1(str(Path(run_dir).resolve()).encode()).hexdigest()[:16]
            write_json(Path(sweep_dir) / IN_USE / f"{name}.json",
                       stamped(status="refused", job=str(run_dir), error=str(e)))
        return math.nan
    except ConfigError as e:  # the dir holds another run: nothing of it is touched
        print(f"ppo-train: error: {e}", file=sys.stderr)  # the job goes on: no exit
        write_status(run_dir, status="refused", error=str(e), overrides=overrides)
        return math.nan
    except SystemExit as e:  # a one-line error already printed; exit code 2 or 1
        error = getattr(e, "message", None) or f"exit code {e.code}"
        write_status(run_dir, status="failed", error=error, overrides=overrides)
        return math.nan
    write_status(run_dir, status="finished", objective=objective(summary), overrides=overrides)
    return objective(summary)


def swept_keys(task: list[str], sweeper_params: list[str] | None = None) -> list[str]:
    """The keys a sweep sweeps: those of the task overrides whose value is a sweep (a comma
    list, ``range(...)``, ``choice(...)``, ``interval(...)``, ``glob(...)``), then the
    Optuna sweeper's ``hydra.sweeper.params``; Hydra's own keys left out."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parser = OverridesParser.create()
    keys = []
    for text in task:
        try:
            override = parser.parse_override(text)
        except Exception:  # Hydra refuses it before any job runs
            continue
        if override.is_sweep_override():
            keys.append(override.key_or_group)
    keys += [str(k) for k in sweeper_params or []]
    return [k for k in dict.fromkeys(keys) if not k.startswith("hydra")]


class SweepEnd(Callback):
    """At the end of a multirun: how many jobs finished and failed; exit code 1 if any
    failed (after every job ran). At its start, ``sweep.json`` in the sweep dir: the keys it
    sweeps (:func:`swept_keys`), which the loggers show first (TensorBoard's HParams tab)."""

    def on_multirun_start(self, config: Any, **kwargs: Any) -> None:
        from omegaconf import OmegaConf

        from ppo_cli.files import write_json
        from ppo_cli.loggers import SWEEP_FILE

        hydra = config.hydra
        # joblib's workers are this process's children, which a signal to this process alone
        # (kill, docker stop) misses: it passes its signals on to them. Not to other
        # launchers' children (Ray's daemons, submitit's jobs, which take their own signals)
        target = str(OmegaConf.select(hydra, "launcher._target_", default="")).lower()
        SWEEP.forward = "joblib" in target
        params = OmegaConf.select(hydra, "sweeper.params", default=None)
        keys = swept_keys(list(hydra.overrides.task),
                          list(params.keys()) if params is not None else [])
        write_json(Path(str(hydra.sweep.dir)) / SWEEP_FILE,
                   {"swept": keys, "overrides": list(hydra.overrides.task),
                    "started": time.strftime("%Y-%m-%dT%H:%M:%S")})

    def on_multirun_end(self, config: Any, **kwargs: Any) -> None:
        from ppo_cli.files import read_json
        from ppo_cli.loggers import SWEEP_FILE

        sweep_dir = Path(str(config.hydra.sweep.dir))
        started = str((read_json(sweep_dir / SWEEP_FILE) or {}).get("started", ""))
        command = os.environ.get(COMMAND_VAR)

        def ours(record: dict[str, Any]) -> bool:
            """Written by this command's jobs (not by another command's, before or beside it;
            a record without the mark, from a worker that had no such variable, by its
            time)."""
            if record.get("command") is not None and command is not None:
                return bool(record["command"] == command)
            return str(record.get("time", "")) >= started

        jobs = {p.parent.resolve(): s for p in sorted(sweep_dir.rglob(STATUS))
                if (s := read_status(p.parent)) is not None and ours(s)}
        # a job another process held: refused here, whatever that process wrote in its dir
        jobs.update({Path(s["job"]).resolve(): s for p in sorted((sweep_dir / IN_USE).glob("*"))
                     if (s := read_json(p)) is not None and ours(s)})
        statuses = sorted(jobs.items())
        sweep_dir = sweep_dir.resolve()
        failed = [(d, s) for d, s in statuses if s and s["status"] in ("failed", "refused")]
        # a job of this command still "running" at its end: its worker was killed
        stopped = [d for d, s in statuses if s and s["status"] in ("interrupted", "running")]
        done = len(statuses) - len(failed) - len(stopped)
        print(f"ppo-train: sweep {sweep_dir}: {done} jobs finished, {len(failed)} failed"
              + (f", {len(stopped)} interrupted or killed (run the sweep again to resume them)"
                 if stopped else "")
              + (f"; ppo-summary {sweep_dir} shows them" if failed else ""))
        for d, s in failed:
            print(f"ppo-train: failed job {d.relative_to(sweep_dir)}: {s['error']}",
                  file=sys.stderr)
        if failed or stopped:
            raise SystemExit(1)
