"""The Python API (ppo_cli.run) with a caller's logger and callback, and acting split from
learning (ppo-eval and video act through GroupPolicy, never a learner)."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pytest

import ppo_cli
from ppo_cli import checkpoint, eval_cli
from ppo_cli.callbacks import Callback, StopRequest
from ppo_cli.errors import ConfigError
from ppo_cli.learner import GroupLearner
from ppo_cli.runs import read_scalars
from tests.conftest import run_tool

TINY = ["total_timesteps=1024", "env.num_envs=4", "algo.num_steps=64", "eval.every=2",
        "eval.episodes=2", "eval.final_episodes=3", "eval.best_episodes=2",
        "checkpoint.every=2", "progress=false"]


class ListLogger:
    def __init__(self) -> None:
        self.scalars: dict[str, list[tuple[int, float]]] = {}
        self.texts: list[str] = []
        self.closed = False

    def log(self, metrics: Mapping[str, float], step: int) -> None:
        for tag, value in metrics.items():
            self.scalars.setdefault(tag, []).append((step, value))

    def text(self, name: str, text: str) -> None:
        self.texts.append(name)

    def close(self) -> None:
        self.closed = True


class Recorder(Callback):
    """Records every event; asks for a stop at iteration ``stop_at``."""

    def __init__(self, stop_at: int | None = None) -> None:
        self.events: list[tuple[str, int]] = []
        self.stop_at = stop_at
        self.summary: Mapping[str, Any] | None = None

    def on_start(self, run: Any) -> None:
        self.events.append(("start", run.global_step))

    def on_update(self, run: Any, learner: Any, stats: Mapping[str, float]) -> None:
        assert "policy_loss" in stats
        self.events.append(("update", run.iteration))

    def on_iteration_end(self, run: Any, metrics: Mapping[str, float]) -> bool:
        assert "perf/sps" in metrics
        self.events.append(("iteration", run.iteration))
        return run.iteration == self.stop_at

    def on_exception(self, run: Any, error: BaseException) -> None:
        self.events.append(("exception", run.iteration))

    def on_end(self, run: Any, summary: Mapping[str, Any]) -> None:
        self.events.append(("end", run.iteration))
        self.summary = summary


@pytest.mark.slow
def test_a_logger_and_a_callback_see_every_metric_and_event(tmp_path: Path) -> None:
    logger, rec = ListLogger(), Recorder()
    summary = ppo_cli.run(TINY, run_dir=tmp_path / "run", callbacks=[rec], loggers=[logger])
    assert summary == json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["total_timesteps"] == 1024
    # every scalar TensorBoard got, at the same steps and values
    board = read_scalars(tmp_path / "run")
    assert set(logger.scalars) == set(board)
    for tag, values in board.items():
        assert [s for s, _ in logger.scalars[tag]] == [s for s, _ in values], tag
        if tag != "perf/sps":
            assert [v for _, v in logger.scalars[tag]] == pytest.approx(
                [v for _, v in values]), tag
    assert logger.texts == ["hyperparameters"] and logger.closed
    assert rec.events == [("start", 0), *[(kind, i) for i in range(1, 5)
                                          for kind in ("update", "iteration")], ("end", 4)]
    assert rec.summary == summary


@pytest.mark.slow
def test_a_callbacks_stop_request_ends_the_run_with_last_pt(tmp_path: Path) -> None:
    rec = Recorder(stop_at=3)
    summary = ppo_cli.run([*TINY, "checkpoint.every=0"], run_dir=tmp_path / "run",
                          callbacks=[rec])
    assert rec.events[-2:] == [("iteration", 3), ("end", 3)]
    assert summary["status"] == "stopped" and summary["total_timesteps"] == 768
    last = checkpoint.load(tmp_path / "run" / "checkpoints" / "last.pt")
    assert last["iteration"] == 3 and last["global_step"] == 768
    assert summary["final_eval"]["episodes"] == 3  # the run still finishes: final evaluations
    # and it can be continued, here past its budget (values converted as on the command line)
    more = ppo_cli.run([f"resume={tmp_path / 'run'}", "total_timesteps=1.28e3"],
                       run_dir=tmp_path / "run")
    assert more["status"] == "completed" and more["total_timesteps"] == 1280


@pytest.mark.slow
def test_ctrl_c_in_the_api_stops_saves_and_raises_interrupted(tmp_path: Path) -> None:
    import os
    import signal

    from ppo_cli.interrupts import Interrupted

    class CtrlC(Callback):
        def on_iteration_end(self, run: Any, metrics: Mapping[str, float]) -> bool:
            if run.iteration == 2:
                os.kill(os.getpid(), signal.SIGINT)  # taken at the next env step
            return False

    before = signal.getsignal(signal.SIGINT)
    with pytest.raises(Interrupted) as stop:
        ppo_cli.run(TINY, run_dir=tmp_path / "run", callbacks=[CtrlC()])
    assert signal.getsignal(signal.SIGINT) is before  # the caller's handler again
    assert stop.value.step == 512 and stop.value.summary is not None
    assert stop.value.summary["status"] == "interrupted"
    assert checkpoint.load(tmp_path / "run" / "checkpoints" / "last.pt")["global_step"] == 512
    done = ppo_cli.run([f"resume={tmp_path / 'run'}"], run_dir=tmp_path / "run")
    assert done["status"] == "completed" and done["total_timesteps"] == 1024


@pytest.mark.slow
def test_a_stop_requested_from_outside_the_loop(tmp_path: Path) -> None:
    """A StopRequest asked while the first iteration runs (here from its update, as a signal
    handler would between two steps) stops the run at that iteration's end."""
    stop = StopRequest()

    class Ask(Callback):
        def on_update(self, run: Any, learner: Any, stats: Mapping[str, float]) -> None:
            stop.request("test")

    summary = ppo_cli.run(TINY, run_dir=tmp_path / "run", callbacks=[Ask(), stop])
    assert summary["status"] == "stopped" and summary["total_timesteps"] == 256
    assert checkpoint.load(tmp_path / "run" / "checkpoints" / "last.pt")["iteration"] == 1
    # a stop asked in a run that then failed is not carried into the next run
    stop.request("late")
    stop.on_exception(None, RuntimeError("the env broke"))  # type: ignore[arg-type]
    assert stop.reason is None


