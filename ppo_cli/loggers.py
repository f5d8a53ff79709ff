"""Metrics out of a run: one small logger interface, TensorBoard its backend for now.

A logger takes flat ``{tag: value}`` dicts at an env step, text (the hyperparameters), and is
closed at the end of the run. :class:`Loggers` fans one call out to several (the run's
TensorBoard writer and whatever a caller of :func:`ppo_cli.run` passes in). Tags are
``section/name``, or ``section/<group>/name`` for one of several groups: :func:`tags` builds
both.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol


class Logger(Protocol):
    def log(self, metrics: Mapping[str, float], step: int) -> None: ...

    def text(self, name: str, text: str) -> None: ...

    def close(self) -> None: ...


def tags(section: str, metrics: Mapping[str, float], group: str | None = None
         ) -> dict[str, float]:
    """``{name: value}`` -> ``{section/name: value}``, or ``{section/group/name: value}`` for
    one of several groups (``group`` None where the run has one group)."""
    prefix = f"{section}/{group}/" if group is not None else f"{section}/"
    return {prefix + name: float(value) for name, value in metrics.items()}


class TensorBoardLogger:
    """Scalars and text into the run dir's TensorBoard events. ``purge_step``: on a resume,
    the first env step this run writes again (events at and after it from the killed run are
    dropped by TensorBoard's reader)."""

    def __init__(self, run_dir: Path, purge_step: int | None = None):
        from torch.utils.tensorboard import SummaryWriter

        self.writer = SummaryWriter(str(run_dir), purge_step=purge_step)

    def log(self, metrics: Mapping[str, float], step: int) -> None:
        for tag, value in metrics.items():
            self.writer.add_scalar(tag, value, step)

    def text(self, name: str, text: str) -> None:
        self.writer.add_text(name, text)

    def close(self) -> None:
        self.writer.close()


class Loggers:
    """Several loggers as one."""

    def __init__(self, loggers: Sequence[Logger]):
        self.loggers = list(loggers)

    def log(self, metrics: Mapping[str, float], step: int) -> None:
        if metrics:
            for logger in self.loggers:
                logger.log(metrics, step)

    def text(self, name: str, text: str) -> None:
        for logger in self.loggers:
            logger.text(name, text)

    def close(self) -> None:
        for logger in self.loggers:
            logger.close()


def hparams_markdown(config: dict[str, Any]) -> str:
    """A run's config as a Markdown table of dotted keys (TensorBoard's text tab)."""
    rows = ["|key|value|", "|-|-|"]

    def walk(prefix: str, value: Any) -> None:
        if isinstance(value, dict):
            for k, v in value.items():
                walk(f"{prefix}.{k}" if prefix else k, v)
        else:
            rows.append(f"|{prefix}|{value}|")

    walk("", config)
    return "\n".join(rows)
