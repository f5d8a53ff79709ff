"""Metrics out of a run: one small logger interface, and the backends that ``logger`` names.

A logger takes flat ``{tag: value}`` dicts at an env step, text (the hyperparameters), the
run's summary once at its end (``finish``, optional) and is closed at the end of the run.
:class:`Loggers` fans one call out to several: the run's own, which
:func:`ppo_cli.logger_backends.open_loggers` opens per ``cfg.logger`` (TensorBoard here; CSV,
Weights & Biases and MLflow there), and whatever a caller of :func:`ppo_cli.run` passes in. Every
backend gets the same tags: ``section/name``, or ``section/<group>/name`` for one of several
groups (:func:`tags` builds both). :func:`check_loggers` refuses, in one line before any
training, a logger that cannot work (its package missing, its server unreachable).
"""

from __future__ import annotations

import json
import os
import re
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from ppo_cli.errors import ConfigError

if TYPE_CHECKING:
    from ppo_cli.config import TrainConfig


class Logger(Protocol):
    def log(self, metrics: Mapping[str, float], step: int) -> None: ...

    def text(self, name: str, text: str) -> None: ...

    def close(self) -> None: ...

    # optional: ``finish(summary)``, called once with summary.json's contents before close


@dataclass(frozen=True)
class SweepInfo:
    """The sweep a run is a job of (None for a single run): its dir, and this job's
    overrides."""

    dir: Path
    overrides: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        """The sweep's name: its dir's (the W&B group and MLflow experiment of its jobs)."""
        return Path(self.dir).resolve().name

    def swept(self) -> list[str]:
        """The keys the sweep sweeps, as ``sweep.json`` in its dir lists them
        (:class:`ppo_cli.sweeps.SweepEnd` writes it); none where it has no such file."""
        from ppo_cli.files import read_json

        return [str(k) for k in (read_json(Path(self.dir) / SWEEP_FILE) or {}).get("swept", [])]

    def choices(self) -> dict[str, str]:
        """This job's overrides as ``{key: value}`` (``+`` and ``~`` dropped)."""
        out = {}
        for text in self.overrides:
            key, sep, value = text.partition("=")
            if sep:
                out[key.lstrip("+~")] = value
        return out


SWEEP_FILE = "sweep.json"
# the optional package behind each backend: (module, pip package, ppo_cli extra)
PACKAGES = {"wandb": ("wandb", "wandb", "wandb"), "mlflow": ("mlflow", "mlflow-skinny", "mlflow")}


# -- the checks before a run -------------------------------------------------------------------


def check_package(name: str) -> None:
    """ConfigError where the package behind logger ``name`` is not installed."""
    import importlib.util

    if name not in PACKAGES:
        return
    module, package, extra = PACKAGES[name]
    try:
        found = importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        found = False
    if not found:
        raise ConfigError(f"logger: {name} needs the package {package}, which is not "
                          f"installed; install the extra: pip install 'ppo_cli[{extra}]' (or "
                          f"leave {name} out of logger)")


def check_loggers(cfg: TrainConfig) -> None:
    """Refuse, in one line (:class:`ConfigError`), loggers that cannot work: an unknown name,
    a backend whose package is missing, an MLflow tracking server that does not answer, W&B
    online without credentials."""
    from ppo_cli.config import LOGGERS

    for name in cfg.logger:
        if name not in LOGGERS:
            raise ConfigError(f"logger: unknown logger {name!r} (known: {', '.join(LOGGERS)})")
        check_package(name)
    if "mlflow" in cfg.logger and cfg.mlflow.tracking_uri:
        check_tracking_server(cfg.mlflow.tracking_uri)
    if "wandb" in cfg.logger and cfg.wandb.mode == "online" and not wandb_credentials():
        raise ConfigError(
            "wandb.mode=online: no W&B credentials (WANDB_API_KEY is not set and the netrc "
            "file has no entry for the W&B host); run `wandb login` or set WANDB_API_KEY, or "
            "log offline (wandb.mode=offline) and upload later with `wandb sync`")


def check_tracking_server(uri: str, timeout: float = 3.0) -> None:
    """An http(s) tracking URI whose host does not take a connection within ``timeout``
    seconds: ConfigError. Other URIs (a file store, a database) are left to MLflow."""
    import socket
    from urllib.parse import urlsplit

    parts = urlsplit(uri)
    if parts.scheme not in ("http", "https"):
        return
    host = parts.hostname or "localhost"
    try:
        port = parts.port or (443 if parts.scheme == "https" else 80)
    except ValueError:
        raise ConfigError(f"mlflow.tracking_uri={uri!r}: not a valid URL (bad port)") from None
    try:
        socket.create_connection((host, port), timeout=timeout).close()
    except OSError as e:
        why = e.strerror or type(e).__name__
        if isinstance(e, TimeoutError | socket.timeout):
            why = f"no answer within {timeout:g} s"
        raise ConfigError(
            f"mlflow.tracking_uri={uri!r}: cannot reach {host}:{port} ({why}); start the "
            "tracking server, or give another mlflow.tracking_uri (leave it out for a local "
            "mlruns folder)") from None


