"""What produced a run: ``<run dir>/run.json``, one entry per process that trained it.

    start(run_dir, device="cpu", threads=4)    # when the process begins training
    end(run_dir, "finished")                   # or "interrupted", "failed", "stopped"

``run.json`` holds the run's status and error line (its newest attempt's), the presets and
the command-line overrides that composed the run, and ``attempts``: per process the versions
(ppo_cli, Python, torch, the env packages), the command line, host, pid, start and end time,
device, torch threads and the git commit (and whether the checkout was dirty) of the working
directory. A resume appends an attempt; the presets and overrides stay those of the run's
first process (a resume's own overrides are in its attempt). Read it with
:func:`ppo_cli.runs.read_record`.

Nothing here fails a run for what it cannot learn (no git, no Hydra, a package missing); a
missing or torn ``run.json`` at the end is a warning.
"""

from __future__ import annotations

import importlib.metadata
import logging
import os
import platform
import socket
import subprocess
import sys
from collections.abc import Mapping, Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

from ppo_cli import runs
from ppo_cli.files import write_json

log = logging.getLogger(__name__)

RECORD = runs.RECORD
STATUSES = ("finished", "interrupted", "failed", "stopped")
RUNNING = "running"
# the packages whose versions an attempt records beside ppo_cli, Python and torch
PACKAGES = ("torch", "gymnasium", "pettingzoo", "mpe2", "vmas")
GIT_TIMEOUT_S = 5.0


def start(run_dir: Path, *, device: str, threads: int,
          presets: Mapping[str, str | None] | None = None,
          overrides: Sequence[str] | None = None, command: Sequence[str] | None = None,
          ranks: int = 1, resumed: bool | None = None) -> None:
    """Record this process's part of the run in ``<run_dir>/run.json`` (written atomically):
    a new attempt with status ``running``, appended to the attempts already there.

    ``presets`` (``{"env": "cartpole", "algo": "ppo", ...}``) and ``overrides`` default to the
    Hydra job's (``hydra.runtime.choices``, ``hydra.overrides.task``) where this process runs
    a Hydra job in ``run_dir``, else null; ``command`` defaults to this process's command line.
    A resume (an override ``resume=...``) never changes the run's presets and overrides; a new
    start does (a run in the dir of one that failed before its first checkpoint).
    ``ranks``: the processes of a data-parallel run (``torchrun``; this is the main one).
    ``resumed``: whether this process continues the run from its checkpoint, or starts it
    (again: a sweep's failed job) from its first env step; None where not known.
    """
    run_dir = Path(run_dir)
    hydra_presets, hydra_overrides = _hydra_job(run_dir)
    groups: dict[str, str | None] | None = hydra_presets if presets is None else dict(presets)
    task = hydra_overrides if overrides is None else list(overrides)
    if command is None:
        command = [Path(sys.argv[0]).name, *sys.argv[1:]]
    attempt = {
        "status": RUNNING,
        "error": None,
        "started": _now(),
        "ended": None,
        "command": list(command),
        "overrides": task,
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "device": device,
        "torch_threads": threads,
        "ranks": ranks,
        "resumed": resumed,
        "versions": versions(),
        "git": git_state(),
    }
    record = runs.read_record(run_dir)
    if record is None:
        if (run_dir / RECORD).exists():
            log.warning(f"{run_dir / RECORD}: unreadable; starting a new record (the earlier "
                        "attempts are lost)")
        record = {"status": RUNNING, "error": None, "presets": None, "overrides": None,
                  "attempts": []}
    for earlier in record["attempts"]:
        if isinstance(earlier, dict) and earlier.get("status") == RUNNING:
            # its process ended without end(): killed, or the machine went down
            earlier["status"] = "interrupted"
            earlier["error"] = (earlier.get("error")
                                or "the process ended without recording its end (killed?)")
    if not _is_resume(task) and resumed is not True:  # a new run (in the dir of one that
        # failed before it saved, or a sweep's job started again): its presets and overrides
        # are the run's; a sweep's rerun resuming a killed job keeps the run's
        if groups is not None or record.get("presets") is None:
            record["presets"] = groups
        if task is not None or record.get("overrides") is None:
            record["overrides"] = task
    record["attempts"].append(attempt)
    record["status"], record["error"] = RUNNING, None
    write_json(run_dir / RECORD, record)


