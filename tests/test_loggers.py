"""The loggers beyond TensorBoard (CSV, Weights & Biases offline, MLflow's local store) and
TensorBoard's HParams tab, each read back with its own library's reader: every scalar
TensorBoard gets, at the same steps, in every backend; a resume goes on in the same CSV, W&B
run and MLflow run; a sweep's runs in the HParams tab with the swept keys first; and each
logger that cannot work refused in one line before a run dir exists."""

from __future__ import annotations

import csv
import json
import re
import socket
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pytest

import ppo_cli
from ppo_cli.callbacks import Callback
from ppo_cli.config import TrainConfig
from ppo_cli.errors import ConfigError
from ppo_cli.logger_backends import CSVLogger
from ppo_cli.loggers import (
    HPARAM_METRICS,
    SweepInfo,
    TensorBoardLogger,
    run_hparams,
    wandb_credentials,
)
from ppo_cli.runs import read_scalars
from tests.conftest import compose_cfg, run_cli

TINY = ["total_timesteps=1024", "env.num_envs=4", "algo.num_steps=64", "eval.every=2",
        "eval.episodes=2", "eval.final_episodes=3", "eval.best_episodes=2",
        "checkpoint.every=2", "progress=false"]
EVERY = "logger=[tensorboard,csv,wandb,mlflow]"


class StopAt(Callback):
    def __init__(self, iteration: int) -> None:
        self.iteration = iteration

    def on_iteration_end(self, run: Any, metrics: Mapping[str, float]) -> bool:
        return bool(run.iteration == self.iteration)


@pytest.fixture(scope="module")
def resumed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One run with every logger: stopped after 2 of its 4 iterations (final evaluations at
    env step 512), then resumed to the end."""
    run = tmp_path_factory.mktemp("loggers") / "run"
    with pytest.MonkeyPatch.context() as mp:
        for var in ("WANDB_CONFIG_DIR", "WANDB_CACHE_DIR", "WANDB_DATA_DIR"):
            mp.setenv(var, str(run.parent / "wandb_home"))
        first = ppo_cli.run([*TINY, EVERY], run_dir=run, callbacks=[StopAt(2)])
        assert first["status"] == "stopped" and first["total_timesteps"] == 512
        last = ppo_cli.run([f"resume={run}", "total_timesteps=1024"], run_dir=run)
        assert last["status"] == "completed" and last["total_timesteps"] == 1024
    return run


@pytest.fixture(scope="module")
def board(resumed: Path) -> dict[str, list[tuple[int, float]]]:
    """TensorBoard's scalars of the run (its own reader: what a resume superseded dropped)."""
    scalars = read_scalars(resumed)
    assert {"losses/policy_loss", "charts/episode_return_sum", "eval/episode_return_sum",
            "perf/sps", "eval/final_greedy_episode_return_sum"} <= set(scalars)
    assert [s for s, _ in scalars["losses/policy_loss"]] == [256, 512, 768, 1024]
    return scalars


def same_series(got: dict[str, list[tuple[int, float]]],
                board: dict[str, list[tuple[int, float]]]) -> None:
    """Every TensorBoard tag and no other, each at the same steps with the same values (the
    events hold float32)."""
    assert set(got) == set(board)
    for tag, values in board.items():
        assert [s for s, _ in got[tag]] == [s for s, _ in values], tag
        assert [v for _, v in got[tag]] == pytest.approx([v for _, v in values], rel=1e-6), tag


# -- CSV ---------------------------------------------------------------------------------------