def wandb_credentials() -> bool:
    """W&B has credentials for its host (WANDB_BASE_URL, else api.wandb.ai): WANDB_API_KEY or
    an identity token file, a ``wandb.login()`` in this process, else an entry in the netrc
    file (as ``wandb login`` writes it), read with wandb's own functions where it has them."""
    if os.environ.get("WANDB_API_KEY") or os.environ.get("WANDB_IDENTITY_TOKEN_FILE"):
        return True
    host = os.environ.get("WANDB_BASE_URL") or "https://api.wandb.ai"
    try:
        from wandb.sdk.lib import wbauth

        session = getattr(wbauth, "session_credentials", None)
        read = getattr(wbauth, "read_netrc_auth", None)
    except ImportError:
        session = read = None
    try:
        if session is not None and session(host=host) is not None:
            return True
    except Exception:  # wandb's internals differ: the netrc decides
        pass
    if read is not None:
        try:
            return read(host=host) is not None
        except Exception:  # an entry wandb cannot use
            return False
    import netrc
    from urllib.parse import urlsplit

    path = os.environ.get("NETRC") or os.path.expanduser("~/.netrc")
    try:
        entry = netrc.netrc(path).authenticators(urlsplit(host).hostname or host)
    except (OSError, netrc.NetrcParseError):
        return False
    return bool(entry and entry[2])


# -- what every backend shares -----------------------------------------------------------------


def tags(section: str, metrics: Mapping[str, float], group: str | None = None
         ) -> dict[str, float]:
    """``{name: value}`` -> ``{section/name: value}``, or ``{section/group/name: value}`` for
    one of several groups (``group`` None where the run has one group)."""
    prefix = f"{section}/{group}/" if group is not None else f"{section}/"
    return {prefix + name: float(value) for name, value in metrics.items()}


def flatten(data: Mapping[str, Any], sep: str = ".", prefix: str = "") -> dict[str, Any]:
    """Nested mappings as one level of ``a.b.c`` keys; an empty mapping stays a value."""
    out: dict[str, Any] = {}
    for key, value in data.items():
        name = f"{prefix}{sep}{key}" if prefix else str(key)
        if isinstance(value, Mapping) and value:
            out.update(flatten(value, sep, name))
        else:
            out[name] = value
    return out


def summary_scalars(summary: Mapping[str, Any]) -> dict[str, float | int | str | bool]:
    """The summary's scalars (numbers, strings, flags) as ``final_eval/return_mean`` keys;
    lists (the evaluation history, the agents) and nulls left out."""
    return {k: v for k, v in flatten(summary, "/").items()
            if isinstance(v, bool | int | float | str)}


# -- TensorBoard -------------------------------------------------------------------------------

# the final figures of a run in TensorBoard's HParams tab (the last value of each tag): the last
# policy greedy and sampled, best.pt's policy, env steps/s
HPARAM_METRICS = ("eval/final_greedy_episode_return_sum", "eval/final_sampled_episode_return_sum",
                  "eval/best_final_episode_return_sum", "perf/sps")


@dataclass(frozen=True)
class HParams:
    """A run's hyperparameters for TensorBoard's HParams tab: ``values`` in order (a sweep's
    swept keys first), ``swept`` the keys whose values differ between the sweep's runs."""

    values: dict[str, float | int | str]
    swept: tuple[str, ...] = ()


def _hparam_value(value: Any) -> float | int | str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float | str):
        return value
    if value is None:
        return "null"
    return json.dumps(value)


def run_hparams(cfg: TrainConfig, sweep: SweepInfo | None = None) -> HParams:
    """The run's config as dotted keys (the keys that do not define a run left out), the keys
    its sweep sweeps first; a swept config group (``env=cartpole,acrobot``) as its preset."""
    from ppo_cli.config import is_execution_key

    flat = flatten(cfg.to_dict())
    swept = sweep.swept() if sweep is not None else []
    choices = sweep.choices() if sweep is not None else {}
    values: dict[str, float | int | str] = {}
    for key in swept:
        if key in flat:
            values[key] = _hparam_value(flat[key])
        elif key in choices:  # a config group: its preset
            values[key] = _hparam_value(choices[key])
        else:  # a section (algo.groups=...) swept as a whole: its keys
            for k, v in flat.items():
                if k.startswith(key + "."):
                    values[k] = _hparam_value(v)
    first = tuple(values)
    for key, value in flat.items():
        if key not in values and not is_execution_key(key):
            values[key] = _hparam_value(value)
    return HParams(values, first)


