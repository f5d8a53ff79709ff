"""Sweeps: failed jobs isolated, a sweep run again, launchers (joblib, submitit, Ray), Optuna,
ppo-summary, and NaN losses."""

from __future__ import annotations

import importlib.util
import json
import math
import os
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

from ppo_cli.errors import ConfigError, RunError
from ppo_cli.train import train
from tests.conftest import REPO, ppo_train_cmd, run_cli, run_cli_process, run_tool, tiny_cartpole

TINY = ["total_timesteps=512", "env.num_envs=4", "algo.num_steps=64", "eval.every=0",
        "eval.final_episodes=2", "eval.num_envs=2", "checkpoint.every=1", "progress=false"]


def jobs(sweep: Path) -> dict[str, dict]:
    """Each job dir's status.json, by the job's override of algo.lr / seed."""
    return {d.name: json.loads((d / "status.json").read_text())
            for d in sorted(sweep.iterdir()) if (d / "status.json").is_file()}


@pytest.mark.slow
def test_a_failed_job_is_recorded_and_the_others_finish(tmp_path: Path) -> None:
    sweep = tmp_path / "sw"
    p = run_cli(["-m", "algo.lr=1e-3,-1,2e-3", *TINY, f"hydra.sweep.dir={sweep}"], tmp_path)
    assert p.returncode == 1  # after every job ran
    status = jobs(sweep)
    assert [s["status"] for s in status.values()] == ["finished", "failed", "finished"]
    failed = next(s for s in status.values() if s["status"] == "failed")
    assert failed["error"] == "algo.lr=-1.0: must be positive"
    assert "2 jobs finished, 1 failed" in p.stdout
    assert "ppo-train: failed job 1_algo.lr=-1.0" in p.stderr
    finished = [d for d, s in status.items() if s["status"] == "finished"]
    for d in finished:
        assert status[d]["objective"] == json.loads(
            (sweep / d / "summary.json").read_text())["final_eval"]["return_mean"]
    # ppo-summary: one row per job, the failure with its line
    s = run_tool("ppo-summary", [str(sweep)], tmp_path)
    assert s.returncode == 0, s.stderr
    rows = [r for r in (sweep / "summary.md").read_text().splitlines() if r.startswith("| 0_")
            or r.startswith("| 1_") or r.startswith("| 2_")]
    assert len(rows) == 3
    assert "| failed |" in rows[1] and "algo.lr=-1.0: must be positive" in rows[1]
    import csv

    with (sweep / "summary.csv").open() as f:
        table = list(csv.DictReader(f))
    assert [r["status"] for r in table] == ["finished", "failed", "finished"]
    assert float(table[0]["env_steps"]) == 512
    # a job killed mid-run (kill -9) has neither status.json nor summary.json, only the record
    # its training wrote at the start: it is a row still, unfinished
    last = sweep / finished[-1]
    (last / "status.json").unlink()
    (last / "summary.json").unlink()
    assert (last / "run.json").is_file()
    s = run_tool("ppo-summary", [str(sweep)], tmp_path)
    with (sweep / "summary.csv").open() as f:
        table = list(csv.DictReader(f))
    assert [r["status"] for r in table] == ["finished", "failed", "unfinished"]


@pytest.mark.slow
def test_an_env_that_raises_fails_its_job_only(tmp_path: Path) -> None:
    sweep = tmp_path / "sw"
    p = run_cli(["-m", "env=gym", "env.id=tests.envs_for_tests:FailingChainEnv",
                 "env.kwargs.fail_at=30,100000", "env.max_episode_steps=20", *TINY,
                 f"hydra.sweep.dir={sweep}"], tmp_path)
    assert p.returncode == 1
    status = list(jobs(sweep).values())
    assert [s["status"] for s in status] == ["failed", "finished"]
    assert "ValueError: chain broke at its step 30" in status[0]["error"]


