"""The loggers beyond TensorBoard: a CSV file, Weights & Biases and MLflow; and
:func:`open_loggers`, which opens a run's own loggers (these and TensorBoard) per
``cfg.logger``.

Each takes the same tags as TensorBoard at the same env steps (:mod:`ppo_cli.loggers`), and
each continues, on a resume, what the run logged before: the CSV keeps its rows up to the
step the run resumes from, W&B and MLflow log to the same run again (its id is kept in the run
dir: ``wandb_run.json``, ``mlflow_run.json``). The optional packages are imported when a
backend is opened, never before.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import logging
import os
import re
import secrets
import string
import time
from collections.abc import Mapping
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, Literal, cast

from ppo_cli.errors import ConfigError
from ppo_cli.files import atomic_write, read_json, write_json
from ppo_cli.loggers import (
    Logger,
    SweepInfo,
    TensorBoardLogger,
    check_loggers,
    flatten,
    run_hparams,
    summary_scalars,
)

if TYPE_CHECKING:
    from ppo_cli.config import TrainConfig

log = logging.getLogger(__name__)

# summary statuses of a run whose training ended as it should (not on a signal or an error)
ENDED = ("completed", "stopped")


# -- CSV ---------------------------------------------------------------------------------------


class CSVLogger:
    """``progress.csv`` in the run dir: a ``step`` column (the env step), then a column per
    tag in the order the tags first came; one row per env step at which anything was logged
    (an iteration's losses, charts, evaluation and final figures merged into one row), a
    blank where a tag has no value at that step.

    Every call leaves the file whole on disk: the step's row is written again in place as the
    step's metrics come in, and a tag seen for the first time rewrites the file (atomically)
    with the wider header, as Stable-Baselines3 does. A resumed run keeps the rows up to the
    step it resumes from and goes on below them."""

    FILE = "progress.csv"

    def __init__(self, run_dir: Path, resumed_step: int | None = None):
        self.path = Path(run_dir) / self.FILE
        self.fields = ["step"]
        self.step: int | None = None  # the step of the row being written
        self.row: dict[str, str] = {}
        self.row_at = 0  # the byte offset of that row in the file
        if resumed_step is None:
            self.path.unlink(missing_ok=True)  # a run started (again): a file of its own
            return
        header, rows = self._read(len_limit=None)
        kept = [r for r in rows if (step := _step_of(r)) is not None and step <= resumed_step]
        self.fields = header
        if kept:  # the resumed step's row goes on taking that step's metrics
            last = kept.pop()
            self.step = _step_of(last)
            self.row = {k: v for k, v in last.items() if k != "step" and v}
        self._rewrite(kept)

    def log(self, metrics: Mapping[str, float], step: int) -> None:
        if step != self.step:
            self.step, self.row = step, {}
            self.row_at = self.path.stat().st_size if self.path.is_file() else 0
        self.row.update({tag: repr(float(value)) for tag, value in metrics.items()})
        new = [tag for tag in metrics if tag not in self.fields]
        if new or not self.path.is_file():
            self.fields += new
            self._rewrite(self._read(len_limit=self.row_at)[1])
        else:
            with self.path.open("r+b") as f:
                f.seek(self.row_at)
                f.truncate()
                f.write(self._line([str(step), *(self.row.get(k, "") for k in self.fields[1:])]))

    def text(self, name: str, text: str) -> None:
        pass  # the hyperparameters are the run's config

    def close(self) -> None:
        pass  # every call has left the file whole

    @staticmethod
    def _line(values: list[str]) -> bytes:
        out = io.StringIO()
        csv.writer(out, lineterminator="\n").writerow(values)
        return out.getvalue().encode()

    def _read(self, len_limit: int | None) -> tuple[list[str], list[dict[str, str]]]:
        """The file's header and rows (of its first ``len_limit`` bytes)."""
        if not self.path.is_file():
            return ["step"], []
        data = self.path.read_bytes()
        text = (data if len_limit is None else data[:len_limit]).decode()
        reader = csv.DictReader(io.StringIO(text))
        rows = list(reader)
        header = list(reader.fieldnames or ["step"])
        return header, rows

    def _rewrite(self, rows: list[dict[str, str]]) -> None:
        """The header, ``rows`` (finished steps) and the current step's row, atomically."""
        done = self._line(self.fields) + b"".join(
            self._line([r.get(k) or "" for k in self.fields]) for r in rows)
        current = b"" if self.step is None else self._line(
            [str(self.step), *(self.row.get(k, "") for k in self.fields[1:])])
        def write(f: IO[Any]) -> None:
            f.write(done + current)

        atomic_write(self.path, write)
        self.row_at = len(done)


def _step_of(row: Mapping[str, str | None]) -> int | None:
    try:
        return int(float(row.get("step") or ""))
    except ValueError:
        return None


# -- Weights & Biases --------------------------------------------------------------------------


def _new_run_id() -> str:
    return "".join(secrets.choice(string.ascii_lowercase + string.digits) for _ in range(8))


class WandbLogger:
    """A W&B run in the run dir's ``wandb/`` folder: offline by default (nothing prompts, no
    network; ``wandb sync`` uploads it later), online with ``wandb.mode=online``. Metrics are
    logged at the env step (``step=``); the run's config is the run's config; at the end its
    summary holds the summary's scalars (``final_eval/return_mean``, ``sps``, ...). Its id is
    kept in ``wandb_run.json``: a resumed run logs to the same W&B run (online with
    ``resume="allow"``; offline as a second offline file of that id, which ``wandb sync``
    uploads after the first)."""

    ID_FILE = "wandb_run.json"

    def __init__(self, cfg: TrainConfig, run_dir: Path, resumed_step: int | None = None,
                 sweep: SweepInfo | None = None):
        w = cfg.wandb
        offline = w.mode == "offline"
        if offline:  # nothing of an offline run leaves the machine, crash reports included
            os.environ.setdefault("WANDB_ERROR_REPORTING", "false")
        import wandb

        run_dir = Path(run_dir)
        saved = read_json(run_dir / self.ID_FILE) if resumed_step is not None else None
        run_id = str(saved["id"]) if saved and saved.get("id") else _new_run_id()
        write_json(run_dir / self.ID_FILE, {"id": run_id, "project": w.project,
                                            "entity": w.entity, "mode": w.mode})
        settings = wandb.Settings(silent=True, console="off", x_disable_stats=offline,
                                  x_disable_machine_info=offline, save_code=False)
        self.run = wandb.init(
            project=w.project, entity=w.entity,
            group=w.group or (sweep.name if sweep is not None else None),
            tags=list(w.tags) or None, name=w.name or run_dir.name, config=cfg.to_dict(),
            dir=str(run_dir), id=run_id, mode=cast(Literal["online", "offline"], w.mode),
            resume=None if offline or resumed_step is None else "allow",
            reinit="create_new", settings=settings)
        self.offline = offline
        self.status: str | None = None

    def log(self, metrics: Mapping[str, float], step: int) -> None:
        self.run.log(dict(metrics), step=step)

    def text(self, name: str, text: str) -> None:
        pass  # the hyperparameters are the W&B run's config

    def finish(self, summary: Mapping[str, Any]) -> None:
        self.run.summary.update(summary_scalars(summary))
        self.status = summary.get("status")

    def close(self) -> None:
        here = Path(self.run.dir).parent  # <run dir>/wandb/offline-run-<time>-<id>
        parts = sorted(here.parent.glob(f"offline-run-*-{self.run.id}"))
        where = here.parent / f"offline-run-*-{self.run.id}" if len(parts) > 1 else here
        self.run.finish(exit_code=0 if self.status in ENDED else 1)
        if self.offline:  # a resumed run's parts are uploaded in order, as one W&B run
            log.info(f"ppo-train: W&B offline run {where}; upload it with: wandb sync {where}")


# -- MLflow ------------------------------------------------------------------------------------

PARAMS_PER_BATCH = 100  # MLflow's limits on one log_batch
METRICS_PER_BATCH = 1000


def tracking_uri(cfg: TrainConfig, run_dir: Path, sweep: SweepInfo | None = None) -> str:
    """``mlflow.tracking_uri``, else the file store ``mlruns`` in the run dir's parent dir (a
    sweep's dir for its jobs) as a ``file:`` URI."""
    if cfg.mlflow.tracking_uri:
        return cfg.mlflow.tracking_uri
    parent = Path(sweep.dir) if sweep is not None else Path(run_dir).parent
    return (parent.resolve() / "mlruns").as_uri()


def is_file_store(uri: str) -> bool:
    from urllib.parse import urlsplit

    scheme = urlsplit(uri).scheme
    return scheme in ("", "file") or len(scheme) == 1  # a path (a Windows drive letter)


def experiment_name(cfg: TrainConfig, sweep: SweepInfo | None) -> str:
    return cfg.mlflow.experiment or (sweep.name if sweep is not None else "ppo_cli")


def _param_value(value: Any, limit: int) -> str:
    text = value if isinstance(value, str) else json.dumps(value)
    return text[:limit]


class MlflowLogger:
    """An MLflow run (the ``mlflow`` extra: mlflow-skinny): the flattened config as params
    (``algo.lr``), each tag as a metric at the env step, and at the end summary.json and the
    config as artifacts; its id is kept in ``mlflow_run.json``, so that a resumed run logs to
    the same MLflow run. The local file store (the default) is MLflow's ``mlruns`` format,
    which MLflow 3 opens with ``MLFLOW_ALLOW_FILE_STORE=true`` (set here where unset)."""

    ID_FILE = "mlflow_run.json"

    def __init__(self, cfg: TrainConfig, run_dir: Path, resumed_step: int | None = None,
                 sweep: SweepInfo | None = None):
        run_dir = Path(run_dir)
        self.uri = tracking_uri(cfg, run_dir, sweep)
        if is_file_store(self.uri):
            os.environ.setdefault("MLFLOW_ALLOW_FILE_STORE", "true")
        from mlflow import MlflowClient
        from mlflow.exceptions import MlflowException

        self.client = MlflowClient(self.uri)
        self.config = cfg.to_dict()
        self.status: str | None = None
        saved = read_json(run_dir / self.ID_FILE) if resumed_step is not None else None
        self.run_id: str | None = None
        if saved and saved.get("run_id"):
            try:
                self.client.update_run(str(saved["run_id"]), status="RUNNING")
                self.run_id = str(saved["run_id"])
            except MlflowException:  # gone from this tracking store: a new MLflow run
                self.run_id = None
        if self.run_id is None:
            experiment = self._experiment(experiment_name(cfg, sweep))
            run = self.client.create_run(experiment, run_name=run_dir.name,
                                         tags={"ppo_cli.run_dir": str(run_dir.resolve())})
            self.run_id = run.info.run_id
            write_json(run_dir / self.ID_FILE, {"run_id": self.run_id,
                                                "experiment_id": experiment,
                                                "tracking_uri": self.uri})
            self._log_params()

    def _experiment(self, name: str) -> str:
        """The experiment's id, created where it does not exist (or restored where deleted);
        another job of the sweep may create it at the same time."""
        from mlflow.exceptions import MlflowException

        for _ in range(3):
            found = self.client.get_experiment_by_name(name)
            if found is not None:
                if found.lifecycle_stage == "deleted":
                    self.client.restore_experiment(found.experiment_id)
                return str(found.experiment_id)
            try:
                return str(self.client.create_experiment(name))
            except MlflowException:  # created by another job meanwhile
                time.sleep(0.1)
        raise RuntimeError(f"mlflow.experiment={name!r}: cannot create or find it")

    def _log_params(self) -> None:
        from mlflow.entities import Param

        try:
            from mlflow.utils.validation import MAX_PARAM_VAL_LENGTH as limit
        except ImportError:
            limit = 6000
        assert self.run_id is not None
        params = [Param(re.sub(r"[^\w\-. /]", "_", key), _param_value(value, limit))
                  for key, value in flatten(self.config).items()]
        for i in range(0, len(params), PARAMS_PER_BATCH):
            self.client.log_batch(self.run_id, params=params[i:i + PARAMS_PER_BATCH])

    def log(self, metrics: Mapping[str, float], step: int) -> None:
        from mlflow.entities import Metric

        assert self.run_id is not None
        now = int(time.time() * 1000)
        batch = [Metric(tag, float(value), now, step) for tag, value in metrics.items()]
        for i in range(0, len(batch), METRICS_PER_BATCH):
            self.client.log_batch(self.run_id, metrics=batch[i:i + METRICS_PER_BATCH])

    def text(self, name: str, text: str) -> None:
        assert self.run_id is not None
        self.client.log_text(self.run_id, text, f"{name}.md")

    def finish(self, summary: Mapping[str, Any]) -> None:
        assert self.run_id is not None
        self.status = summary.get("status")
        self.client.set_tag(self.run_id, "ppo_cli.status", str(self.status))
        self.client.log_dict(self.run_id, dict(summary), "summary.json")
        self.client.log_dict(self.run_id, self.config, "config.yaml")

    def close(self) -> None:
        assert self.run_id is not None
        status = ("FINISHED" if self.status in ENDED else
                  "KILLED" if self.status == "interrupted" else "FAILED")
        self.client.set_terminated(self.run_id, status)


# -- the run's own loggers ---------------------------------------------------------------------

def open_loggers(cfg: TrainConfig, run_dir: Path, *, resumed_step: int | None = None,
                 sweep: SweepInfo | None = None) -> list[Logger]:
    """The run's own loggers, per ``cfg.logger``; ``resumed_step``: the env step a resumed run
    continues from (each backend goes on with the run it logged to before). What
    :func:`check_loggers` refuses is a :class:`ConfigError` before anything is written (a
    sweep's jobs, which ppo-train does not check beforehand, fail so, one line each); a
    backend that fails to open closes those opened before it."""
    check_loggers(cfg)
    names = list(dict.fromkeys(cfg.logger))
    run_dir = Path(run_dir)
    opened: list[Logger] = []
    try:
        for name in names:
            if name == "tensorboard":
                opened.append(TensorBoardLogger(
                    run_dir, purge_step=resumed_step + 1 if resumed_step is not None else None,
                    hparams=run_hparams(cfg, sweep)))
            elif name == "csv":
                opened.append(CSVLogger(run_dir, resumed_step))
            elif name == "wandb":
                opened.append(WandbLogger(cfg, run_dir, resumed_step, sweep))
            elif name == "mlflow":
                opened.append(MlflowLogger(cfg, run_dir, resumed_step, sweep))
            else:  # config.validate refuses it first
                raise ConfigError(f"logger: unknown logger {name!r}")
    except BaseException:
        for logger in reversed(opened):
            with contextlib.suppress(Exception):  # the opening error is the one to see
                logger.close()
        raise
    return opened
