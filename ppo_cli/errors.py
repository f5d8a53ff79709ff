"""The exception types that ``ppo-train`` turns into one line."""

from __future__ import annotations

from pathlib import Path


class ConfigError(Exception):
    """A config value, env or checkpoint the run cannot use; the message names it.
    Printed as one line, exit code 2, before any training."""


class RunError(Exception):
    """A run that started and could not go on; the message says what and where.
    ``checkpoint`` is the last good checkpoint the run kept (None if it has none). Printed as
    one line, exit code 1; the traceback goes to the run dir's log."""

    def __init__(self, message: str, checkpoint: Path | None = None, resumable: bool = True):
        super().__init__(message)
        self.checkpoint = checkpoint
        self.resumable = resumable  # False: a resume would meet the same failure (a NaN loss)


class EnvError(RunError):
    """An env raised while the run was stepping it; the message names the env, the call and
    the env step."""


class RemoteError(Exception):
    """An exception raised in a worker process: its first line is the worker's exception
    (``TypeError: ...``), the lines after it the worker's traceback."""

    def __init__(self, message: str, remote_traceback: str):
        super().__init__(f"{message}\n\nTraceback in the worker process:\n{remote_traceback}")