@pytest.mark.slow
def test_a_callback_may_leave_events_out(tmp_path: Path) -> None:
    """A plain object with only the events it needs (no Callback subclass)."""

    class Ends:
        seen: list[int] = []

        def on_iteration_end(self, run: Any, metrics: Mapping[str, float]) -> bool:
            self.seen.append(run.iteration)
            return False

    ends = Ends()
    ppo_cli.run([*TINY, "total_timesteps=512"], run_dir=tmp_path / "run", callbacks=[ends])
    assert ends.seen == [1, 2]


def test_an_exception_reaches_the_callbacks(tmp_path: Path) -> None:
    class Boom(Callback):
        def on_update(self, run: Any, learner: Any, stats: Mapping[str, float]) -> None:
            if run.iteration == 2:
                raise RuntimeError("boom")

    rec = Recorder()
    with pytest.raises(RuntimeError, match="boom"):
        ppo_cli.run(TINY, run_dir=tmp_path / "run", callbacks=[Boom(), rec])
    assert rec.events[-1] == ("exception", 2) and ("end", 2) not in rec.events


def test_bad_input_is_one_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="algo.lrr: unknown key; did you mean algo.lr"):
        ppo_cli.run(["algo.lrr=1e-3"], run_dir=tmp_path / "a")
    with pytest.raises(ConfigError, match="env='nope': unknown preset"):
        ppo_cli.run(["env=nope"], run_dir=tmp_path / "a")
    with pytest.raises(ConfigError, match="run_dir: required"):
        ppo_cli.run(TINY)
    # a search is a multirun of the command line's (it trained one plain run)
    with pytest.raises(ConfigError, match="hparams_search=cartpole_optuna: a search is a "
                                          "multirun, for the command line"):
        ppo_cli.run(["hparams_search=cartpole_optuna", *TINY], run_dir=tmp_path / "a")
    assert not (tmp_path / "a").exists()


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("api") / "run"
    ppo_cli.run(TINY, run_dir=run)
    return run


