"""ppo-train as a subprocess: run outputs, bad input, resume after a kill."""

from __future__ import annotations

import json
import signal
import subprocess
import time
from pathlib import Path

import pytest
import torch

from ppo_cli.runs import read_scalars
from tests.conftest import ppo_train_cmd, run_cli

TINY = ["total_timesteps=1024", "env.num_envs=4", "algo.num_steps=64", "eval.every=2",
        "eval.episodes=2", "eval.final_episodes=3", "checkpoint.every=2", "progress=false"]


def test_run_writes_events_checkpoints_and_summary(tmp_path: Path) -> None:
    run = tmp_path / "run"
    out = run_cli([*TINY, f"hydra.run.dir={run}"], cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "final evaluation over 3 episodes" in out.stdout
    summary = json.loads((run / "summary.json").read_text())
    for key in ("env", "algo", "seed", "total_timesteps", "wall_time_s", "sps", "final_eval",
                "random_policy", "best_eval", "reached"):
        assert key in summary
    assert summary["env"] == "CartPole-v1" and summary["algo"] == "ppo"
    assert summary["total_timesteps"] == 1024
    assert summary["final_eval"]["episodes"] == 3
    assert summary["random_policy"]["episodes"] == 3
    assert set(summary["final_eval"]) >= {"return_mean", "return_std"}
    assert (run / ".hydra" / "config.yaml").is_file()
    names = {p.name for p in (run / "checkpoints").iterdir()}
    assert {"last.pt", "best.pt", "iter_000002.pt", "iter_000004.pt"} <= names
    assert not [n for n in names if n.endswith(".tmp")]
    ckpt = torch.load(run / "checkpoints" / "last.pt", weights_only=False)
    assert ckpt["global_step"] == 1024 and ckpt["iteration"] == 4
    assert ckpt["config"]["algo"]["lr"] == 2.5e-4 or "lr" in ckpt["config"]["algo"]
    assert {"groups", "rng", "progress"} <= set(ckpt)
    assert {"agents", "model", "optimizer", "value_norm", "obs_norm"} <= set(
        ckpt["groups"]["agent"])
    assert summary["groups"]["agent"]["agents"] == ["agent_0"]
    scalars = read_scalars(run)
    for tag in ("charts/episode_return_sum", "charts/episode_length", "losses/policy_loss",
                "losses/value_loss", "losses/entropy", "losses/approx_kl", "losses/clipfrac",
                "losses/explained_variance", "charts/learning_rate", "perf/sps",
                "eval/episode_return_sum"):
        assert tag in scalars, tag
    assert [s for s, _ in scalars["perf/sps"]] == [256, 512, 768, 1024]


def test_runs_from_any_directory_with_default_output_dir(tmp_path: Path) -> None:
    out = run_cli([*TINY, "checkpoint.every=0"], cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    summaries = list((tmp_path / "outputs").glob("*/*/summary.json"))
    assert len(summaries) == 1


BAD = [
    (["env=gym", "env.id=NoSuchEnv-v9"], "env.id='NoSuchEnv-v9'"),
    (["env=gym", "env.id=ppo_cli.nothere:MyEnv"], "env.id='ppo_cli.nothere:MyEnv'"),
    (["env=gym", "env.id=ppo_cli.config:NotAClass"], "env.id='ppo_cli.config:NotAClass'"),
    (["env=nosuchpreset"], "env='nosuchpreset'"),
    (["algo=nosuchalgo"], "algo='nosuchalgo'"),
    (["algo.lr=-0.001"], "algo.lr=-0.001"),
    (["algo.lr=0"], "algo.lr=0"),
    (["env.num_envs=0"], "env.num_envs=0"),
    (["algo.num_steps=-5"], "algo.num_steps=-5"),
    (["algo.num_minibatches=3"], "algo.num_minibatches=3"),
    (["algo.lr=fast"], "algo.lr"),
    (["+algo.no_such_key=1"], "no_such_key"),
    (["env=gym", "env.id=MountainCarContinuous-v0", "+env.kwargs.nope=1"], "env.kwargs"),
    (["env=gym", "env.id=tests.envs_for_tests:MultiBinaryActionEnv"], "action space MultiBinary"),
    (["env=gym", "env.id=tests.envs_for_tests:ImageObsEnv"], "image observation"),
    (["env=gym", "env.id=CarRacing-v3"], None),  # box2d missing or image obs: both clear
    (["env.vectorization=native", "env=gym", "env.id=Acrobot-v1"], "env.vectorization"),
]


@pytest.mark.parametrize("args,needle", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_input_one_line_nonzero_exit_no_run_dir(tmp_path: Path, args, needle) -> None:
    out = run_cli([*args, "progress=false"], cwd=tmp_path, timeout=120)
    assert out.returncode == 2
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, out.stderr
    assert lines[0].startswith("ppo-train: error: ")
    assert "Traceback" not in out.stderr + out.stdout
    if needle:
        assert needle in lines[0]
    assert not list(tmp_path.glob("outputs/*/*")), "a run dir was left behind"


def test_resume_missing_or_torn_checkpoint(tmp_path: Path) -> None:
    out = run_cli(["resume=" + str(tmp_path / "nope")], cwd=tmp_path)
    assert out.returncode == 2 and "resume=" in out.stderr and "Traceback" not in out.stderr
    run = tmp_path / "torn"
    (run / "checkpoints").mkdir(parents=True)
    out = run_cli([f"resume={run}"], cwd=tmp_path)
    assert out.returncode == 2 and "no checkpoint" in out.stderr
    torn = run / "checkpoints" / "last.pt"
    torn.write_bytes(b"PK\x03\x04 half a file")
    out = run_cli([f"resume={run}"], cwd=tmp_path)
    assert out.returncode == 2 and "cannot read checkpoint" in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
    assert torn.read_bytes() == b"PK\x03\x04 half a file"  # nothing overwritten


def test_resume_after_kill_finishes_at_same_step_count(tmp_path: Path) -> None:
    run = tmp_path / "run"
    args = ["total_timesteps=40960", "env.num_envs=4", "algo.num_steps=64", "eval.every=20",
            "eval.episodes=2", "eval.final_episodes=3", "checkpoint.every=5",
            "progress=false", f"hydra.run.dir={run}"]
    proc = subprocess.Popen([*ppo_train_cmd(), *args], cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    last = run / "checkpoints" / "last.pt"
    deadline = time.time() + 120
    while time.time() < deadline:
        if (run / "checkpoints" / "iter_000010.pt").exists():
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (run / "summary.json").exists(), "the run finished before it was killed"
    killed_at = torch.load(last, weights_only=False)["global_step"]
    assert 0 < killed_at < 40960
    config_before = (run / ".hydra" / "config.yaml").read_text()

    out = run_cli([f"resume={run}", "progress=false"], cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    summary = json.loads((run / "summary.json").read_text())
    assert summary["total_timesteps"] == 40960
    assert (run / ".hydra" / "config.yaml").read_text() == config_before
    steps = [s for s, _ in read_scalars(run)["perf/sps"]]
    assert steps == sorted(set(steps)), "curves continue, with no step logged twice"
    assert steps[0] == 256 and steps[-1] == 40960
    assert len(steps) == 40960 // 256


def test_existing_run_dir_is_not_overwritten_and_finished_run_needs_more_steps(
        tmp_path: Path) -> None:
    run = tmp_path / "run"
    assert run_cli([*TINY, f"hydra.run.dir={run}"], cwd=tmp_path).returncode == 0
    before = {p: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    again = run_cli([*TINY, f"hydra.run.dir={run}"], cwd=tmp_path)
    assert again.returncode == 2 and "already holds a run" in again.stderr
    finished = run_cli([f"resume={run}"], cwd=tmp_path)
    assert finished.returncode == 2 and "total_timesteps=1024" in finished.stderr
    bad = run_cli([f"resume={run}", "total_timesteps=lots"], cwd=tmp_path)
    assert bad.returncode == 2 and "total_timesteps" in bad.stderr
    other = run_cli([f"resume={run}", "algo.lr=0.1"], cwd=tmp_path)
    assert other.returncode == 2 and "'algo.lr'" in other.stderr
    for out in (again, finished, bad, other):
        assert len(out.stderr.strip().splitlines()) == 1 and "Traceback" not in out.stderr
    assert {p: p.read_bytes() for p in run.rglob("*") if p.is_file()} == before
    longer = run_cli([f"resume={run}", "total_timesteps=2048"], cwd=tmp_path)
    assert longer.returncode == 0, longer.stderr
    assert json.loads((run / "summary.json").read_text())["total_timesteps"] == 2048