@pytest.mark.slow
def test_an_interrupted_sweep_run_again_skips_finished_jobs_and_resumes_killed_ones(
        tmp_path: Path) -> None:
    sweep = tmp_path / "sw"
    args = ["-m", "seed=1,2,3,4", *TINY, f"hydra.sweep.dir={sweep}"]
    assert run_cli(args, tmp_path).returncode == 0
    done, mid, last, early = sorted(d for d in sweep.iterdir() if d.is_dir())
    kept = (done / "summary.json").stat().st_mtime_ns
    for d in (mid, last, early):
        (d / "summary.json").unlink()
        (d / "status.json").unlink()
    # mid: killed after iteration 1 of 2; last: in its final evaluation; early: before its
    # first checkpoint
    shutil.copy(mid / "checkpoints" / "iter_000001.pt", mid / "checkpoints" / "last.pt")
    shutil.rmtree(early / "checkpoints")
    p = run_cli(args, tmp_path)
    assert p.returncode == 0, p.stderr
    assert f"{done}: finished in an earlier run of this sweep; skipped" in p.stdout
    assert (done / "summary.json").stat().st_mtime_ns == kept
    assert "resuming at env step 256" in p.stdout  # mid
    assert "resuming at env step 512" in p.stdout  # last: only its final evaluation
    for d in (mid, last, early):
        assert json.loads((d / "summary.json").read_text())["total_timesteps"] == 512
        assert json.loads((d / "status.json").read_text())["status"] == "finished"
    assert p.stdout.count("final evaluation over") == 3