@pytest.mark.slow
def test_ppo_eval_and_video_act_through_the_policy_object(tiny_run: Path, monkeypatch,
                                                          capsys) -> None:
    """No learner (storage, optimizer) is built to evaluate or record a trained run."""

    def no_learner(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("ppo-eval built a GroupLearner")

    monkeypatch.setattr(GroupLearner, "__init__", no_learner)
    eval_cli.main([str(tiny_run), "checkpoint=last", "episodes=3", "video=true",
                   "video.episodes=1"])
    out = capsys.readouterr().out
    summary = json.loads((tiny_run / "summary.json").read_text())
    assert f"{summary['final_eval']['return_mean']:.2f}" in out
    (report,) = (tiny_run / "evals").glob("last_greedy_*.json")
    assert Path(json.loads(report.read_text())["video"]).is_file()


def test_the_api_under_torchrun_points_to_the_command(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("WORLD_SIZE", "2")
    with pytest.raises(ConfigError, match=r"^ppo_cli.run: started by torchrun among 2 "
                                          r"processes; a data-parallel run is launched with"):
        ppo_cli.run(["env=cartpole"], tmp_path / "run")
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_checkpoint_keep_leaves_the_newest_iteration_checkpoints_across_a_resume(
        tmp_path: Path) -> None:
    # 4 iterations, a checkpoint after each, the newest 2 kept; a resume to 6 iterations
    # keeps pruning what the first process wrote
    run = tmp_path / "run"
    ppo_cli.run([*TINY, "checkpoint.every=1", "checkpoint.keep=2"], run_dir=run)
    names = {p.name for p in (run / "checkpoints").iterdir()}
    assert names == {"last.pt", "best.pt", "iter_000003.pt", "iter_000004.pt"}
    ppo_cli.run([f"resume={run}", "total_timesteps=1536"], run_dir=run)
    names = {p.name for p in (run / "checkpoints").iterdir()}
    assert names == {"last.pt", "best.pt", "iter_000005.pt", "iter_000006.pt"}
    assert checkpoint.load(run / "checkpoints" / "iter_000006.pt")["iteration"] == 6


def test_pruning_orders_iteration_checkpoints_by_number(tmp_path: Path) -> None:
    from ppo_cli.callbacks import prune_iterations

    for name in ("iter_999999.pt", "iter_1000000.pt", "iter_000050.pt", "last.pt",
                 "iter_notes.pt"):
        (tmp_path / name).write_bytes(b"")
    prune_iterations(tmp_path, 1)
    assert {p.name for p in tmp_path.iterdir()} == {"iter_1000000.pt", "last.pt",
                                                    "iter_notes.pt"}


@pytest.mark.slow
def test_an_api_run_records_its_presets_and_overrides_as_the_command_does(tmp_path: Path
                                                                          ) -> None:
    """run.json of a run made with ppo_cli.run holds its presets and overrides, which
    ppo-plot and ppo-summary tell runs apart by: a CartPole and an Acrobot run are two
    configurations, not one."""
    from ppo_cli import runs

    ppo_cli.run(TINY, tmp_path / "cartpole")
    ppo_cli.run(["env=acrobot", *TINY], tmp_path / "acrobot")
    presets = [runs.read_presets(tmp_path / name) for name in ("cartpole", "acrobot")]
    assert [(p["env"], p["algo"]) for p in presets] == [("cartpole", "ppo"), ("acrobot", "ppo")]
    assert runs.read_overrides(tmp_path / "acrobot") == ["env=acrobot", *TINY]
    out = run_tool("ppo-plot", [str(tmp_path / "cartpole"), str(tmp_path / "acrobot"),
                                "--out", str(tmp_path / "fig")], tmp_path)
    assert out.returncode == 0, out.stderr
    table = (tmp_path / "fig.md").read_text()
    assert "env=cartpole" in table and "env=acrobot" in table, table
