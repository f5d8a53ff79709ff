"""Logging of ``ppo-train``'s own messages (Hydra's job logging, set in ``configs/config.yaml``).

The console shows each message as it is, informational ones on stdout and errors on stderr,
one line each; the run dir's ``ppo_train.log`` gets them with times, and the full traceback of
an error that ended a run.
"""

from __future__ import annotations

import logging


class MessageOnly(logging.Formatter):
    """The message alone: no time, level or traceback (those go to the log file)."""

    def format(self, record: logging.LogRecord) -> str:
        return record.getMessage()


class BelowWarning(logging.Filter):
    """Lets through what is less than a warning (stdout); warnings and errors go to stderr."""

    def filter(self, record: logging.LogRecord) -> bool:
        return record.levelno < logging.WARNING
