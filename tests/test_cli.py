"""ppo-train as a subprocess: run outputs, a sweep, bad input, resume after a kill; and in
process: atomic checkpoints, what a resume keeps, the update's schedule and early stop, and
eval.target_return."""

from __future__ import annotations

import copy
import io
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from ppo_cli import checkpoint
from ppo_cli import learner as learner_module
from ppo_cli.config import AlgoConfig, ModelConfig, from_omegaconf
from ppo_cli.evaluate import Evaluator, Policy
from ppo_cli.networks import ActorCritic
from ppo_cli.runs import read_scalars, read_summary, run_config
from ppo_cli.session import best_on_disk
from ppo_cli.train import train
from ppo_cli.update import Batch, ppo_update
from tests.conftest import ppo_train_cmd, run_cli, run_cli_process

TINY = ["total_timesteps=1024", "env.num_envs=4", "algo.num_steps=64", "eval.every=2",
        "eval.episodes=2", "eval.final_episodes=3", "eval.best_episodes=2", "checkpoint.every=2",
        "progress=false"]


def with_args(base: list[str], *extra: str) -> list[str]:
    """``base`` with the keys of ``extra`` replaced (Hydra takes each key once)."""
    keys = {e.split("=", 1)[0] for e in extra}
    return [a for a in base if a.split("=", 1)[0] not in keys] + list(extra)


def checkpoint_policy(ckpt: dict) -> Policy:
    """The greedy policy of a single-agent CartPole checkpoint, rebuilt from its own data."""
    cfg = ckpt["config"]
    agent = ActorCritic(4, 4, 1, gym.spaces.Discrete(2), ModelConfig(**cfg["model"]),
                        critic=cfg["algo"]["critic"])
    agent.load_state_dict(ckpt["groups"]["agent"]["model"])

    def act(obs: np.ndarray, masks: np.ndarray | None) -> list[np.ndarray]:
        return [agent.act(torch.as_tensor(obs), deterministic=True)[:, 0].numpy()]

    return act


EVAL_KEYS = {"episodes", "return_mean", "return_std", "episode_return_sum",
             "episode_return_mean", "episode_length_mean", "terminated_rate", "groups"}
RECORD_KEYS = EVAL_KEYS | {"step"}  # a periodic evaluation: the same record, at an env step
# every key README.md's "Run outputs" lists for summary.json (num_iterations is extra)
SUMMARY_KEYS = {"status", "env", "env_preset", "algo", "seed", "agents", "parameter_sharing",
                "groups",
                "total_timesteps", "wall_time_s", "sps", "eval_time_s", "final_eval",
                "final_eval_greedy", "final_eval_sampled", "best_final_eval", "games",
                "random_policy", "best_eval", "target_return", "reached", "reached_time_s",
                "evals", "init_from", "checkpoints"}


