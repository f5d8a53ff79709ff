"""run.json: what produced a run, one attempt per process (ppo_cli.provenance)."""

from __future__ import annotations

import importlib.metadata
import json
import logging
import os
import shutil
import subprocess
import sys
from datetime import datetime
from pathlib import Path

import pytest

import ppo_cli
from ppo_cli import provenance, runs

needs_git = pytest.mark.skipif(shutil.which("git") is None, reason="no git")


def record(run_dir: Path) -> dict:
    return json.loads((run_dir / "run.json").read_text())


def git(repo: Path, *args: str) -> str:
    env = {**os.environ, "GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@t",
           "GIT_COMMITTER_NAME": "t", "GIT_COMMITTER_EMAIL": "t@t"}
    return subprocess.run(["git", *args], cwd=repo, check=True, capture_output=True,
                          text=True, env=env).stdout.strip()


@pytest.fixture
def repo(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A git checkout with one commit, as the working directory."""
    repo = tmp_path / "repo"
    repo.mkdir()
    git(repo, "init", "-q")
    (repo / "a.txt").write_text("a\n")
    git(repo, "add", "a.txt")
    git(repo, "commit", "-q", "-m", "one")
    monkeypatch.chdir(repo)
    return repo


def test_an_attempt_records_versions_command_host_and_device(tmp_path: Path) -> None:
    run = tmp_path / "run"
    provenance.start(run, device="cpu", threads=3, presets={"env": "cartpole", "algo": "ppo"},
                     overrides=["env=cartpole", "seed=2"], command=["ppo-train", "seed=2"])
    data = record(run)
    assert data["status"] == "running" and data["error"] is None
    assert data["presets"] == {"env": "cartpole", "algo": "ppo"}
    assert data["overrides"] == ["env=cartpole", "seed=2"]
    (a,) = data["attempts"]
    v = a["versions"]
    assert v["ppo_cli"] == ppo_cli.__version__
    assert v["python"] == ".".join(map(str, sys.version_info[:3]))
    assert v["torch"] == importlib.metadata.version("torch")
    for name in ("gymnasium", "pettingzoo", "mpe2", "vmas"):
        assert name in v
    assert v["gymnasium"] == importlib.metadata.version("gymnasium")
    assert a["command"] == ["ppo-train", "seed=2"]
    assert a["overrides"] == ["env=cartpole", "seed=2"]
    assert a["pid"] == os.getpid() and a["host"]
    assert a["device"] == "cpu" and a["torch_threads"] == 3
    assert a["status"] == "running" and a["ended"] is None and a["error"] is None
    started = datetime.fromisoformat(a["started"])
    assert started.tzinfo is not None  # ISO 8601 with the timezone
    assert abs((datetime.now().astimezone() - started).total_seconds()) < 60
    assert runs.read_record(run) == data


def test_defaults_the_command_line_and_no_hydra_job(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, "argv", ["/some/bin/ppo-train", "algo=a2c", "seed=1"])
    provenance.start(tmp_path, device="cuda:0", threads=1)
    data = record(tmp_path)
    assert data["attempts"][0]["command"] == ["ppo-train", "algo=a2c", "seed=1"]
    assert data["presets"] is None and data["overrides"] is None  # no Hydra job here


@pytest.fixture
def hydra_job(tmp_path: Path):
    """This process as the Hydra job of ``ppo-train algo=a2c seed=5`` in ``tmp_path/run``."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import open_dict

    from ppo_cli.cli import config_dir, register_schema

    GlobalHydra.instance().clear()
    register_schema()
    with initialize_config_dir(str(config_dir()), version_base=None):
        cfg = compose("config", overrides=["algo=a2c", "seed=5"], return_hydra_config=True)
    with open_dict(cfg):
        cfg.hydra.runtime.output_dir = str(tmp_path / "run")
    saved = HydraConfig.instance().cfg
    HydraConfig.instance().set_config(cfg)
    try:
        yield tmp_path / "run"
    finally:
        HydraConfig.instance().cfg = saved
        GlobalHydra.instance().clear()


def test_the_hydra_jobs_presets_and_overrides(hydra_job: Path, tmp_path: Path) -> None:
    provenance.start(hydra_job, device="cpu", threads=1)
    data = record(hydra_job)
    assert data["presets"] == {"env": "cartpole", "algo": "a2c", "model": "mlp",
                               "tuned": "a2c_cartpole", "experiment": None,
                               "hparams_search": None}  # Hydra's own groups left out
    assert data["overrides"] == data["attempts"][0]["overrides"] == ["algo=a2c", "seed=5"]
    assert runs.read_presets(hydra_job)["algo"] == "a2c"
    # a run in another dir (the Python API after a Hydra job) is not that job's
    provenance.start(tmp_path / "other", device="cpu", threads=1)
    assert record(tmp_path / "other")["presets"] is None
    # given ones win
    provenance.start(tmp_path / "given", device="cpu", threads=1, presets={"env": "simple"},
                     overrides=[])
    assert record(tmp_path / "given")["presets"] == {"env": "simple"}
    assert record(tmp_path / "given")["overrides"] == []


def test_an_env_package_not_installed_is_null(monkeypatch: pytest.MonkeyPatch) -> None:
    real = importlib.metadata.version

    def version(name: str) -> str:
        if name == "vmas":
            raise importlib.metadata.PackageNotFoundError(name)
        return real(name)

    monkeypatch.setattr(importlib.metadata, "version", version)
    v = provenance.versions()
    assert v["vmas"] is None and v["pettingzoo"] == real("pettingzoo")


@needs_git
def test_the_git_commit_of_the_working_directory(repo: Path, tmp_path: Path) -> None:
    provenance.start(tmp_path / "run", device="cpu", threads=1)
    g = record(tmp_path / "run")["attempts"][0]["git"]
    assert g == {"commit": git(repo, "rev-parse", "HEAD"), "dirty": False}


@needs_git
def test_a_changed_file_makes_the_checkout_dirty_an_untracked_one_not(repo: Path,
                                                                       tmp_path: Path) -> None:
    """As ``git describe --dirty``: changes to tracked files. Untracked ones (the runs' own
    ``outputs/`` among them, in every checkout that does not ignore it) do not count."""
    (repo / "a.txt").write_text("changed\n")
    assert provenance.git_state()["dirty"] is True
    git(repo, "checkout", "-q", "a.txt")
    assert provenance.git_state()["dirty"] is False
    (repo / "outputs").mkdir()
    (repo / "outputs" / "run.json").write_text("{}")
    assert provenance.git_state()["dirty"] is False
    git(repo, "add", "outputs")
    assert provenance.git_state()["dirty"] is True


def test_not_a_checkout_or_no_git_is_null(tmp_path: Path,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    outside = tmp_path / "plain"
    outside.mkdir()
    monkeypatch.chdir(outside)
    monkeypatch.setenv("GIT_CEILING_DIRECTORIES", str(tmp_path))  # no checkout above it
    assert provenance.git_state() == {"commit": None, "dirty": None}
    monkeypatch.setenv("PATH", str(tmp_path / "nowhere"))  # no git at all
    provenance.start(tmp_path / "run", device="cpu", threads=1)
    assert record(tmp_path / "run")["attempts"][0]["git"] == {"commit": None, "dirty": None}


def test_a_git_that_hangs_is_given_up(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def hang(*args, **kwargs):
        raise subprocess.TimeoutExpired(args[0], kwargs.get("timeout", 0))

    monkeypatch.setattr(subprocess, "run", hang)
    assert provenance.git_state(str(tmp_path)) == {"commit": None, "dirty": None}


def test_a_resume_appends_an_attempt_and_keeps_the_runs_presets(tmp_path: Path) -> None:
    run = tmp_path / "run"
    provenance.start(run, device="cpu", threads=2, presets={"env": "pendulum", "algo": "ppo"},
                     overrides=["env=pendulum", "seed=3"])
    provenance.end(run, "interrupted", "KeyboardInterrupt")
    first = record(run)["attempts"][0]
    # a resume's process composes the defaults: its presets are not the run's
    provenance.start(run, device="cuda", threads=4, presets={"env": "cartpole", "algo": "ppo"},
                     overrides=[f"resume='{run}'", "total_timesteps=9000"])
    data = record(run)
    assert len(data["attempts"]) == 2
    assert data["attempts"][0] == first  # the first attempt as it ended
    assert data["attempts"][1]["overrides"] == [f"resume='{run}'", "total_timesteps=9000"]
    assert data["attempts"][1]["device"] == "cuda"
    assert data["presets"] == {"env": "pendulum", "algo": "ppo"}
    assert data["overrides"] == ["env=pendulum", "seed=3"]
    assert data["status"] == "running" and data["error"] is None
    provenance.end(run, "finished")
    data = record(run)
    assert data["status"] == "finished" and data["error"] is None
    assert [a["status"] for a in data["attempts"]] == ["interrupted", "finished"]
    assert runs.read_presets(run) == {"env": "pendulum", "algo": "ppo"}
    assert runs.read_overrides(run) == ["env=pendulum", "seed=3"]


def test_a_resume_of_a_run_without_a_record_leaves_its_presets_to_hydras_files(
        tmp_path: Path) -> None:
    provenance.start(tmp_path, device="cpu", threads=1, presets={"env": "cartpole"},
                     overrides=[f"resume={tmp_path}"])
    data = record(tmp_path)
    assert data["presets"] is None and data["overrides"] is None
    assert data["attempts"][0]["overrides"] == [f"resume={tmp_path}"]
    provenance.start(tmp_path, device="cpu", threads=1, presets={"env": "simple"},
                     overrides=["resume=null", "env=simple"])  # not a resume
    assert record(tmp_path)["presets"] == {"env": "simple"}


def test_a_new_run_in_a_failed_runs_dir_records_its_own_presets(tmp_path: Path) -> None:
    """A run that failed before its first checkpoint leaves its dir free: the run started
    there next is named by its own presets and overrides (the tools label runs by them)."""
    provenance.start(tmp_path, device="cpu", threads=1, presets={"env": "cartpole"},
                     overrides=["algo.lr=1e38"])
    provenance.end(tmp_path, "failed", "losses/policy_loss is nan")
    provenance.start(tmp_path, device="cpu", threads=1, presets={"env": "cartpole"},
                     overrides=["algo.lr=0.002"])
    assert runs.read_overrides(tmp_path) == ["algo.lr=0.002"]
    assert [a["overrides"] for a in record(tmp_path)["attempts"]] == [["algo.lr=1e38"],
                                                                     ["algo.lr=0.002"]]
    # a sweep run again resumes the job (no resume= among its overrides): the run's stay
    provenance.start(tmp_path, device="cpu", threads=1, presets={"env": "cartpole"},
                     overrides=["algo.lr=0.002", "device=cpu"], resumed=True)
    assert runs.read_overrides(tmp_path) == ["algo.lr=0.002"]


def test_an_attempt_that_never_ended_is_marked_when_the_next_starts(tmp_path: Path) -> None:
    provenance.start(tmp_path, device="cpu", threads=1)  # then killed: no end()
    provenance.start(tmp_path, device="cpu", threads=1)
    first, second = record(tmp_path)["attempts"]
    assert first["status"] == "interrupted" and "killed" in first["error"]
    assert second["status"] == "running"


def test_end_sets_the_status_end_time_and_error_line(tmp_path: Path) -> None:
    provenance.start(tmp_path, device="cpu", threads=1)
    provenance.end(tmp_path, "failed", "RuntimeError: env step raised\n  Traceback ...\n")
    data = record(tmp_path)
    (a,) = data["attempts"]
    assert a["status"] == data["status"] == "failed"
    assert a["error"] == data["error"] == "RuntimeError: env step raised"
    assert datetime.fromisoformat(a["ended"]) >= datetime.fromisoformat(a["started"])
    with pytest.raises(ValueError, match="status='done'"):
        provenance.end(tmp_path, "done")
    assert record(tmp_path) == data


@pytest.mark.parametrize("content", [None, "{\"status\": \"runn", "[1, 2]", "\xff\xfe"])
def test_a_missing_or_corrupt_record_is_a_warning(tmp_path: Path, content: str | None,
                                                  caplog: pytest.LogCaptureFixture) -> None:
    if content is not None:
        (tmp_path / "run.json").write_bytes(content.encode("latin-1"))
    with caplog.at_level(logging.WARNING, logger="ppo_cli.provenance"):
        provenance.end(tmp_path, "finished")
    assert "run.json" in caplog.text
    assert runs.read_record(tmp_path) is None
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="ppo_cli.provenance"):
        provenance.start(tmp_path, device="cpu", threads=1)  # a new record over a torn one
    assert ("unreadable" in caplog.text) == (content is not None)
    assert len(record(tmp_path)["attempts"]) == 1


def test_the_record_is_written_atomically(tmp_path: Path,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    written = []
    monkeypatch.setattr(provenance, "write_json", lambda p, d: written.append(p))
    provenance.start(tmp_path, device="cpu", threads=1)
    assert written == [tmp_path / "run.json"]


def test_the_record_wins_over_hydras_files(tmp_path: Path) -> None:
    from omegaconf import OmegaConf

    hydra = tmp_path / ".hydra"
    hydra.mkdir()
    OmegaConf.save(OmegaConf.create({"hydra": {"runtime": {"choices": {
        "env": "pendulum", "algo": "ppo", "hydra/launcher": "basic"}}}}), hydra / "hydra.yaml")
    OmegaConf.save(OmegaConf.create(["env=pendulum", "seed=1"]), hydra / "overrides.yaml")
    assert runs.read_presets(tmp_path) == {"env": "pendulum", "algo": "ppo"}
    assert runs.read_overrides(tmp_path) == ["env=pendulum", "seed=1"]
    provenance.start(tmp_path, device="cpu", threads=1)  # no Hydra job: nulls
    assert runs.read_presets(tmp_path) == {"env": "pendulum", "algo": "ppo"}
    assert runs.read_overrides(tmp_path) == ["env=pendulum", "seed=1"]
    data = record(tmp_path)
    data["presets"], data["overrides"] = {"env": "simple", "algo": "mappo"}, ["env=simple"]
    (tmp_path / "run.json").write_text(json.dumps(data))
    assert runs.read_presets(tmp_path) == {"env": "simple", "algo": "mappo"}
    assert runs.read_overrides(tmp_path) == ["env=simple"]
    assert runs.read_presets(tmp_path / "none") == {} and runs.read_overrides(tmp_path / "x") == []


def test_the_runs_clock_starts_at_its_last_start_from_the_first_env_step(tmp_path: Path) -> None:
    """A sweep's failed job started again: its events begin anew, so the run's clock
    (``runs.attempt_starts``, ppo-plot's ``--x time``) leaves the failed attempt out; a
    resume after it keeps both of the run's processes."""
    from datetime import datetime

    provenance.start(tmp_path, device="cpu", threads=1, resumed=False)
    provenance.end(tmp_path, "failed", "chain broke")
    provenance.start(tmp_path, device="cpu", threads=1, resumed=False)  # started again
    provenance.end(tmp_path, "interrupted", "SIGTERM")
    provenance.start(tmp_path, device="cpu", threads=1, resumed=True)
    started = [datetime.fromisoformat(a["started"]).timestamp()
               for a in record(tmp_path)["attempts"]]
    assert runs.attempt_starts(tmp_path) == started[1:]
    assert [a["resumed"] for a in record(tmp_path)["attempts"]] == [False, False, True]
