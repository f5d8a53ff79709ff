"""Stops that keep the work: a signal stops a run at its next safe point, last.pt holds the
end of the last whole iteration (with the envs' episodes in flight), summary.json says
``interrupted``, and a resume ends with the figures of a run that was never stopped."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

import ppo_cli.learner as learner_module
import ppo_cli.rollout as rollout_module
from tests.conftest import REPO, ppo_train_cmd, run_cli, run_tool, signal_at_step

# 4 iterations of 256 env steps; periodic evaluations and checkpoints every 2 iterations
RUN = ["total_timesteps=1024", "env.num_envs=4", "algo.num_steps=64", "eval.every=2",
       "eval.episodes=2", "eval.final_episodes=3", "eval.best_episodes=2",
       "checkpoint.every=2", "progress=false"]
FINAL = ("final_eval", "final_eval_sampled", "best_eval", "best_final_eval", "evals",
         "random_policy")


@pytest.fixture(scope="module")
def unbroken(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """The run, never stopped."""
    base = tmp_path_factory.mktemp("unbroken")
    out = run_cli([*RUN, f"hydra.run.dir={base / 'run'}"], cwd=base)
    assert out.returncode == 0, out.stderr
    return json.loads((base / "run" / "summary.json").read_text())


def assert_stopped(out: subprocess.CompletedProcess, run: Path, signum: int, step: int) -> None:
    name = signal.Signals(signum).name
    assert out.returncode == 128 + signum, out.stderr
    assert "Traceback" not in out.stderr + out.stdout
    lines = out.stderr.strip().splitlines()
    assert lines[-1] == (f"ppo-train: stopped at env step {step} ({name}); last checkpoint "
                         f"{run / 'checkpoints' / 'last.pt'}; continue with: ppo-train "
                         f"resume={run}")
    summary = json.loads((run / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["signal"] == name
    assert summary["total_timesteps"] == step and "final_eval" not in summary
    last = torch.load(run / "checkpoints" / "last.pt", weights_only=False)
    assert last["global_step"] == step and last["envs"] is not None


def resume_as_unbroken(run: Path, cwd: Path, unbroken: dict) -> dict:
    """Resume ``run`` to its end: the final figures are those of the run never stopped."""
    again = run_cli([f"resume={run}"], cwd=cwd)
    assert again.returncode == 0, again.stderr
    done: dict = json.loads((run / "summary.json").read_text())
    assert done["status"] == "completed" and done["total_timesteps"] == 1024
    assert [done[k] for k in FINAL] == [unbroken[k] for k in FINAL]
    return done


def run_stopped(tmp_path: Path, signum: int, step: int) -> Path:
    """The run, stopped by ``signum`` (sent as the test arranged) with last.pt at ``step``."""
    run = tmp_path / "run"
    out = run_cli([*RUN, f"hydra.run.dir={run}"], cwd=tmp_path)
    assert_stopped(out, run, signum, step)
    return run


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.slow
def test_a_signal_mid_rollout_stops_saves_and_the_resume_ends_as_if_unbroken(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, unbroken: dict, signum: int) -> None:
    signal_at_step(monkeypatch, 852, signum)  # in iteration 4 (769 .. 1024)
    run = run_stopped(tmp_path, signum, 768)  # the end of iteration 3, newer than iter_000002
    assert sorted(p.name for p in (run / "checkpoints").glob("iter_*")) == ["iter_000002.pt"]
    monkeypatch.undo()
    resume_as_unbroken(run, tmp_path, unbroken)


@pytest.mark.slow
def test_a_stop_in_the_update_keeps_the_iteration_before(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, unbroken: dict) -> None:
    real = learner_module.ppo_update
    calls = []

    def ppo_update(*args, **kwargs):  # type: ignore[no-untyped-def]
        calls.append(1)
        if len(calls) == 3:  # the third iteration's update
            os.kill(os.getpid(), signal.SIGINT)
        return real(*args, **kwargs)

    monkeypatch.setattr(learner_module, "ppo_update", ppo_update)
    run = run_stopped(tmp_path, signal.SIGINT, 512)
    monkeypatch.undo()
    resume_as_unbroken(run, tmp_path, unbroken)


@pytest.mark.slow
def test_a_stop_in_the_final_evaluation_resumes_into_it(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, unbroken: dict) -> None:
    import ppo_cli.finals as finals

    real = finals.final_evaluations

    def final_evaluations(run):  # type: ignore[no-untyped-def]
        run.interrupts.request(signal.SIGTERM)  # as the handler does
        return real(run)

    monkeypatch.setattr(finals, "final_evaluations", final_evaluations)
    run = run_stopped(tmp_path, signal.SIGTERM, 1024)
    monkeypatch.undo()
    resume_as_unbroken(run, tmp_path, unbroken)
    record = json.loads((run / "run.json").read_text())  # what produced it, per process
    assert [(a["status"], a["error"]) for a in record["attempts"]] == [
        ("interrupted", "SIGTERM"), ("finished", None)]
    assert record["presets"]["env"] == "cartpole" and record["status"] == "finished"
    again = run_cli([f"resume={run}"], cwd=tmp_path)  # finished now: needs more steps
    assert again.returncode == 2 and "total_timesteps=1024" in again.stderr


@pytest.mark.slow
def test_a_second_signal_stops_at_once_without_a_traceback(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    signal_at_step(monkeypatch, 600, signal.SIGINT, times=2)
    run = tmp_path / "run"
    out = run_cli([*RUN, f"hydra.run.dir={run}"], cwd=tmp_path)
    assert out.returncode == 130 and "Traceback" not in out.stderr
    assert out.stderr.strip().splitlines()[-1].startswith(
        "ppo-train: stopped at once (SIGINT again)")


def two_seeds(tmp_path: Path, *extra: str) -> tuple[Path, list[str]]:
    """A sweep of the run over seeds 1 and 2 (job dirs ``s1``, ``s2``): its dir and command."""
    sweep = tmp_path / "sweep"
    return sweep, ["-m", "seed=1,2", *RUN, *extra, f"hydra.sweep.dir={sweep}",
                   "hydra.sweep.subdir=s${seed}"]


@pytest.mark.slow
def test_a_sweep_records_the_stop_and_running_it_again_resumes_it(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, unbroken: dict) -> None:
    sweep, args = two_seeds(tmp_path)
    signal_at_step(monkeypatch, 852, signal.SIGINT)
    out = run_cli(args, cwd=tmp_path)
    assert out.returncode == 130, out.stderr
    status = json.loads((sweep / "s1" / "status.json").read_text())
    assert status["status"] == "interrupted" and status["step"] == 768
    assert not (sweep / "s2").exists()  # the sweep stopped there
    monkeypatch.undo()
    again = run_cli(args, cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert "2 jobs finished, 0 failed" in again.stdout
    done = json.loads((sweep / "s1" / "summary.json").read_text())
    assert done["status"] == "completed" and done["final_eval"] == unbroken["final_eval"]


@pytest.mark.slow
def test_ppo_eval_stopped_leaves_no_report(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                           ) -> None:
    import ppo_cli.evaluate as evaluate

    run = tmp_path / "run"
    assert run_cli([*RUN, "total_timesteps=256", f"hydra.run.dir={run}"],
                   cwd=tmp_path).returncode == 0
    calls = []

    def stopped_in(real):  # type: ignore[no-untyped-def]
        def stepped(*args, **kwargs):  # type: ignore[no-untyped-def]
            calls.append(1)
            os.kill(os.getpid(), signal.SIGTERM)  # in the first evaluation, before its first step
            return real(*args, **kwargs)
        return stepped

    # CartPole's preset evaluates on its numpy vector env (evaluate_batch); copies of a
    # single env go through evaluate
    for name in ("evaluate", "evaluate_batch"):
        monkeypatch.setattr(evaluate, name, stopped_in(getattr(evaluate, name)))
    out = run_tool("ppo-eval", [str(run), "episodes=5"], tmp_path)
    assert out.returncode == 143 and "Traceback" not in out.stderr
    assert "ppo-eval: stopped (SIGTERM); nothing partial was written" in out.stderr
    assert not (run / "evals").exists()


# -- one process per run dir ----------------------------------------------------------------

def hold_lock(run: Path) -> subprocess.Popen:
    """Another process holding ``run``'s lock, as a training process does."""
    code = ("import sys, time; from ppo_cli.locks import RunLock; "
            "RunLock(sys.argv[1]).__enter__(); print('held', flush=True); time.sleep(600)")
    proc = subprocess.Popen([sys.executable, "-c", code, str(run)], stdout=subprocess.PIPE,
                            text=True, env={**os.environ, "PYTHONPATH": str(REPO)})
    assert proc.stdout is not None and proc.stdout.readline().strip() == "held"
    return proc