@pytest.mark.e2e
def test_two_sweeps_started_in_the_same_second_get_their_own_dirs(tmp_path: Path) -> None:
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "PYTHONPATH": str(REPO)}
    env.pop("PPO_CLI_SWEEP_ID", None)
    procs = [subprocess.Popen([*ppo_train_cmd(), "-m", "seed=1", *TINY], cwd=tmp_path,
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
             for _ in range(2)]
    for proc in procs:
        assert proc.wait(timeout=300) == 0
    sweeps = list((tmp_path / "outputs" / "multirun").glob("*/*"))
    assert len(sweeps) == 2 and sweeps[0].name != sweeps[1].name


def test_nan_loss_stops_the_run_naming_the_loss_and_keeps_the_last_checkpoint(
        tmp_path: Path) -> None:
    cfg = tiny_cartpole(**{"env.id": "tests.envs_for_tests:NaNRewardChainEnv",
                           "env.kwargs": {"nan_at": 200}, "env.max_episode_steps": 20,
                           "total_timesteps": 1024, "checkpoint.every": 1, "eval.every": 0})
    with pytest.raises(RunError) as e:
        train(cfg, tmp_path)
    # 4 copies x 64 steps per iteration: each copy's 200th step is in iteration 4
    assert str(e.value).startswith("losses/policy_loss is nan at iteration 4 (env step 1024)")
    assert e.value.checkpoint == tmp_path / "checkpoints" / "last.pt"
    import torch

    kept = torch.load(e.value.checkpoint, weights_only=False)
    assert kept["iteration"] == 3
    assert all(torch.isfinite(p).all() for p in kept["groups"]["agent"]["model"].values())


@pytest.mark.slow
def test_nan_loss_in_the_cli_is_one_line(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    p = run_cli(["env=gym", "env.id=tests.envs_for_tests:NaNRewardChainEnv",
                 "env.kwargs.nan_at=1", "env.max_episode_steps=20", *TINY,
                 f"hydra.run.dir={run_dir}"], tmp_path)
    assert p.returncode == 1
    (line,) = p.stderr.strip().splitlines()
    assert line.startswith("ppo-train: error: losses/policy_loss is nan at iteration 1 "
                           "(env step 256)")
    assert "resume=" not in line  # a resume would meet the same NaN


def test_a_missing_plugin_names_its_extra(monkeypatch) -> None:
    from ppo_cli import cli

    monkeypatch.setitem(cli.PLUGINS, ("hydra/launcher", "parallel"),
                        ("hydra_plugins.not_installed_launcher", "sweep"))
    with pytest.raises(ConfigError) as e:
        cli._check_plugins(["hydra/launcher=parallel"])
    assert str(e.value) == ("hydra/launcher=parallel: needs the Hydra plugin "
                            "not-installed-launcher, which is not installed; install the "
                            "extra: pip install 'ppo_cli[sweep]'")


def plugin(name: str) -> bool:
    try:
        return importlib.util.find_spec(f"hydra_plugins.{name}") is not None
    except ModuleNotFoundError:
        return False


def launcher_sweep(tmp_path: Path, launcher: list[str]) -> tuple[subprocess.CompletedProcess,
                                                                  Path]:
    sweep = tmp_path / "sw"
    p = run_cli_process(["-m", *launcher, "seed=1", "algo.lr=-1,1e-3", *TINY,
                 f"hydra.sweep.dir={sweep}"], tmp_path, timeout=600)
    return p, sweep


@pytest.mark.parametrize("launcher,module", [
    (["hydra/launcher=parallel", "hydra.launcher.n_jobs=2"], "hydra_joblib_launcher"),
    (["hydra/launcher=local"], "hydra_submitit_launcher"),
    (["hydra/launcher=ray_local", "hydra.launcher.ray.init.num_cpus=2",
      f"hydra.launcher.ray.init._temp_dir=/tmp/ppo_cli_ray_test_{os.getpid()}",
      "+hydra.launcher.ray.init.include_dashboard=false"],
     "hydra_ray_launcher"),
], ids=["joblib", "submitit_local", "ray_local"])
@pytest.mark.e2e
def test_launchers_run_every_job_and_isolate_failures(tmp_path: Path, launcher, module) -> None:
    if not plugin(module):
        pytest.skip(f"{module} not installed (the test extra installs it)")
    # Ray's temp dir is outside tmp_path (its socket paths must be short): removed after
    temp = [o.split("=", 1)[1] for o in launcher if "._temp_dir=" in o]
    try:
        p, sweep = launcher_sweep(tmp_path, launcher)
    finally:
        for d in temp:
            shutil.rmtree(d, ignore_errors=True)
    assert p.returncode == 1, p.stderr  # the lr=-1 job failed; the other one finished
    status = jobs(sweep)
    assert len(status) == 2
    assert sorted(s["status"] for s in status.values()) == ["failed", "finished"]
    for d, s in status.items():
        if s["status"] == "finished":
            summary = json.loads((sweep / d / "summary.json").read_text())
            assert summary["total_timesteps"] == 512 and "algo.lr=0.001" in d
        else:
            assert s["error"] == "algo.lr=-1.0: must be positive"


@pytest.mark.e2e
def test_optuna_search_returns_objectives_and_writes_the_best(tmp_path: Path) -> None:
    if not plugin("hydra_optuna_sweeper"):
        pytest.skip("hydra-optuna-sweeper not installed (the test extra installs it)")
    sweep = tmp_path / "opt"
    p = run_cli_process(["hparams_search=cartpole_optuna", "hydra.sweeper.n_trials=3", *TINY,
                 f"hydra.sweep.dir={sweep}"], tmp_path, timeout=600)
    assert p.returncode == 0, p.stderr
    best = yaml.safe_load((sweep / "optimization_results.yaml").read_text())
    assert set(best["best_params"]) == {"algo.lr", "algo.update_epochs", "algo.gae_lambda",
                                        "algo.ent_coef"}
    objectives = [s["objective"] for s in jobs(sweep).values()]
    assert len(objectives) == 3
    assert best["best_value"] == pytest.approx(max(objectives))
    assert 1e-4 <= best["best_params"]["algo.lr"] <= 3e-3


@pytest.mark.e2e
def test_a_failed_optuna_trial_is_recorded_and_the_search_goes_on(tmp_path: Path) -> None:
    """Every trial's env raises: each trial is a failed one in its status.json and in the
    study (not a NaN objective Optuna refuses, which ended the search at the first), and the
    search ends with Optuna's own line that no trial completed."""
    if not plugin("hydra_optuna_sweeper"):
        pytest.skip("hydra-optuna-sweeper not installed (the test extra installs it)")
    sweep = tmp_path / "opt"
    p = run_cli_process(["hparams_search=cartpole_optuna", "hydra.sweeper.n_trials=2",
                         "env=gym", "env.id=tests.envs_for_tests:FailingChainEnv",
                         "env.kwargs.fail_at=30", "env.max_episode_steps=20", *TINY,
                         f"hydra.sweep.dir={sweep}"], tmp_path, timeout=600)
    assert p.returncode != 0 and "No trials are completed yet" in p.stderr
    assert [s["status"] for s in jobs(sweep).values()] == ["failed", "failed"], p.stderr


def test_summary_bad_input(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    for d, needle in ((tmp_path / "empty", "no job dirs"), (tmp_path / "no", "not a directory")):
        p = run_tool("ppo-summary", [str(d)], tmp_path)
        assert p.returncode == 2 and needle in p.stderr and len(p.stderr.splitlines()) == 1


def test_sweep_presets_compose(tmp_path: Path) -> None:
    """The launcher presets name the settings the README documents."""
    from ppo_cli.cli import config_dir

    slurm = yaml.safe_load((config_dir() / "hydra" / "launcher" / "slurm.yaml").read_text())
    assert {"partition", "timeout_min", "cpus_per_task", "gpus_per_node", "mem_gb",
            "array_parallelism"} <= set(slurm)


@pytest.mark.slow
def test_a_rerun_with_another_config_is_refused_and_touches_nothing(tmp_path: Path) -> None:
    """The same job dir for another config (as an experiment's fixed s<seed> dirs give)."""
    sweep = tmp_path / "sw"
    fixed = [f"hydra.sweep.dir={sweep}", "hydra.sweep.subdir=s1"]
    assert run_cli(["-m", "seed=1", *TINY, *fixed], tmp_path).returncode == 0
    job = sweep / "s1"
    files = [p for p in job.rglob("*") if ".hydra" not in p.parts
             and p.name not in ("status.json", ".ppo_cli.lock")]
    before = {p: p.stat().st_mtime_ns for p in files}
    p = run_cli(["-m", "seed=1", *[a for a in TINY if not a.startswith("total_")],
                 "total_timesteps=768", *fixed], tmp_path)
    assert p.returncode == 1
    assert "holds a run of another config (total_timesteps=512 there, 768 here); give this " \
           "sweep another hydra.sweep.dir" in p.stderr
    assert {p: p.stat().st_mtime_ns for p in files} == before
    assert json.loads((job / "summary.json").read_text())["total_timesteps"] == 512
    assert json.loads((job / "status.json").read_text())["status"] == "refused"
    # ppo-summary: the run in the dir is not this job's; its figures are not counted as it
    s = run_tool("ppo-summary", [str(sweep)], tmp_path)
    assert "total_timesteps=768 | refused | - | - | - | - | - | - | /" in s.stdout, s.stdout
    assert "total_timesteps=768 | 1 | 0 | - | - |" in s.stdout, s.stdout
    # the sweep's own command again, with a key of how it runs (nested too): skipped, and its
    # status is the run's again
    p = run_cli(["-m", "seed=1", *TINY, *fixed, "algo.compile=true", "torch_threads=1"],
                tmp_path)
    assert p.returncode == 0 and "skipped" in p.stdout, p.stderr
    assert json.loads((job / "status.json").read_text())["status"] == "finished"


@pytest.mark.slow
def test_a_job_dir_in_use_is_refused_and_a_released_lock_taken_again(tmp_path: Path) -> None:
    from ppo_cli.locks import RunLock

    with RunLock(tmp_path):  # a second holder (flock: even in this process) is refused
        with pytest.raises(ConfigError, match=f"in use by process {os.getpid()}"):
            RunLock(tmp_path, "this sweep's job").__enter__()
    with RunLock(tmp_path):
        assert json.loads((tmp_path / ".ppo_cli.lock").read_text())["pid"] == os.getpid()
    # a sweep whose job another process holds: that job is refused, counted and named at the
    # end (it ended 0 jobs finished, 0 failed, exit 0), and its dir is left as it is
    sweep = tmp_path / "sw"
    (sweep / "s1").mkdir(parents=True)
    with RunLock(sweep / "s1"):
        p = run_cli(["-m", "seed=1", *TINY, f"hydra.sweep.dir={sweep}",
                     "hydra.sweep.subdir=s1"], tmp_path)
    assert p.returncode == 1 and "0 jobs finished, 1 failed" in p.stdout, (p.stdout, p.stderr)
    assert "failed job s1: " in p.stderr and "in use by process" in p.stderr
    assert not (sweep / "s1" / "status.json").exists()


LONG = ["algo.lr=0.00100000000000000002", "algo.ent_coef=0.00000000000000000001",
        "algo.vf_coef=0.50000000000000000001", "algo.gamma=0.99000000000000000001",
        "algo.gae_lambda=0.95000000000000000001", "algo.clip_coef=0.20000000000000000001",
        "algo.max_grad_norm=0.50000000000000000001", "algo.adam_eps=0.00001000000000000001",
        "eval.target_return=1000000000000000000000", "model.log_std_init=0.0000000000000001",
        "model.actor_hidden=[64,64]"]


def test_job_names_past_the_file_name_limit_are_numbers(tmp_path: Path) -> None:
    """A sweep whose jobs' override names would pass 255 bytes (many keys, long values)
    names its job dirs by number (Hydra would fail making the first one); a short sweep
    keeps the override names."""
    from ppo_cli.cli import longest_job_name, with_short_job_names

    short = ["-m", "seed=1,2", "algo.lr=1e-3,3e-4"]
    assert longest_job_name(short) == len("3_algo.lr=1e-3,seed=1")
    assert with_short_job_names(short) == short
    long = ["-m", "seed=1,2", *LONG]
    assert longest_job_name(long) > 255
    assert "hydra.sweep.subdir=${hydra.job.num}" in with_short_job_names(long)
    sweep = tmp_path / "sw"
    p = run_cli([*long, *TINY, f"hydra.sweep.dir={sweep}"], tmp_path)
    assert p.returncode == 0, p.stderr
    assert "job dirs are named by number" in p.stdout
    assert sorted(jobs(sweep)) == ["0", "1"]
    assert all(s["status"] == "finished" for s in jobs(sweep).values())


def test_a_job_run_again_after_a_failure_starts_clean_and_a_killed_attempt_resumes(
        tmp_path: Path) -> None:
    """A failed job (interrupted once, then failed) starts again: its old summary goes with
    its checkpoints, so the dir is not refused as holding a run. While a job trains its
    status says running, so that a kill then is resumed next time rather than cleared as
    the earlier failure."""
    from ppo_cli.sweeps import prepare, read_status, run_job, write_status

    job = tmp_path / "j"
    (job / "checkpoints").mkdir(parents=True)
    (job / "summary.json").write_text(json.dumps({"status": "interrupted"}))
    write_status(job, status="failed", error="chain broke")
    assert prepare(job, dict) == "start"
    assert not (job / "summary.json").exists() and not (job / "checkpoints").exists()

    write_status(job, status="failed", error="chain broke")
    seen = []

    def train(action: str) -> dict:
        seen.append((action, read_status(job)["status"]))
        return {"final_eval": {"return_mean": 1.5}}

    assert run_job(job, ["seed=1"], dict, train) == 1.5
    assert seen == [("start", "running")] and read_status(job)["status"] == "finished"


def test_the_sweeps_end_counts_this_commands_jobs_only(tmp_path: Path, capsys) -> None:
    from omegaconf import OmegaConf

    from ppo_cli.sweeps import SweepEnd, write_status

    old, new = tmp_path / "0_lr=-1", tmp_path / "0_lr=0.001"
    old.mkdir()
    new.mkdir()
    write_status(old, status="failed", error="bad lr", time="2026-01-01T00:00:00")
    config = OmegaConf.create({"hydra": {"sweep": {"dir": str(tmp_path)},
                                         "overrides": {"task": ["algo.lr=0.001"]}}})
    SweepEnd().on_multirun_start(config)
    write_status(new, status="finished", objective=1.0)
    SweepEnd().on_multirun_end(config)  # no exit: the failed job is an earlier command's
    assert "1 jobs finished, 0 failed" in capsys.readouterr().out


@pytest.mark.slow
def test_a_sweep_beside_another_on_its_dir_counts_its_own_records(
        tmp_path: Path, capsys, monkeypatch: pytest.MonkeyPatch) -> None:
    """Command A runs job s1; command B, started later on the same sweep dir, finds s1 in
    A's hands and records it refused, and rewrites sweep.json: A still counts s1 finished
    (by its own mark, not by the time), and B counts s1 refused."""
    from omegaconf import OmegaConf

    from ppo_cli.locks import RunLock
    from ppo_cli.sweeps import COMMAND_VAR, SweepEnd, run_job, write_status

    job = tmp_path / "s1"
    job.mkdir()
    config = OmegaConf.create({"hydra": {"sweep": {"dir": str(tmp_path)},
                                         "overrides": {"task": ["seed=1"]}}})
    monkeypatch.setenv(COMMAND_VAR, "a")
    SweepEnd().on_multirun_start(config)
    with RunLock(job):  # A's job, running
        monkeypatch.setenv(COMMAND_VAR, "b")
        SweepEnd().on_multirun_start(config)
        assert math.isnan(run_job(job, ["seed=1"], dict, lambda action: {}, tmp_path))
        monkeypatch.setenv(COMMAND_VAR, "a")
        write_status(job, status="finished", objective=1.0)
    SweepEnd().on_multirun_end(config)
    assert "1 jobs finished, 0 failed" in capsys.readouterr().out
    monkeypatch.setenv(COMMAND_VAR, "b")
    with pytest.raises(SystemExit):
        SweepEnd().on_multirun_end(config)
    assert "0 jobs finished, 1 failed" in capsys.readouterr().out


@pytest.mark.slow
def test_a_key_of_how_jobs_run_leaves_their_dir_names_alone(tmp_path: Path) -> None:
    """torch_threads, device and algo.compile do not name a job's dir: the same sweep run
    again with one of them finds its jobs finished."""
    sweep = tmp_path / "sw"
    assert run_cli(["-m", "seed=1", *TINY, "torch_threads=1", f"hydra.sweep.dir={sweep}"],
                   tmp_path).returncode == 0
    names = [p.name for p in sweep.iterdir() if p.is_dir()]
    assert len(names) == 1 and "seed=1" in names[0] and "torch_threads" not in names[0]
    p = run_cli(["-m", "seed=1", *TINY, "device=cpu", f"hydra.sweep.dir={sweep}"], tmp_path)
    assert p.returncode == 0 and "skipped" in p.stdout, p.stderr


def test_a_rerun_reads_an_older_checkpoints_config_as_a_resume_does(tmp_path: Path) -> None:
    """A job killed under an older version: its checkpoint's config has a key that version
    took without effect (a PettingZoo env.max_episode_steps) and lacks one added since; the
    rerun resumes it, as resume= would, rather than refusing it as another config."""
    import copy

    import torch

    from ppo_cli.sweeps import prepare
    from tests.conftest import compose_cfg

    now = compose_cfg(["env=simple_spread", "algo=mappo"]).to_dict()
    older = copy.deepcopy(now)
    older["env"]["max_episode_steps"] = 25
    del older["env"]["time_feature"]
    del older["env"]["state_features"]["agent_3"]  # a name the preset gained since
    now["env"]["time_feature"] = False  # the schema's default, which the older run had
    job = tmp_path / "j"
    (job / "checkpoints").mkdir(parents=True)
    from ppo_cli.checkpoint import FORMAT

    torch.save({"format": FORMAT, "config": older}, job / "checkpoints" / "last.pt")
    assert prepare(job, lambda: now) == "resume"
    now["algo"]["lr"] = 1.0
    with pytest.raises(ConfigError, match="holds a run of another config"):
        prepare(job, lambda: now)


def test_a_torn_status_file_is_no_status(tmp_path: Path) -> None:
    from ppo_cli.sweeps import prepare, read_status

    (tmp_path / "status.json").write_text('{"status": "fini')  # a crash mid-write, by hand
    assert read_status(tmp_path) is None
    (tmp_path / "status.json").write_text("[1, 2]")
    assert read_status(tmp_path) is None
    assert prepare(tmp_path, dict) == "start"


def test_ppo_summary_tells_a_running_job_from_a_killed_one(tmp_path: Path) -> None:
    """status.json says running while a job trains: ppo-summary shows it so while a process
    holds the job's dir, and unfinished once none does (the job was killed)."""
    from ppo_cli.locks import RunLock
    from ppo_cli.sweeps import write_status

    job = tmp_path / "0_seed=1"
    job.mkdir()
    write_status(job, status="running", overrides=["seed=1"])
    with RunLock(job):
        p = run_tool("ppo-summary", [str(tmp_path)], tmp_path)
        assert "| 0_seed=1 | seed=1 | running |" in p.stdout, p.stdout
    p = run_tool("ppo-summary", [str(tmp_path)], tmp_path)
    assert "| 0_seed=1 | seed=1 | unfinished |" in p.stdout, p.stdout


def test_a_file_system_without_locks_has_no_holder(tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """flock refused (ENOLCK on some network mounts): RunLock goes on without the lock, and
    holder() says no process holds the dir rather than raising (ppo-summary, preflight)."""
    import errno
    import fcntl

    from ppo_cli import locks

    (tmp_path / ".ppo_cli.lock").write_text("{}")

    def no_locks(fd: int, op: int) -> None:
        raise OSError(errno.ENOLCK, "No locks available")

    monkeypatch.setattr(fcntl, "flock", no_locks)
    assert locks.holder(tmp_path) is None
    locks.check_free(tmp_path, "hydra.run.dir=x")


@pytest.mark.e2e
def test_two_parallel_sweeps_in_one_process_each_count_their_own_jobs(tmp_path: Path) -> None:
    """joblib keeps its worker processes from one sweep to the next in the same process
    (notebooks, the API, these tests): each command's mark reaches its jobs through Hydra's
    env_set, so the second sweep counts its own jobs (it counted none, and exited 0 with a
    failed job)."""
    pytest.importorskip("hydra_plugins.hydra_joblib_launcher")
    for name in ("a", "b"):
        p = run_cli(["-m", "hydra/launcher=parallel", "hydra.launcher.n_jobs=2",
                     "algo.lr=-1,1e-3", *TINY, f"hydra.sweep.dir={tmp_path / name}"], tmp_path)
        assert p.returncode == 1, (name, p.stdout, p.stderr)
        assert "1 jobs finished, 1 failed" in p.stdout, (name, p.stdout)