@pytest.mark.e2e
def test_run_writes_events_checkpoints_and_summary(tmp_path: Path) -> None:
    run = tmp_path / "run"
    out = run_cli_process([*with_args(TINY, "eval.every=1", "eval.best_episodes=4"),
                   f"hydra.run.dir={run}"], cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "final evaluation over 3 episodes" in out.stdout
    summary = read_summary(run)
    assert json.loads((run / "summary.json").read_text()) == summary
    assert SUMMARY_KEYS <= set(summary) <= SUMMARY_KEYS | {"num_iterations"}
    assert summary["init_from"] is None  # no transfer
    assert summary["env"] == "CartPole-v1" and summary["env_preset"] == "cartpole"
    assert summary["algo"] == "ppo" and summary["seed"] == 1
    assert summary["agents"] == ["agent_0"] and summary["parameter_sharing"] == "group"
    assert summary["total_timesteps"] == 1024
    assert summary["wall_time_s"] > summary["eval_time_s"] > 0.0 and summary["sps"] > 0.0

    final, rand = summary["final_eval"], summary["random_policy"]
    assert final == summary["final_eval_greedy"]  # the headline: eval.deterministic=true
    assert final["mode"] == "greedy" and summary["final_eval_sampled"]["mode"] == "sampled"
    for part in (final, rand, summary["final_eval_sampled"]):
        assert set(part) == EVAL_KEYS | ({"mode"} if part is not rand else set())
        assert part["episodes"] == 3
        spread = part["episode_return_sum"]
        assert (spread["mean"], spread["std"]) == (part["return_mean"], part["return_std"])
        assert spread["min"] <= spread["mean"] <= spread["max"]
        # one agent: the per-agent mean is the sum; CartPole pays 1 per step
        assert part["episode_return_mean"] == part["episode_return_sum"]
        assert part["return_mean"] == pytest.approx(part["episode_length_mean"])
        assert part["groups"] == {"agent": {"return_sum": part["return_mean"],
                                            "return_mean": part["return_mean"],
                                            "episode_return_sum": spread}}
    assert summary["groups"] == {"agent": {
        "agents": ["agent_0"], "return_sum": final["return_mean"],
        "return_mean": final["return_mean"], "random_return_sum": rand["return_mean"],
        "random_return_mean": rand["return_mean"]}}

    evals = summary["evals"]
    assert [e["step"] for e in evals] == [256, 512, 768, 1024]  # eval.every=1
    assert all(set(e) == RECORD_KEYS and e["episodes"] == 2 for e in evals)
    # the best policy is scored on eval.best_episodes episodes, at one of the evaluations
    best = summary["best_eval"]
    assert set(best) == RECORD_KEYS and best["episodes"] == 4
    assert best["step"] in [e["step"] for e in evals]
    # configs/tuned/ppo_cartpole.yaml sets the target; 475 is out of reach in 1024 steps
    assert summary["target_return"] == 475.0
    assert summary["reached"] is None and summary["reached_time_s"] is None
    assert summary["checkpoints"] == {"last": "checkpoints/last.pt",
                                      "best": "checkpoints/best.pt"}

    assert (run / ".hydra" / "config.yaml").is_file()
    names = {p.name for p in (run / "checkpoints").iterdir()}
    assert names == {"last.pt", "best.pt", "iter_000002.pt", "iter_000004.pt"}
    last = torch.load(run / "checkpoints" / "last.pt", weights_only=False)
    assert set(last) == {"format", "config", "groups", "reward_scaler", "iteration",
                         "global_step", "rng", "progress", "agents", "envs", "selfplay",
                         "world_size"}
    assert last["selfplay"] is None  # a turn-based game's opponent pool only
    assert last["world_size"] == 1  # one process (torchrun: its ranks)
    assert last["global_step"] == 1024 and last["iteration"] == 4
    assert last["agents"] == ["agent_0"] and last["reward_scaler"] is None
    # the checkpoint's config is the run's config: the command line and the tuned values
    run_cfg = from_omegaconf(OmegaConf.load(run / ".hydra" / "config.yaml")).to_dict()
    assert last["config"] == run_cfg
    assert last["config"]["env"]["num_envs"] == 4  # from the command line
    assert last["config"]["algo"]["lr"] == 1e-3  # from configs/tuned/ppo_cartpole.yaml
    assert {"python", "numpy", "torch", "generator"} <= set(last["rng"])
    group = last["groups"]["agent"]
    assert set(group) == {"agents", "model", "optimizer", "value_norm", "obs_norm"}
    assert group["agents"] == ["agent_0"]
    assert group["value_norm"] is None and group["obs_norm"] is None  # off in this run
    assert last["progress"]["evals"] == evals and last["progress"]["best"] == best

    # best.pt is the policy of the best periodic evaluation: its iteration, its progress,
    # and its weights give that evaluation's return again (greedy, seeded episodes)
    best_ckpt = torch.load(run / "checkpoints" / "best.pt", weights_only=False)
    assert best_ckpt["global_step"] == best["step"]
    assert best_ckpt["iteration"] == best["step"] // 256
    assert best_ckpt["progress"]["best"] == best
    assert best_ckpt["progress"]["evals"][-1]["step"] == best["step"]
    # the run's own evaluation envs: CartPole-v1's numpy vector env, as its preset trains on
    evaluator = Evaluator(run_config(best_ckpt).env, 3)
    assert evaluator.batch is not None
    again = evaluator(checkpoint_policy(best_ckpt), 4, 0)  # eval.best_episodes, eval.seed
    assert again.mean == best["return_mean"]
    # its evaluation's own figure is the first eval.episodes of those episodes
    assert best_ckpt["progress"]["evals"][-1]["return_mean"] == np.mean(again.return_sum[:2])
    # and at the end it is evaluated again over the final evaluation's episodes
    best_final = summary["best_final_eval"]
    assert best_final["step"] == best["step"] and best_final["mode"] == "greedy"
    assert set(best_final) == EVAL_KEYS | {"mode", "step"} and best_final["episodes"] == 3
    assert evaluator(checkpoint_policy(best_ckpt), 3, 0).mean == best_final["return_mean"]
    assert f"best policy (env step {best['step']}) {best_final['return_mean']:.2f}" in out.stdout
    # and last.pt's weights are those of the final evaluation
    assert evaluator(checkpoint_policy(last), 3, 0).mean == final["return_mean"]

    scalars = read_scalars(run)
    for tag in ("charts/episode_return_sum", "charts/episode_length", "losses/policy_loss",
                "losses/value_loss", "losses/entropy", "losses/approx_kl", "losses/clipfrac",
                "losses/explained_variance", "charts/learning_rate", "perf/sps",
                "eval/episode_return_sum"):
        assert tag in scalars, tag
    assert [s for s, _ in scalars["perf/sps"]] == [256, 512, 768, 1024]
    assert [(s, pytest.approx(v)) for s, v in scalars["eval/episode_return_sum"]] == [
        (e["step"], e["return_mean"]) for e in evals]


@pytest.mark.e2e
def test_multirun_sweep_writes_a_run_dir_per_job(tmp_path: Path) -> None:
    """``ppo-train -m``: a 2-job sweep, each job a complete run in its own dir."""
    sweep = tmp_path / "sweep"
    out = run_cli_process(["-m", "seed=1,2", *with_args(TINY, "checkpoint.every=0", "eval.every=0"),
                   f"hydra.sweep.dir={sweep}"], cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.count("final evaluation over 3 episodes") == 2
    dirs = sorted(p for p in sweep.iterdir() if p.is_dir())
    assert [d.name.split("_", 1)[0] for d in dirs] == ["0", "1"]
    summaries = [read_summary(d) for d in dirs]
    assert [s["seed"] for s in summaries] == [1, 2]
    assert "seed=1" in dirs[0].name and "seed=2" in dirs[1].name
    for d, s in zip(dirs, summaries, strict=True):
        assert s["total_timesteps"] == 1024
        assert (d / "checkpoints" / "last.pt").is_file()
        # eval.every=0: no periodic evaluation, so no best.pt and no best_eval
        assert s["best_eval"] is None and s["evals"] == [] and s["best_final_eval"] is None
        assert s["checkpoints"] == {"last": "checkpoints/last.pt", "best": None}
        assert not (d / "checkpoints" / "best.pt").exists()
        assert torch.load(d / "checkpoints" / "last.pt", weights_only=False)["config"][
            "seed"] == s["seed"]
    assert not (tmp_path / "outputs").exists()  # the sweep dir, not the single-run default


@pytest.mark.slow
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
    (["env=null"],
     "env=null: a preset is required (available: acrobot, aec, bipedalwalker, cartpole,"),
    (["experiment=null"], "experiment=null: none is the default; leave experiment out"),
    (["transfer.obs_map=5"], "transfer.obs_map=5: expected a mapping"),
    (["init_from="], "init_from='': give a run dir or a checkpoint file"),
    (["algo.lr=-0.001"], "algo.lr=-0.001"),
    (["algo.lr=0"], "algo.lr=0"),
    (["env.num_envs=0"], "env.num_envs=0"),
    (["algo.num_steps=-5"], "algo.num_steps=-5"),
    (["algo.num_minibatches=3"], "algo.num_minibatches=3"),
    (["algo.lr=fast"], "algo.lr"),
    (["+algo.no_such_key=1"], "no_such_key"),
    (["env=gym", "env.id=MountainCarContinuous-v0", "+env.kwargs.nope=1"], "env.kwargs"),
    (["env=gym", "env.id=tests.envs_for_tests:MultiBinaryActionEnv"], "action space MultiBinary"),
    (["env=gym", "env.id=tests.envs_for_tests:PixelChainEnv", "algo.norm_obs=true"],
     "algo.norm_obs=true with a CNN"),
    (["env=gym", "env.id=tests.envs_for_tests:PixelChainEnv", "model.encoder=cnn",
      "+env.kwargs.length=2"], "too small for a convolution"),
    (["env.vectorization=native", "env=gym", "env.id=Acrobot-v1"], "env.vectorization"),
    (["algo.bounds_coef=-1"], "algo.bounds_coef=-1"),
    (["checkpoint.keep=0"], "checkpoint.keep=0: must be positive"),
    (["algo.bounds_coef=0.1"], "algo.bounds_coef=0.1: penalizes a Gaussian mean"),
    (["env.state=env"], "env.state='env': an env.family=gymnasium env has no state()"),
    (["env=vmas_navigation", "env.state=env"], "env.family=vmas env has no state()"),
]


@pytest.mark.parametrize("args,needle", BAD, ids=[" ".join(a) for a, _ in BAD])
@pytest.mark.slow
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


@pytest.mark.e2e
def test_resume_after_kill_finishes_at_same_step_count(tmp_path: Path) -> None:
    run = tmp_path / "run"
    total = 10240
    args = [f"total_timesteps={total}", "env.num_envs=4", "algo.num_steps=64", "eval.every=20",
            "eval.episodes=2", "eval.final_episodes=3", "eval.best_episodes=2",
            "checkpoint.every=5", "progress=false", f"hydra.run.dir={run}"]
    proc = subprocess.Popen([*ppo_train_cmd(), *args], cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    last = run / "checkpoints" / "last.pt"
    deadline = time.time() + 120
    while time.time() < deadline:
        if (run / "checkpoints" / "iter_000010.pt").exists():
            break
        time.sleep(0.05)
    # while it trains, a resume is refused in one line naming it (one process per run dir)
    refused = run_cli([f"resume={run}", "progress=false"], cwd=tmp_path)
    assert refused.returncode == 2 and f"in use by process {proc.pid} " in refused.stderr
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (run / "summary.json").exists(), "the run finished before it was killed"
    killed_at = torch.load(last, weights_only=False)["global_step"]
    assert 0 < killed_at < total
    config_before = (run / ".hydra" / "config.yaml").read_text()

    out = run_cli([f"resume={run}", "progress=false"], cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    summary = json.loads((run / "summary.json").read_text())
    assert summary["total_timesteps"] == total
    assert (run / ".hydra" / "config.yaml").read_text() == config_before
    steps = [s for s, _ in read_scalars(run)["perf/sps"]]
    assert steps == sorted(set(steps)), "curves continue, with no step logged twice"
    assert steps[0] == 256 and steps[-1] == total
    assert len(steps) == total // 256


@pytest.mark.slow
def test_existing_run_dir_is_not_overwritten_and_finished_run_needs_more_steps(
        tmp_path: Path) -> None:
    run = tmp_path / "run"
    assert run_cli([*TINY, f"hydra.run.dir={run}"], cwd=tmp_path).returncode == 0
    before = {p: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    again = run_cli([*TINY, f"hydra.run.dir={run}"], cwd=tmp_path)
    assert again.returncode == 2 and "already holds a run" in again.stderr
    quoted = run_cli([*TINY, "seed=9", f"hydra.run.dir='{run}'"], cwd=tmp_path)
    assert quoted.returncode == 2 and "already holds a run" in quoted.stderr
    finished = run_cli([f"resume={run}"], cwd=tmp_path)
    assert finished.returncode == 2 and "total_timesteps=1024" in finished.stderr
    bad = run_cli([f"resume={run}", "total_timesteps=lots"], cwd=tmp_path)
    assert bad.returncode == 2 and "total_timesteps" in bad.stderr
    other = run_cli([f"resume={run}", "algo.lr=0.1"], cwd=tmp_path)
    assert other.returncode == 2 and "'algo.lr'" in other.stderr
    elsewhere = run_cli([f"resume={run}", "total_timesteps=2048",
                         f"hydra.run.dir={tmp_path / 'copy'}"], cwd=tmp_path)
    assert elsewhere.returncode == 2 and "continues in the run's own dir" in elsewhere.stderr
    assert not (tmp_path / "copy").exists()
    # --cfg job with a resume prints what the resume would train: the checkpoint's config
    for argv in ([f"resume={run}", "total_timesteps=2048", "--cfg", "job"],
                 ["--cfg", "job", f"resume={run}", "total_timesteps=2048"]):
        shown = run_cli(argv, cwd=tmp_path)
        assert shown.returncode == 0, shown.stderr
        assert "num_envs: 4" in shown.stdout and "total_timesteps: 2048" in shown.stdout
    for out in (again, quoted, finished, bad, other, elsewhere):
        assert len(out.stderr.strip().splitlines()) == 1 and "Traceback" not in out.stderr
    assert {p: p.read_bytes() for p in run.rglob("*") if p.is_file()} == before
    longer = run_cli([f"resume={run}", "total_timesteps=2048"], cwd=tmp_path)
    assert longer.returncode == 0, longer.stderr
    assert json.loads((run / "summary.json").read_text())["total_timesteps"] == 2048


@pytest.mark.slow
def test_an_extension_killed_in_its_final_evaluation_is_not_finished_and_resumes_into_it(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A finished run extended to more env steps, and killed (no end recorded) in the
    extension's final evaluation: the summary.json there is the first attempt's, so the run
    is not finished, and a resume with the same total finishes it."""
    from ppo_cli import finals, provenance
    from ppo_cli.runs import is_finished

    run = tmp_path / "run"
    assert run_cli([*TINY, f"hydra.run.dir={run}"], cwd=tmp_path).returncode == 0
    assert is_finished(run)

    def killed(*args: object, **kwargs: object) -> None:
        raise RuntimeError("killed")

    with monkeypatch.context() as m:
        m.setattr(finals, "final_evaluations", killed)
        m.setattr(provenance, "end", lambda *a, **k: None)  # kill -9: no end recorded
        assert run_cli([f"resume={run}", "total_timesteps=2048"], cwd=tmp_path).returncode
    assert json.loads((run / "summary.json").read_text())["total_timesteps"] == 1024
    assert not is_finished(run)
    again = run_cli([f"resume={run}"], cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert json.loads((run / "summary.json").read_text())["total_timesteps"] == 2048
    assert is_finished(run)


def test_runs_started_in_the_same_second_get_their_own_default_dirs(tmp_path: Path) -> None:
    """The default run dir names the second, env, algo and seed; a second run of the same
    ones in that second (a loop over another key, started in parallel) gets ``_2`` rather
    than writing its .hydra/ into the first's dir."""
    from ppo_cli.cli import claim_run_dir, preflight

    pattern = str(tmp_path / "outputs" / "10-00-00_cartpole_ppo_s1")
    assert claim_run_dir(pattern) == pattern and Path(pattern).is_dir()
    assert claim_run_dir(pattern) == pattern + "_2"
    assert claim_run_dir(pattern) == pattern + "_3"
    # the command line gets the dir as a literal, made already, and new for each command
    here = os.getcwd()
    os.chdir(tmp_path)
    try:
        argv = [preflight(["algo.lr=0.001"]),
                preflight(["algo.lr=0.002"])]
    finally:
        os.chdir(here)
    dirs = [[a for a in args if a.startswith("hydra.run.dir=")] for args in argv]
    assert all(len(d) == 1 for d in dirs)
    paths = [tmp_path / d[0].split("=", 1)[1].strip("'") for d in dirs]
    assert all(p.is_dir() for p in paths)
    assert all(p.parent.parent == tmp_path / "outputs" for p in paths)
    # in the same second, the second command's dir is the first's with _2
    assert (str(paths[1]) == f"{paths[0]}_2") or paths[1].name[:8] != paths[0].name[:8]
    # a search (a multirun without -m) and --cfg job make no run dir
    (tmp_path / "other").mkdir()
    os.chdir(tmp_path / "other")
    try:
        preflight(["hparams_search=cartpole_optuna"])
        preflight(["--cfg", "job"])
    finally:
        os.chdir(here)
    assert list((tmp_path / "other").iterdir()) == []


def test_a_fixed_run_dir_from_a_preset_that_holds_a_run_is_refused(tmp_path: Path) -> None:
    from ppo_cli.cli import _compose, _pop_run_dir
    from ppo_cli.errors import ConfigError

    (tmp_path / "run" / "checkpoints").mkdir(parents=True)
    fixed = _compose([], hydra=True)
    fixed.hydra.run.dir = str(tmp_path / "run")  # as a preset of the user's would set it
    with pytest.raises(ConfigError, match="already holds a run"):
        _pop_run_dir(fixed)
    fixed = _compose([], hydra=True)
    fixed.hydra.run.dir = str(tmp_path / "run")
    assert _pop_run_dir(fixed, check=False) is None  # --cfg job: printed, not refused


def test_a_resume_may_turn_compile_on_or_off_and_nothing_else_of_the_algo(tmp_path: Path
                                                                           ) -> None:
    # algo.compile is how the update runs, not what it computes: a resume may change it, as
    # it may change the device (a dotted key, set inside the saved config's algo section)
    from ppo_cli.cli import _resume_config, resume_changes
    from ppo_cli.config import TrainConfig
    from ppo_cli.errors import ConfigError

    data = {"config": TrainConfig().to_dict(), "iteration": 0, "global_step": 0}
    changes = resume_changes("r", ["resume=r", "algo.compile=true"])
    assert changes == {"algo.compile": "true"}
    cfg = _resume_config(data, changes, tmp_path)
    assert cfg.algo.compile is True and cfg.algo.lr == TrainConfig().algo.lr
    with pytest.raises(ConfigError, match="algo.compile"):
        _resume_config(data, {"algo.compile": "maybe"}, tmp_path)
    with pytest.raises(ConfigError, match="'algo.lr'"):
        resume_changes("r", ["resume=r", "algo.lr=0.1"])


# -- in-process: checkpoints, resume, the update's schedule and early stop, target_return ----

def test_checkpoint_save_is_atomic_when_writing_fails(tmp_path: Path, monkeypatch) -> None:
    """A save that fails midway leaves the previous checkpoint intact and no temp file."""
    path = tmp_path / "checkpoints" / "last.pt"
    checkpoint.save(path, {"iteration": 1, "weights": torch.ones(3)})
    before = path.read_bytes()
    real_save = torch.save

    def torn_save(obj, f, *args, **kwargs) -> None:  # half of a real save, then the disk is full
        buf = io.BytesIO()
        real_save(obj, buf, *args, **kwargs)
        f.write(buf.getvalue()[: len(buf.getvalue()) // 2])
        f.flush()
        raise OSError("No space left on device")

    monkeypatch.setattr(torch, "save", torn_save)
    with pytest.raises(OSError, match="No space left"):
        checkpoint.save(path, {"iteration": 2, "weights": torch.zeros(3)})
    with pytest.raises(OSError):
        checkpoint.save(tmp_path / "checkpoints" / "best.pt", {"iteration": 2})
    assert path.read_bytes() == before
    assert [p.name for p in path.parent.iterdir()] == ["last.pt"]  # no temp file, no best.pt
    monkeypatch.setattr(torch, "save", real_save)
    data = checkpoint.load(path)
    assert data["iteration"] == 1 and torch.equal(data["weights"], torch.ones(3))
    assert data["format"] == checkpoint.FORMAT


def test_summary_write_is_atomic_when_writing_fails(tmp_path: Path) -> None:
    """summary.json is written like a checkpoint: a failed dump keeps the old file and leaves
    no temp file behind."""
    from ppo_cli.files import write_json

    path = tmp_path / "summary.json"
    write_json(path, {"x": 1})
    with pytest.raises(TypeError):
        write_json(path, {"x": object()})
    assert json.loads(path.read_text()) == {"x": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def testbest_on_disk(tmp_path: Path) -> None:
    """Resume keeps the better of last.pt's best record and the one best.pt holds."""
    best = tmp_path / "best.pt"
    mine = {"step": 512, "return_mean": 20.0}
    assert best_on_disk(best, mine) is mine  # no best.pt
    assert best_on_disk(best, None) is None
    checkpoint.save(best, {"progress": {"best": {"step": 768, "return_mean": 30.0}}})
    assert best_on_disk(best, mine) == {"step": 768, "return_mean": 30.0}
    assert best_on_disk(best, None) == {"step": 768, "return_mean": 30.0}
    assert best_on_disk(best, {"step": 1024, "return_mean": 31.0})["step"] == 1024
    assert best_on_disk(best, {"step": 1024, "return_mean": 30.0})["step"] == 1024  # a tie
    checkpoint.save(best, {"progress": {"best": None}})
    assert best_on_disk(best, mine) is mine
    best.write_bytes(b"PK\x03\x04 torn")  # unreadable (copied half, say): ignored
    assert best_on_disk(best, mine) is mine


@pytest.mark.slow
def test_resume_removes_stale_temp_files_and_keeps_a_better_best(tmp_path: Path,
                                                                 tiny) -> None:
    """A killed run may leave a save's temp file, and a best.pt newer (and better) than its
    last.pt: resume removes the first and keeps the second."""
    run = tmp_path / "run"
    train(tiny(), run)
    ckpts = run / "checkpoints"
    stale = [ckpts / ".last.pt.k1ll3d.tmp", ckpts / ".iter_000006.pt.x.tmp"]
    for p in stale:
        p.write_bytes(b"half a checkpoint")
    (ckpts / "notes.tmp").write_text("not ours")
    better = checkpoint.load(ckpts / "best.pt")
    better["progress"]["best"] = {**better["progress"]["best"], "return_mean": 1e6}
    checkpoint.save(ckpts / "best.pt", {k: v for k, v in better.items() if k != "format"})
    summary = train(tiny(total_timesteps=2048), run, checkpoint.load(ckpts / "last.pt"))
    assert summary["total_timesteps"] == 2048
    assert not any(p.exists() for p in stale) and (ckpts / "notes.tmp").exists()
    assert not list(ckpts.glob(".*.tmp"))
    assert summary["best_eval"]["return_mean"] == 1e6
    assert checkpoint.load(ckpts / "best.pt")["progress"]["best"]["return_mean"] == 1e6


def test_target_kl_stops_the_epochs_early() -> None:
    """algo.target_kl: once a minibatch's approx KL exceeds it, that step and the rest of
    the update are skipped; ppo_update reports the full epochs done and early_stop."""
    torch.manual_seed(0)
    agent = ActorCritic(3, 3, 1, gym.spaces.Discrete(2), ModelConfig())
    n = 64
    obs = torch.randn(n, 3)
    with torch.no_grad():
        dist = agent.dist(obs)
        actions = dist.sample()
        batch = Batch(actor_in=obs, critic_in=obs, actions=actions,
                      logprobs=dist.log_prob(actions), advantages=torch.randn(n),
                      returns=torch.randn(n), values=torch.zeros(n), mask=torch.ones(n))

    def run(target_kl: float | None) -> tuple[dict, int]:
        a = copy.deepcopy(agent)
        opt = torch.optim.Adam(a.parameters(), lr=1e-2)
        steps = []
        real_step = opt.step
        opt.step = lambda *args, **kw: (steps.append(1), real_step(*args, **kw))[1]
        algo = AlgoConfig(update_epochs=4, num_minibatches=4, target_kl=target_kl)
        out = ppo_update(a, opt, batch, algo, 0.2, torch.Generator().manual_seed(0))
        return out, len(steps)

    full, steps = run(None)
    assert (full["epochs"], full["early_stop"], steps) == (4.0, 0.0, 16)
    assert run(1e9)[0]["epochs"] == 4.0
    # the first step's KL is 0 (the ratio is 1); after it the policy has moved
    stopped, steps = run(1e-9)
    assert (stopped["epochs"], stopped["early_stop"], steps) == (0.0, 1.0, 1)
    assert stopped["approx_kl"] == 0.0  # the means are over the steps taken


@pytest.mark.slow
def test_target_kl_in_training_logs_the_epochs_done(tmp_path: Path, tiny) -> None:
    train(tiny(**{"algo.target_kl": 1e-9, "eval.every": 0}), tmp_path / "kl")
    train(tiny(**{"eval.every": 0}), tmp_path / "full")
    assert [v for _, v in read_scalars(tmp_path / "kl")["losses/update_epochs"]] == [0.0] * 4
    assert [v for _, v in read_scalars(tmp_path / "full")["losses/update_epochs"]] == [4.0] * 4


@pytest.mark.slow
def test_lr_and_clip_annealing(tmp_path: Path, tiny, monkeypatch) -> None:
    """anneal_lr / anneal_clip: iteration i of N uses lr * (1 - (i - 1) / N) (logged as
    charts/learning_rate, and what Adam uses) and clip_coef * (1 - (i - 1) / N); a resume
    with a larger total_timesteps recomputes the schedule over the new total."""
    used: list[tuple[float, float | None]] = []
    original = learner_module.ppo_update

    def ppo_update(agent, optimizer, batch, algo, clip_coef, generator, check=None,
                   world=None, loss_fn=None):
        used.append((optimizer.param_groups[0]["lr"], clip_coef))
        return original(agent, optimizer, batch, algo, clip_coef, generator)

    monkeypatch.setattr(learner_module, "ppo_update", ppo_update)
    lr, clip = 1e-3, 0.3
    common = {"algo.lr": lr, "algo.clip_coef": clip, "eval.every": 0, "checkpoint.every": 0}
    run = tmp_path / "anneal"
    train(tiny(**common, **{"algo.anneal_lr": True, "algo.anneal_clip": True}), run)
    expected = [(lr * (1 - (i - 1) / 4), clip * (1 - (i - 1) / 4)) for i in range(1, 5)]
    assert used == [pytest.approx(e) for e in expected]
    logged = read_scalars(run)["charts/learning_rate"]
    assert [s for s, _ in logged] == [256, 512, 768, 1024]
    assert [v for _, v in logged] == pytest.approx([e[0] for e in expected], rel=1e-6)

    used.clear()
    data = checkpoint.load(run / "checkpoints" / "last.pt")
    train(tiny(**common, **{"algo.anneal_lr": True, "algo.anneal_clip": True,
                            "total_timesteps": 2048}), run, data)
    expected = [(lr * (1 - (i - 1) / 8), clip * (1 - (i - 1) / 8)) for i in range(5, 9)]
    assert used == [pytest.approx(e) for e in expected]

    used.clear()
    train(tiny(**common, **{"algo.anneal_lr": False, "algo.anneal_clip": False}),
          tmp_path / "constant")
    assert used == [(lr, clip)] * 4
    assert [v for _, v in read_scalars(tmp_path / "constant")["charts/learning_rate"]] == (
        pytest.approx([lr] * 4))


@pytest.mark.slow
def test_target_return_and_reached(tmp_path: Path, tiny) -> None:
    """summary.json's reached: the env step of the first periodic evaluation whose return
    met eval.target_return; null when none did, or with no target."""
    common = {"eval.every": 1, "checkpoint.every": 0, "seed": 3}
    free = train(tiny(**common), tmp_path / "free")
    assert free["target_return"] is None and free["reached"] is None
    returns = [e["return_mean"] for e in free["evals"]]
    assert len(set(returns)) > 1  # not all equal, so the first that meets a target matters
    top = max(returns)
    first_top = free["evals"][returns.index(top)]["step"]
    met = train(tiny(**common, **{"eval.target_return": top}), tmp_path / "met")
    assert [e["return_mean"] for e in met["evals"]] == returns  # the same seeded run
    assert met["target_return"] == top and met["reached"] == first_top
    assert 0.0 < met["reached_time_s"] <= met["wall_time_s"]
    low = train(tiny(**common, **{"eval.target_return": min(returns)}), tmp_path / "low")
    assert low["reached"] == 256  # the first evaluation
    missed = train(tiny(**common, **{"eval.target_return": top + 1}), tmp_path / "missed")
    assert missed["reached"] is None and missed["reached_time_s"] is None