def hparams_summaries(hparams: HParams) -> list[Any]:
    """TensorBoard's three HParams summaries (experiment, session start, session end) of a run
    that has ended: its hyperparameters and :data:`HPARAM_METRICS`. The swept keys are marked
    as the ones that differ (the tab lists them first)."""
    from tensorboard.plugins.hparams import api_pb2, plugin_data_pb2
    from torch.utils.tensorboard.summary import hparams as hparams_pb

    exp, start, end = hparams_pb(dict(hparams.values), dict.fromkeys(HPARAM_METRICS, 0.0))

    def edit(proto: Any, change: Any) -> None:
        meta = proto.value[0].metadata.plugin_data
        data = plugin_data_pb2.HParamsPluginData.FromString(meta.content)
        change(data)
        meta.content = data.SerializeToString()

    def mark_swept(data: Any) -> None:
        for info in data.experiment.hparam_infos:
            info.differs = info.name in hparams.swept
        data.experiment.time_created_secs = time.time()

    def status(data: Any) -> None:
        data.session_end_info.status = api_pb2.STATUS_SUCCESS
        data.session_end_info.end_time_secs = time.time()

    edit(exp, mark_swept)
    edit(end, status)
    return [exp, start, end]


_EVENTS_SECOND = re.compile(r"events\.out\.tfevents\.(\d+)\.")


def _wait_past_events(run_dir: Path) -> None:
    """Sleep until the clock's second is past that of every events file in ``run_dir``.

    TensorBoard reads a directory's events files in the order of their names,
    ``events.out.tfevents.<second>.<host>.<pid>...``: a resumed run's file opened in the same
    second as the killed run's would sort by pid, and may be read first, so that the killed
    run's events would supersede the resume's. At most a second's wait, and only on a resume.
    """
    seconds = [int(m.group(1)) for p in run_dir.glob("events.out.tfevents.*")
               if (m := _EVENTS_SECOND.match(p.name))]
    if not seconds:
        return
    while time.time() < max(seconds) + 1:
        time.sleep(0.02)


class TensorBoardLogger:
    """Scalars and text into the run dir's TensorBoard events, and at the end the run's
    hyperparameters and final figures for the HParams tab, in the same events (no sub-run).
    ``purge_step``: on a resume, the first env step this run writes again (events at and after
    it from the killed run are dropped by TensorBoard's reader)."""

    def __init__(self, run_dir: Path, purge_step: int | None = None,
                 hparams: HParams | None = None):
        from torch.utils.tensorboard import SummaryWriter

        if purge_step is not None:
            _wait_past_events(run_dir)
        self.writer = SummaryWriter(str(run_dir), purge_step=purge_step)
        self.hparams = hparams

    def log(self, metrics: Mapping[str, float], step: int) -> None:
        for tag, value in metrics.items():
            self.writer.add_scalar(tag, value, step)

    def text(self, name: str, text: str) -> None:
        self.writer.add_text(name, text)

    def finish(self, summary: Mapping[str, Any]) -> None:
        """The HParams records, once the run is done: TensorBoard keeps the first ones it
        reads for a run, so a run stopped on a signal writes them when its resume ends."""
        if self.hparams is None or summary.get("status") == "interrupted":
            return
        writer = self.writer.file_writer
        assert writer is not None
        step = int(summary.get("total_timesteps") or 0)
        for proto in hparams_summaries(self.hparams):
            writer.add_summary(proto, step)
        self.writer.flush()

    def close(self) -> None:
        self.writer.close()


class Loggers:
    """Several loggers as one. Metrics are held until :meth:`flush`, which the run calls at
    the end of each whole iteration: an iteration that a stop or an env failure cuts short
    logs nothing, so that a resume, which redoes it, logs each step once in every backend
    (MLflow and W&B cannot take a step back)."""

    def __init__(self, loggers: Sequence[Logger]):
        self.loggers = list(loggers)
        self.pending: list[tuple[dict[str, float], int]] = []

    def log(self, metrics: Mapping[str, float], step: int) -> None:
        if metrics:
            self.pending.append((dict(metrics), step))

    def flush(self) -> None:
        """Hand the metrics held so far to every logger."""
        pending, self.pending = self.pending, []
        for metrics, step in pending:
            for logger in self.loggers:
                logger.log(metrics, step)

    def text(self, name: str, text: str) -> None:
        for logger in self.loggers:
            logger.text(name, text)

    def finish(self, summary: Mapping[str, Any]) -> None:
        """The run's summary (summary.json), for loggers that keep one (``finish`` is
        optional); the metrics held are flushed first (a run's last ones, its final
        evaluations)."""
        if summary.get("status") == "interrupted":
            self.pending = []  # the iteration the stop cut short: its resume redoes it
        else:
            self.flush()
        for logger in self.loggers:
            finish = getattr(logger, "finish", None)
            if finish is not None:
                finish(summary)

    def close(self) -> None:
        """Close every logger, each even where another fails (:func:`close_all`)."""
        close_all(self.loggers)


def close_all(parts: Sequence[Any]) -> None:
    """``close()`` each part, even where another fails; the first failure is raised after
    all are closed."""
    errors = []
    for part in parts:
        try:
            part.close()
        except Exception as e:
            errors.append(e)
    if errors:
        raise errors[0]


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