def read_csv(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        rows = list(reader)
        return list(reader.fieldnames or []), rows


@pytest.mark.slow
def test_csv_has_every_tensorboard_scalar_at_its_steps(resumed: Path, board: Any) -> None:
    header, rows = read_csv(resumed / "progress.csv")
    assert header[0] == "step"
    steps = [int(r["step"]) for r in rows]
    assert steps == [256, 512, 768, 1024]  # one row per iteration, the resume appended
    got = {tag: [(int(r["step"]), float(r[tag])) for r in rows if r[tag] != ""]
           for tag in header[1:]}
    same_series(got, board)


def test_csv_resume_keeps_the_rows_up_to_its_step_and_merges_a_step(tmp_path: Path) -> None:
    """A run killed after its checkpoint at step 2 logged step 3; the resume from step 2 drops
    that row, adds to step 2's row and goes on; a new tag widens the header."""
    first = CSVLogger(tmp_path)
    first.log({"a": 1.0}, 1)
    first.log({"b": 2.0}, 1)  # the same step: the same row
    first.log({"a": 3.0}, 2)
    first.log({"a": 4.0, "c": 5.0}, 3)  # a new tag: the header grows
    first.close()
    header, rows = read_csv(tmp_path / "progress.csv")
    assert header == ["step", "a", "b", "c"]
    assert [(r["step"], r["a"], r["b"], r["c"]) for r in rows] == [
        ("1", "1.0", "2.0", ""), ("2", "3.0", "", ""), ("3", "4.0", "", "5.0")]
    again = CSVLogger(tmp_path, resumed_step=2)
    again.log({"b": 6.0}, 2)  # e.g. the final evaluation at the step the run resumed at
    again.log({"a": 7.0, "d": 8.0}, 3)
    again.close()
    header, rows = read_csv(tmp_path / "progress.csv")
    assert header == ["step", "a", "b", "c", "d"]
    assert [(r["step"], r["a"], r["b"], r["c"], r["d"]) for r in rows] == [
        ("1", "1.0", "2.0", "", ""), ("2", "3.0", "6.0", "", ""), ("3", "7.0", "", "", "8.0")]
    CSVLogger(tmp_path)  # a run started again in the dir: a file of its own
    assert not (tmp_path / "progress.csv").exists()


# -- MLflow ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def mlflow_client(resumed: Path) -> Any:
    import os

    os.environ.setdefault("MLFLOW_ALLOW_FILE_STORE", "true")
    from mlflow import MlflowClient

    return MlflowClient((resumed.parent / "mlruns").as_uri())  # the default: beside the run


@pytest.mark.slow
def test_mlflow_has_every_tensorboard_scalar_in_one_run(resumed: Path, board: Any,
                                                        mlflow_client: Any,
                                                        tmp_path: Path) -> None:
    experiment = mlflow_client.get_experiment_by_name("ppo_cli")
    runs = mlflow_client.search_runs([experiment.experiment_id])
    run_id = json.loads((resumed / "mlflow_run.json").read_text())["run_id"]
    assert [r.info.run_id for r in runs] == [run_id]  # the resume went on in the same run
    run = mlflow_client.get_run(run_id)
    assert run.info.status == "FINISHED" and run.info.run_name == "run"
    got = {}
    for tag in run.data.metrics:
        history = sorted(mlflow_client.get_metric_history(run_id, tag),
                         key=lambda m: (m.step, m.timestamp))
        got[tag] = [(m.step, m.value) for m in history]
    same_series(got, board)
    params = run.data.params
    assert (params["algo.lr"], params["env.id"], params["model.actor_hidden"],
            params["eval.target_return"]) == ("0.001", "CartPole-v1", "[64, 64]", "475.0")
    assert params["total_timesteps"] == "1024"  # as the run started it
    names = {a.path for a in mlflow_client.list_artifacts(run_id)}
    assert {"summary.json", "config.yaml", "hyperparameters.md"} <= names
    copy = Path(mlflow_client.download_artifacts(run_id, "summary.json", str(tmp_path)))
    assert json.loads(copy.read_text()) == json.loads((resumed / "summary.json").read_text())


# -- Weights & Biases --------------------------------------------------------------------------


def wandb_records(path: Path) -> list[Any]:
    """The records of a W&B transaction log (``.wandb``), read by wandb's own reader
    (``wandb leet inspect``, which prints each record in protobuf text form) into wandb's own
    ``Record`` messages."""
    from google.protobuf import text_format
    from wandb.proto import wandb_internal_pb2

    out = subprocess.run([sys.executable, "-m", "wandb", "leet", "inspect", str(path)],
                         capture_output=True, text=True, check=True, timeout=120).stdout
    blocks = re.split(r"^# record \d+: \w+\n", out, flags=re.M)[1:]
    assert blocks, out[:500]
    return [text_format.Parse(b, wandb_internal_pb2.Record()) for b in blocks]


def _key(item: Any) -> str:
    return "/".join(item.nested_key) or item.key


@pytest.mark.slow
def test_wandb_offline_has_every_tensorboard_scalar_in_one_run(resumed: Path,
                                                               board: Any) -> None:
    run_id = json.loads((resumed / "wandb_run.json").read_text())["id"]
    parts = sorted((resumed / "wandb").glob("offline-run-*"))
    assert len(parts) == 2 and all(p.name.endswith(f"-{run_id}") for p in parts)  # one run
    got: dict[str, list[tuple[int, float]]] = {}
    summary: dict[str, Any] = {}
    for part in parts:
        records = wandb_records(part / f"run-{run_id}.wandb")
        kinds = {r.WhichOneof("record_type") for r in records}
        assert {"run", "history", "exit"} <= kinds
        for r in records:
            kind = r.WhichOneof("record_type")
            if kind == "run":
                assert (r.run.run_id, r.run.project, r.run.display_name) == (
                    run_id, "ppo_cli", "run")
                config = {u.key: json.loads(u.value_json) for u in r.run.config.update}
                assert config["algo"]["lr"] == 0.001 and config["env"]["id"] == "CartPole-v1"
            elif kind == "history":
                row = {_key(i): json.loads(i.value_json) for i in r.history.item}
                for tag, value in row.items():
                    if not tag.startswith("_"):
                        got.setdefault(tag, []).append((row["_step"], value))
            elif kind == "summary":
                summary.update({_key(u): json.loads(u.value_json) for u in r.summary.update})
            elif kind == "exit":
                assert r.exit.exit_code == 0
    same_series(got, board)
    final = json.loads((resumed / "summary.json").read_text())
    assert summary["final_eval/return_mean"] == pytest.approx(final["final_eval"]["return_mean"])
    assert summary["final_eval_sampled/return_mean"] == pytest.approx(
        final["final_eval_sampled"]["return_mean"])
    assert summary["status"] == "completed" and summary["total_timesteps"] == 1024


# -- TensorBoard's HParams tab -----------------------------------------------------------------


def hparams_data(run_dir: Path) -> dict[str, Any]:
    """The run's HParams plugin data by tag (experiment, session start and end), parsed from
    its events with TensorBoard's own reader and protos."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    from tensorboard.plugins.hparams import metadata, plugin_data_pb2

    acc = EventAccumulator(str(run_dir))
    acc.Reload()
    content = acc.PluginTagToContent(metadata.PLUGIN_NAME)
    return {tag: plugin_data_pb2.HParamsPluginData.FromString(data)
            for tag, data in content.items()}


SWEEP = ["-m", "seed=0,1", "algo.lr=0.001,0.002", "total_timesteps=256", "env.num_envs=4",
         "algo.num_steps=64", "eval.every=1", "eval.episodes=2", "eval.best_episodes=2",
         "eval.final_episodes=2", "eval.num_envs=2", "checkpoint.every=0", "progress=false",
         "logger=[tensorboard,wandb,mlflow]"]


@pytest.mark.slow
def test_a_sweeps_runs_in_the_hparams_tab_swept_keys_first(tmp_path: Path) -> None:
    from omegaconf import OmegaConf
    from tensorboard.plugins.hparams import api_pb2, metadata
    from tensorboard.plugins.hparams.backend_context import _sort_and_reduce_to_hparams_limit

    sweep = tmp_path / "my_sweep"
    out = run_cli([*SWEEP, f"hydra.sweep.dir={sweep}"], cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert json.loads((sweep / "sweep.json").read_text())["swept"] == ["seed", "algo.lr"]
    jobs = sorted(p.parent for p in sweep.glob("*/summary.json"))
    assert len(jobs) == 4 and not any("logger" in j.name for j in jobs)  # not in dir names
    seen = set()
    for job in jobs:
        summary = json.loads((job / "summary.json").read_text())
        data = hparams_data(job)
        exp = data[metadata.EXPERIMENT_TAG].experiment
        names = [h.name for h in exp.hparam_infos]
        assert names[:2] == ["seed", "algo.lr"] and [h.differs for h in exp.hparam_infos][
            :3] == [True, True, False]
        assert "env.id" in names and not {"device", "progress", "logger", "wandb.mode"} & set(
            names)
        _sort_and_reduce_to_hparams_limit(exp)  # the tab's order: the differing keys first
        assert [h.name for h in exp.hparam_infos][:2] == ["algo.lr", "seed"]
        assert [m.name.tag for m in exp.metric_infos] == list(HPARAM_METRICS)
        hp = data[metadata.SESSION_START_INFO_TAG].session_start_info.hparams
        seed, lr = int(hp["seed"].number_value), hp["algo.lr"].number_value
        assert (seed, lr) == (summary["seed"],
                              OmegaConf.load(job / ".hydra" / "config.yaml").algo.lr)
        seen.add((seed, lr))
        assert hp["env.id"].string_value == "CartPole-v1"
        assert hp["algo.anneal_lr"].string_value in ("true", "false")
        end = data[metadata.SESSION_END_INFO_TAG].session_end_info
        assert end.status == api_pb2.STATUS_SUCCESS
        # the metrics' values: the last value of each tag in the run's own events
        last = {tag: values[-1][1] for tag, values in read_scalars(job).items()}
        assert last["eval/final_greedy_episode_return_sum"] == pytest.approx(
            summary["final_eval_greedy"]["return_mean"])
        assert last["eval/final_sampled_episode_return_sum"] == pytest.approx(
            summary["final_eval_sampled"]["return_mean"])
        assert last["eval/best_final_episode_return_sum"] == pytest.approx(
            summary["best_final_eval"]["return_mean"])
        assert last["perf/sps"] > 0
    assert seen == {(0, 0.001), (0, 0.002), (1, 0.001), (1, 0.002)}
    # the sweep's name groups its runs in W&B and names its MLflow experiment
    wandb_id = json.loads((jobs[0] / "wandb_run.json").read_text())["id"]
    (part,) = (jobs[0] / "wandb").glob("offline-run-*")
    (run,) = [r.run for r in wandb_records(part / f"run-{wandb_id}.wandb")
              if r.WhichOneof("record_type") == "run"]
    assert (run.run_group, run.display_name) == ("my_sweep", jobs[0].name)
    from mlflow import MlflowClient

    client = MlflowClient((sweep / "mlruns").as_uri())  # the default: in the sweep dir
    experiment = client.get_experiment_by_name("my_sweep")
    assert len(client.search_runs([experiment.experiment_id])) == 4
    from ppo_cli.summary_cli import job_dirs

    assert job_dirs(sweep) == jobs  # MLflow's copies of summary.json are not jobs


def test_hparams_of_a_run_stopped_on_a_signal_wait_for_its_resume(tmp_path: Path) -> None:
    from tensorboard.plugins.hparams import api_pb2, metadata

    logger = TensorBoardLogger(tmp_path, hparams=run_hparams(TrainConfig()))
    logger.log({"perf/sps": 123.0}, 256)
    logger.finish({"status": "interrupted", "total_timesteps": 256, "sps": 123.0})
    logger.close()
    with pytest.raises(KeyError, match="hparams"):  # TensorBoard keeps the first records:
        hparams_data(tmp_path)  # none yet
    logger = TensorBoardLogger(tmp_path, purge_step=257, hparams=run_hparams(TrainConfig()))
    logger.finish({"status": "completed", "total_timesteps": 512, "sps": 123.0})
    logger.close()
    data = hparams_data(tmp_path)
    exp = data[metadata.EXPERIMENT_TAG].experiment
    assert [m.name.tag for m in exp.metric_infos] == list(HPARAM_METRICS)
    assert not any(h.differs for h in exp.hparam_infos)  # a single run sweeps nothing
    assert data[metadata.SESSION_END_INFO_TAG].session_end_info.status == api_pb2.STATUS_SUCCESS
    assert set(read_scalars(tmp_path)) == {"perf/sps"}


def test_a_resume_in_the_same_second_supersedes_the_killed_runs_events(tmp_path: Path) -> None:
    # TensorBoard reads events files in name order (<second>.<host>.<pid>): the killed run's
    # file, renamed here to a pid that sorts after the resume's, opened in the same second
    killed = TensorBoardLogger(tmp_path)
    for step in (256, 512, 768):
        killed.log({"perf/sps": -1.0}, step)
    killed.close()
    (old,) = tmp_path.glob("events.out.tfevents.*")
    second, host = old.name.split(".")[3:5]
    old.rename(tmp_path / f"events.out.tfevents.{second}.{host}.99999999.0")
    resumed = TensorBoardLogger(tmp_path, purge_step=513)
    for step in (768, 1024):  # resumed from the checkpoint at 512
        resumed.log({"perf/sps": float(step)}, step)
    resumed.close()
    assert read_scalars(tmp_path)["perf/sps"] == [(256, -1.0), (512, -1.0), (768, 768.0),
                                                  (1024, 1024.0)]


def test_sweep_json_lists_the_swept_keys_and_the_sweepers_params(tmp_path: Path) -> None:
    from omegaconf import OmegaConf

    from ppo_cli.sweeps import SweepEnd

    config = OmegaConf.create({"hydra": {
        "sweep": {"dir": str(tmp_path)},
        "overrides": {"task": ["seed=0,1", "algo.lr=0.1", "env=cartpole,acrobot",
                               "algo.num_steps=range(64,256,64)", "logger=[tensorboard,csv]",
                               "hydra.launcher.n_jobs=2"]},
        "sweeper": {"params": {"algo.ent_coef": "interval(0, 0.01)"}}}})
    SweepEnd().on_multirun_start(config)
    data = json.loads((tmp_path / "sweep.json").read_text())
    assert data["swept"] == ["seed", "env", "algo.num_steps", "algo.ent_coef"]


def test_a_swept_group_is_an_hparam_of_its_own(tmp_path: Path) -> None:
    (tmp_path / "sweep.json").write_text(json.dumps({"swept": ["env", "algo.lr"]}))
    hp = run_hparams(TrainConfig(), SweepInfo(tmp_path, ("env=acrobot", "algo.lr=0.1")))
    assert list(hp.values)[:2] == ["env", "algo.lr"] and hp.swept == ("env", "algo.lr")
    assert hp.values["env"] == "acrobot" and hp.values["algo.lr"] == TrainConfig().algo.lr


# -- the command line --------------------------------------------------------------------------


def test_the_logger_list_on_the_command_line() -> None:
    cfg = compose_cfg(["logger=[tensorboard,csv]", "wandb.tags=[a,b]", "wandb.mode=online"])
    assert (cfg.logger, cfg.wandb.tags, cfg.wandb.mode) == (["tensorboard", "csv"],
                                                             ["a", "b"], "online")
    assert compose_cfg([]).logger == ["tensorboard"]


def refused(args: list[str], tmp_path: Path) -> str:
    """``ppo-train args``: exit code 2, one line, no run dir; returns the line."""
    run = tmp_path / "run"
    out = run_cli([*args, "total_timesteps=256", "env.num_envs=4", "algo.num_steps=64",
                   "progress=false", f"hydra.run.dir={run}"], cwd=tmp_path)
    lines = out.stderr.strip().splitlines()
    assert out.returncode == 2, out.stderr
    assert len(lines) == 1 and lines[0].startswith("ppo-train: error: "), out.stderr
    assert "Traceback" not in out.stdout + out.stderr
    assert not run.exists() and not (tmp_path / "outputs").exists()
    return lines[0].removeprefix("ppo-train: error: ")


def test_an_unknown_logger_is_refused(tmp_path: Path) -> None:
    line = refused(["logger=[tensorboard,tensorbord]"], tmp_path)
    assert line.startswith("logger: unknown logger 'tensorbord' (known: tensorboard, csv, "
                           "wandb, mlflow)"), line


@pytest.mark.parametrize("name,module,extra", [("wandb", "wandb", "wandb"),
                                               ("mlflow", "mlflow", "mlflow")])
def test_a_logger_whose_package_is_missing_names_the_extra(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, name: str, module: str,
        extra: str) -> None:
    monkeypatch.setitem(sys.modules, module, None)  # as if it were not installed
    line = refused([f"logger=[tensorboard,{name}]"], tmp_path)
    assert line.startswith(f"logger: {name} needs the package ") and line.endswith(
        f"pip install 'ppo_cli[{extra}]' (or leave {name} out of logger)"), line


def closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_an_unreachable_mlflow_server_is_refused(tmp_path: Path) -> None:
    uri = f"http://127.0.0.1:{closed_port()}"
    line = refused(["logger=[mlflow]", f"mlflow.tracking_uri={uri}"], tmp_path)
    assert line.startswith(f"mlflow.tracking_uri='{uri}': cannot reach 127.0.0.1:"), line
    assert "start the tracking server" in line
    with pytest.raises(ConfigError, match="cannot reach"):  # the Python API checks it too
        ppo_cli.run(["logger=[mlflow]", f"mlflow.tracking_uri={uri}"],
                    run_dir=tmp_path / "api_run")
    assert not (tmp_path / "api_run").exists()


def no_credentials(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    for var in ("WANDB_API_KEY", "WANDB_IDENTITY_TOKEN_FILE", "WANDB_BASE_URL"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("NETRC", str(tmp_path / "netrc"))


@pytest.mark.slow
def test_wandb_online_without_credentials_is_refused(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    no_credentials(monkeypatch, tmp_path)
    line = refused(["logger=[wandb]", "wandb.mode=online"], tmp_path)
    assert line.startswith("wandb.mode=online: no W&B credentials"), line
    assert "wandb login" in line and "WANDB_API_KEY" in line


def test_wandb_credentials_from_the_env_or_netrc(tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    no_credentials(monkeypatch, tmp_path)
    assert not wandb_credentials()
    (tmp_path / "netrc").write_text(f"machine api.wandb.ai\n  login user\n  password {'a' * 40}\n")
    assert wandb_credentials()
    monkeypatch.setenv("NETRC", str(tmp_path / "none"))
    monkeypatch.setenv("WANDB_API_KEY", "b" * 40)
    assert wandb_credentials()