@pytest.mark.slow
def test_a_run_in_use_is_refused_and_a_killed_holder_does_not_block(tmp_path: Path) -> None:
    run = tmp_path / "run"
    assert run_cli([*RUN, "total_timesteps=256", "checkpoint.every=0",
                    f"hydra.run.dir={run}"], cwd=tmp_path).returncode == 0
    holder = hold_lock(run)
    before = {p: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    try:
        resume = run_cli([f"resume={run}", "total_timesteps=512"], cwd=tmp_path)
        assert resume.returncode == 2
        assert resume.stderr.strip() == (
            f"ppo-train: error: resume={run}: {run} is in use by process {holder.pid} on "
            f"{os.uname().nodename} (-c {run}, since "
            + resume.stderr.split(", since ")[1].split(")")[0] + "); wait for it to end or "
            "stop it (Ctrl-C saves and stops it)")
        fresh = run_cli([*RUN, f"hydra.run.dir={run}"], cwd=tmp_path)
        assert fresh.returncode == 2 and f"in use by process {holder.pid}" in fresh.stderr
        evaluation = run_tool("ppo-eval", [str(run), "episodes=2"], tmp_path)
        assert evaluation.returncode == 2 and f"in use by process {holder.pid}" in evaluation.stderr
        assert {p: p.read_bytes() for p in run.rglob("*") if p.is_file()} == before
    finally:
        holder.kill()  # kill -9: the lock file stays, the lock goes with the process
        holder.wait()
    assert (run / ".ppo_cli.lock").exists()
    resume = run_cli([f"resume={run}", "total_timesteps=512"], cwd=tmp_path)
    assert resume.returncode == 0, resume.stderr


@pytest.mark.slow
def test_checkpoint_every_minutes_writes_last_pt_on_time(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import ppo_cli.callbacks as callbacks

    clock = {"now": 0.0}
    monkeypatch.setattr(callbacks.time, "monotonic", lambda: clock["now"])
    real = rollout_module.Rollout.collect
    saves: list[int] = []

    def collect(self):  # type: ignore[no-untyped-def]
        clock["now"] += 40.0  # each iteration takes 40 s
        return real(self)

    monkeypatch.setattr(rollout_module.Rollout, "collect", collect)
    real_save = callbacks.Run.save

    def save(self, *names):  # type: ignore[no-untyped-def]
        if names == ("last",) and self.iteration < self.cfg.num_iterations:
            saves.append(self.iteration)
        return real_save(self, *names)

    monkeypatch.setattr(callbacks.Run, "save", save)
    out = run_cli([*RUN, "total_timesteps=2048", "checkpoint.every=0", "eval.every=0",
                   "checkpoint.every_minutes=1.5",
                   f"hydra.run.dir={tmp_path / 'run'}"], cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert saves == [3, 6]  # 120 s and 240 s into the run: the first ends past 90 s


# -- a real process, a real signal ------------------------------------------------------------

LONG = [*RUN, "total_timesteps=8192", "checkpoint.every=0", "eval.every=0"]


@pytest.mark.e2e
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_training_process_stopped_by_a_signal(tmp_path: Path, signum: int) -> None:
    run = tmp_path / "run"
    args = [*LONG, f"hydra.run.dir={run}"]
    proc = subprocess.Popen([*ppo_train_cmd(), *args], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(REPO)})
    deadline = time.time() + 120
    while time.time() < deadline and not list(run.glob("events.out.tfevents.*")):
        time.sleep(0.05)
    time.sleep(0.5)  # training part-way
    proc.send_signal(signum)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signum, stderr
    assert "Traceback" not in stderr + stdout
    summary = json.loads((run / "summary.json").read_text())
    step = summary["total_timesteps"]
    assert summary["status"] == "interrupted" and 0 < step < 8192, "stopped part-way"
    assert stderr.strip().splitlines()[-1] == (
        f"ppo-train: stopped at env step {step} ({signal.Signals(signum).name}); last "
        f"checkpoint {run / 'checkpoints' / 'last.pt'}; continue with: ppo-train resume={run}")
    assert torch.load(run / "checkpoints" / "last.pt", weights_only=False)["global_step"] == step
    # that the resume then ends as the run never stopped would is checked in this process,
    # with the same real signals (test_a_signal_mid_rollout_stops_saves_and_the_resume_...)


@pytest.mark.e2e
def test_a_preempted_submitit_job_saves_is_requeued_and_finishes(tmp_path: Path) -> None:
    """submitit's local executor, as on a SLURM cluster: the preemption signal (USR2) makes
    the job save last.pt and submitit requeue it; the requeued job resumes and finishes."""
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    sweep = tmp_path / "sweep"
    total = 8192
    args = ["-m", "hydra/launcher=local", "seed=1", *RUN, f"total_timesteps={total}",
            "checkpoint.every=0", "eval.every=0", f"hydra.sweep.dir={sweep}",
            "hydra.sweep.subdir=job"]
    proc = subprocess.Popen([*ppo_train_cmd(), *args], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(REPO)})
    job, lock = sweep / "job", sweep / "job" / ".ppo_cli.lock"
    deadline = time.time() + 180
    while time.time() < deadline and not list(job.glob("events.out.tfevents.*")):
        time.sleep(0.05)
    time.sleep(0.5)  # training part-way
    pid = json.loads(lock.read_text())["pid"]
    os.kill(pid, signal.SIGUSR2)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr
    assert "1 jobs finished, 0 failed" in stdout
    summary = json.loads((job / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["total_timesteps"] == total
    logs = "".join(p.read_text() for p in (sweep / ".submitit").rglob("*_log.*"))
    assert "Requeued job" in logs  # submitit requeued it
    log = (job / "ppo_train.log").read_text()
    assert "SIGUSR2 at env step" in log and "resuming at env step" in log


def test_the_stop_exceptions_cross_a_launchers_process_boundary() -> None:
    import pickle

    from ppo_cli.interrupts import Abort, Interrupted

    stop = pickle.loads(pickle.dumps(Interrupted(signal.SIGTERM, 768)))
    assert (stop.signum, stop.step, stop.exit_code) == (signal.SIGTERM, 768, 143)
    assert pickle.loads(pickle.dumps(Abort(signal.SIGINT))).exit_code == 130


@pytest.mark.slow
def test_a_signal_to_the_process_group_stops_a_run_with_env_workers(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Ctrl-C in a terminal reaches the env worker processes too: they leave it to the run."""
    real = rollout_module.Rollout._store

    def store(self, t, data):  # type: ignore[no-untyped-def]
        real(self, t, data)
        if self.run.global_step == 600:
            for proc in self.run.envs._procs:
                os.kill(proc.pid, signal.SIGINT)
            os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(rollout_module.Rollout, "_store", store)
    run = tmp_path / "run"
    args = [*RUN, "env.vectorization=subprocess", "env.num_workers=2"]
    out = run_cli([*args, f"hydra.run.dir={run}"], cwd=tmp_path)
    assert_stopped(out, run, signal.SIGINT, 512)
    monkeypatch.undo()
    assert run_cli([f"resume={run}"], cwd=tmp_path).returncode == 0
    assert json.loads((run / "summary.json").read_text())["total_timesteps"] == 1024


@pytest.mark.slow
def test_a_stop_before_the_first_env_step_leaves_a_run_dir_to_start_again(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import ppo_cli.train as train_module

    real = train_module.random_policy

    def random_policy(*args, **kwargs):  # type: ignore[no-untyped-def]
        os.kill(os.getpid(), signal.SIGINT)  # in the random policy's evaluation
        return real(*args, **kwargs)

    monkeypatch.setattr(train_module, "random_policy", random_policy)
    run = tmp_path / "run"
    out = run_cli([*RUN, f"hydra.run.dir={run}"], cwd=tmp_path)
    assert out.returncode == 130 and "Traceback" not in out.stderr
    assert out.stderr.strip().splitlines()[-1].endswith("(SIGINT); no checkpoint was written")
    assert not (run / "summary.json").exists() and not (run / "checkpoints").exists()
    monkeypatch.undo()
    assert run_cli([*RUN, "total_timesteps=256", f"hydra.run.dir={run}"],
                   cwd=tmp_path).returncode == 0


@pytest.mark.slow
def test_a_signal_after_a_jobs_last_safe_point_still_stops_the_sweep(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import ppo_cli.finals as finals

    real = finals.summary

    def summary(*args, **kwargs):  # type: ignore[no-untyped-def]
        os.kill(os.getpid(), signal.SIGTERM)  # the job's training and evaluations are done
        return real(*args, **kwargs)

    monkeypatch.setattr(finals, "summary", summary)
    sweep, args = two_seeds(tmp_path, "total_timesteps=256")
    out = run_cli(args, cwd=tmp_path)
    assert out.returncode == 143 and "Traceback" not in out.stderr
    assert "the same command goes on with the sweep" in out.stderr
    assert json.loads((sweep / "s1" / "status.json").read_text())["status"] == "finished"
    assert not (sweep / "s2").exists()
    monkeypatch.undo()
    again = run_cli(args, cwd=tmp_path)
    assert again.returncode == 0 and "skipped" in again.stdout
    assert json.loads((sweep / "s2" / "status.json").read_text())["status"] == "finished"


def test_metrics_go_out_at_iteration_ends_only() -> None:
    from ppo_cli.loggers import Loggers

    seen: list[tuple[dict, int]] = []

    class Recorder:
        def log(self, metrics, step):  # type: ignore[no-untyped-def]
            seen.append((dict(metrics), step))

        def text(self, name, text):  # type: ignore[no-untyped-def]
            pass

        def close(self) -> None:
            pass

    loggers = Loggers([Recorder()])
    loggers.log({"a": 1.0}, 256)
    assert seen == []  # held until the iteration is whole
    loggers.flush()
    assert seen == [({"a": 1.0}, 256)]
    loggers.log({"a": 2.0}, 512)  # the iteration a stop cut short: never sent
    loggers.finish({"status": "interrupted"})
    loggers.flush()
    assert seen == [({"a": 1.0}, 256)]
    loggers.log({"b": 3.0}, 512)
    loggers.finish({"status": "completed"})  # the final evaluations go out with the summary
    assert seen[-1] == ({"b": 3.0}, 512)


@pytest.mark.slow
def test_a_signal_between_two_jobs_stops_the_sweep_before_the_next(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Between jobs the sweep's own process holds the mark (sweeps.SWEEP); the next job takes it
    at its first safe point. (A launcher's workers stop on the signal themselves.)"""
    import ppo_cli.sweeps as sweeps

    real = sweeps.write_status

    def write_status(run_dir, **fields):  # type: ignore[no-untyped-def]
        real(run_dir, **fields)
        if fields.get("status") == "finished":
            sweeps.SWEEP.request(signal.SIGTERM)  # as its handler does, once the job is over

    monkeypatch.setattr(sweeps, "write_status", write_status)
    sweep, args = two_seeds(tmp_path, "total_timesteps=256")
    out = run_cli(args, cwd=tmp_path)
    assert out.returncode == 143 and "Traceback" not in out.stderr
    assert json.loads((sweep / "s2" / "status.json").read_text())["status"] == "interrupted"
    assert not (sweep / "s2" / "checkpoints").exists()  # it stopped before its first step
    monkeypatch.undo()
    again = run_cli(args, cwd=tmp_path)
    assert again.returncode == 0 and "2 jobs finished, 0 failed" in again.stdout


def test_chain_calls_the_handler_before_ours_but_not_a_sweeps_own() -> None:
    from ppo_cli.interrupts import Interrupts

    called = []
    outer = Interrupts()
    before = signal.signal(signal.SIGUSR2, lambda s, f: called.append(s))
    try:
        with Interrupts() as inner:
            inner.chain(signal.SIGUSR2)  # submitit's handler, in a SLURM job: called
        with outer, Interrupts() as inner:
            inner.chain(signal.SIGUSR2)  # the sweep process's mark: not a requeue
    finally:
        signal.signal(signal.SIGUSR2, before)
    assert called == [signal.SIGUSR2] and outer.signum is None


@pytest.mark.slow
def test_checkpoint_envs_off_keeps_no_envs_and_resumes_into_new_episodes(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    signal_at_step(monkeypatch, 600, signal.SIGINT)
    run = tmp_path / "run"
    out = run_cli([*RUN, "checkpoint.envs=false", f"hydra.run.dir={run}"], cwd=tmp_path)
    assert out.returncode == 130, out.stderr
    assert torch.load(run / "checkpoints" / "last.pt", weights_only=False)["envs"] is None
    monkeypatch.undo()
    assert run_cli([f"resume={run}"], cwd=tmp_path).returncode == 0
    assert json.loads((run / "summary.json").read_text())["total_timesteps"] == 1024


@pytest.mark.e2e
@pytest.mark.parametrize("to", ["process", "group"])
def test_a_signal_to_a_parallel_sweep_stops_its_workers_jobs_at_a_safe_point(
        tmp_path: Path, to: str) -> None:
    """`kill PID` or `docker stop` reach the sweep's process alone, not joblib's workers: it
    passes the signal on, each job stops at its next safe point and saves, and the sweep
    exits 143 (the jobs once trained to their end, and the sweep exited 0). A Ctrl-C reaches
    the whole process group, so each worker gets it twice (from the terminal and from the
    sweep): still one stop at a safe point, not a stop at once mid-save."""
    pytest.importorskip("hydra_plugins.hydra_joblib_launcher")
    sweep = tmp_path / "sweep"
    args = ["-m", "hydra/launcher=parallel", "hydra.launcher.n_jobs=2", "seed=1,2", *RUN,
            "total_timesteps=200000", "checkpoint.every=1", "eval.every=0",
            f"hydra.sweep.dir={sweep}"]
    proc = subprocess.Popen([*ppo_train_cmd(), *args], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            env={**os.environ, "PYTHONPATH": str(REPO)})
    deadline = time.time() + 120
    while time.time() < deadline and len(list(sweep.glob("*/checkpoints/last.pt"))) < 2:
        time.sleep(0.1)
    signum = signal.SIGTERM if to == "process" else signal.SIGINT
    if to == "process":
        proc.send_signal(signum)  # the sweep's process alone: not its process group
    else:
        os.killpg(proc.pid, signum)  # as the terminal's Ctrl-C
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signum, stderr
    statuses = [json.loads(p.read_text()) for p in sorted(sweep.glob("*/status.json"))]
    assert [s["status"] for s in statuses] == ["interrupted", "interrupted"], stderr
    for job in sweep.glob("*/summary.json"):
        assert 0 < json.loads(job.read_text())["total_timesteps"] < 200000