def end(run_dir: Path, status: str, error: str | None = None) -> None:
    """The newest attempt's end: its end time, ``status`` (one of :data:`STATUSES`) and error
    line (the first line of ``error``), and the run's status and error. A missing or
    unreadable ``run.json`` is a warning, never an error."""
    if status not in STATUSES:
        raise ValueError(f"status={status!r}: one of {', '.join(STATUSES)}")
    run_dir = Path(run_dir)
    path = run_dir / RECORD
    record = runs.read_record(run_dir)
    if record is None or not record["attempts"] or not isinstance(record["attempts"][-1], dict):
        why = ("no attempt to end" if record else "unreadable" if path.exists() else "missing")
        log.warning(f"{path}: {why}; the run's end ({status}) is not recorded there")
        return
    line = error.strip().splitlines()[0] if error and error.strip() else None
    attempt = record["attempts"][-1]
    attempt["ended"], attempt["status"], attempt["error"] = _now(), status, line
    record["status"], record["error"] = status, line
    try:
        write_json(path, record)
    except OSError as e:
        log.warning(f"{path}: could not record the run's end ({status}): {e}")


def versions() -> dict[str, str | None]:
    """ppo_cli's, Python's and the installed packages' versions (null where not installed);
    read from the packages' metadata, without importing them."""
    import ppo_cli

    out: dict[str, str | None] = {"ppo_cli": ppo_cli.__version__,
                                  "python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    return out


def git_state(cwd: str | None = None) -> dict[str, Any]:
    """``{"commit": ..., "dirty": ...}`` of the git checkout holding ``cwd`` (default: the
    working directory); both null where there is no git, no checkout or no commit, ``dirty``
    null where ``git status`` did not answer in time."""
    cwd = os.getcwd() if cwd is None else cwd
    head = _git(["rev-parse", "HEAD"], cwd)
    if head is None:
        return {"commit": None, "dirty": None}
    status = _git(["status", "--porcelain", "--untracked-files=no"], cwd)
    return {"commit": head.strip() or None,
            "dirty": None if status is None else bool(status.strip())}


def _git(args: list[str], cwd: str) -> str | None:
    """``git args`` in ``cwd``: its output, or None where it failed, timed out or git is
    missing. It takes no lock (``GIT_OPTIONAL_LOCKS=0``): a run never blocks a commit."""
    try:
        p = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True,
                           timeout=GIT_TIMEOUT_S, stdin=subprocess.DEVNULL,
                           env={**os.environ, "GIT_OPTIONAL_LOCKS": "0"})
    except (OSError, subprocess.SubprocessError, ValueError):
        return None
    return p.stdout if p.returncode == 0 else None


def preset_choices(choices: Any) -> dict[str, str | None]:
    """Hydra's ``hydra.runtime.choices`` (as a container) -> the preset of each of the run's
    config groups, Hydra's own ``hydra/`` groups left out."""
    return {str(k): None if v is None else str(v)
            for k, v in (choices if isinstance(choices, dict) else {}).items()
            if not str(k).startswith("hydra/")}


def _hydra_job(run_dir: Path) -> tuple[dict[str, str | None] | None, list[str] | None]:
    """The presets and task overrides of the Hydra job whose output dir is ``run_dir``;
    (None, None) without one (a run from the Python API, or a Hydra job long finished)."""
    try:
        from hydra.core.hydra_config import HydraConfig
        from omegaconf import OmegaConf

        if not HydraConfig.initialized():
            return None, None
        hc = HydraConfig.get()
        if Path(hc.runtime.output_dir).resolve() != run_dir.resolve():
            return None, None
        presets = preset_choices(OmegaConf.to_container(hc.runtime.choices))
        return presets, [str(o) for o in hc.overrides.task]
    except Exception as e:  # never fail a run for its record
        log.debug(f"no Hydra job to read the presets from: {e}")
        return None, None


def _is_resume(overrides: list[str] | None) -> bool:
    for o in overrides or []:
        key, _, value = o.lstrip("+~").partition("=")
        if key == "resume" and value.strip("'\"") not in ("", "null"):
            return True
    return False


def _now() -> str:
    return datetime.now().astimezone().isoformat(timespec="seconds")
