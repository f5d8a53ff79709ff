"""One process per run dir.

A process that trains into a run dir (a new run, a resume, a sweep job) or that writes into
it (``ppo-eval``) holds ``<run dir>/.ppo_cli.lock`` for as long as it does: an exclusive
``flock`` on the file, which the kernel releases when the process ends, however it ends (a
``kill -9`` or a power cut leaves the file but not the lock, so a later resume goes ahead).
The file names its holder (host, pid, command, since when) for the refusal's one line.
"""

from __future__ import annotations

import fcntl
import json
import logging
import os
import socket
import sys
import time
from pathlib import Path
from typing import Any

from ppo_cli.errors import ConfigError
from ppo_cli.files import read_json

log = logging.getLogger(__name__)
LOCK = ".ppo_cli.lock"


def holder(run_dir: Path) -> dict[str, Any] | None:
    """Who holds ``run_dir``'s lock now (host, pid, command, since), or None where no live
    process does, or none can (a file system without flock, where :class:`RunLock` goes on
    without the lock)."""
    path = Path(run_dir) / LOCK
    if not path.is_file():
        return None
    try:
        fd = os.open(path, os.O_RDONLY)  # flock needs no write access to the file
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return read_json(path) or {}
        except OSError:  # no locks on this file system (ENOLCK): no process holds one
            return None
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def describe(info: dict[str, Any]) -> str:
    who = f"process {info.get('pid', '?')} on {info.get('host', '?')}"
    what = f" ({info['command']}, since {info['since']})" if info.get("command") else ""
    return who + what


class InUse(ConfigError):
    """The run dir is held by another live process (``info``: :func:`holder`'s record)."""

    def __init__(self, what: str, run_dir: Path, info: dict[str, Any]):
        super().__init__(f"{what}: {run_dir} is in use by {describe(info)}; wait for it to end "
                         "or stop it (Ctrl-C saves and stops it)")


class RunLock:
    """Hold ``run_dir``'s lock (a context manager); ConfigError naming the live process that
    holds it instead. ``what``: the key or command the refusal names (``resume=...``)."""

    def __init__(self, run_dir: Path, what: str | None = None):
        self.run_dir, self.what = Path(run_dir), what
        self.fd: int | None = None

    def __enter__(self) -> RunLock:
        self.run_dir.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.run_dir / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
        for attempt in range(11):  # another process's holder() probe holds it for an instant
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if attempt < 10:
                    time.sleep(0.1)
                    continue
                os.close(fd)
                raise InUse(self.what or str(self.run_dir), self.run_dir,
                            holder(self.run_dir) or {}) from None
            except OSError as e:  # a file system without flock (some NFS mounts)
                log.warning(f"ppo-train: cannot lock {self.run_dir} ({e.strerror}); going on "
                            "without the one-process-per-run-dir check")
                os.close(fd)
                return self
        command = " ".join([Path(sys.argv[0]).name, *sys.argv[1:]])[:300]
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps({"host": socket.gethostname(), "pid": os.getpid(),
                                 "command": command,
                                 "since": time.strftime("%Y-%m-%d %H:%M:%S")}).encode())
        self.fd = fd
        return self

    def __exit__(self, *exc: object) -> None:
        if self.fd is not None:
            fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = None


def check_free(run_dir: Path, what: str) -> None:
    """ConfigError where a live process holds ``run_dir`` (before anything is written)."""
    info = holder(run_dir)
    if info is not None:
        raise InUse(what, run_dir, info)
