"""ppo-eval: a trained run's agents (and the random policy) on seeded episodes, JSON and video."""

from __future__ import annotations

import dataclasses
import json
import signal
from pathlib import Path

import numpy as np
import pytest
import torch

from ppo_cli.errors import ConfigError
from ppo_cli.eval_cli import EvalArgs, parse
from ppo_cli.train import train
from tests.conftest import compose_cfg, run_tool, run_tool_process


def frames_of(path: Path) -> np.ndarray:
    import imageio.v3 as iio

    return np.asarray(iio.imread(path))


def assert_real_video(path: Path) -> None:
    """Frames that show something: more than one colour, and not all the same frame."""
    frames = frames_of(path)
    assert frames.ndim == 4 and frames.shape[0] > 5 and frames.shape[-1] == 3
    assert len(np.unique(frames[0].reshape(-1, 3), axis=0)) >= 3  # agents, landmarks, ground
    assert frames.std(axis=0).max() > 10  # something moves
    assert not (frames[0] == frames[-1]).all()


@pytest.fixture(scope="module")
def cartpole_run(tmp_path_factory) -> Path:
    run_dir = tmp_path_factory.mktemp("cartpole")
    train(compose_cfg(["total_timesteps=4096", "progress=false", "eval.every=2",
                       "eval.final_episodes=7", "eval.best_episodes=5", "eval.num_envs=3",
                       "algo.norm_obs=true"]),
          run_dir)
    return run_dir


@pytest.mark.e2e
@pytest.mark.slow
def test_eval_matches_the_runs_final_evaluation_and_writes_json_and_video(
        cartpole_run: Path) -> None:
    """The last checkpoint, greedy, on the run's own seeded episodes, gives exactly the run's
    final evaluation: the model and its saved observation statistics are the run's."""
    summary = json.loads((cartpole_run / "summary.json").read_text())
    p = run_tool_process("ppo-eval", [str(cartpole_run), "checkpoint=last", "episodes=7", "seed=0",
                              "video=true", "video.episodes=1", "video.fps=25"], cartpole_run)
    assert p.returncode == 0, p.stderr
    (path,) = (cartpole_run / "evals").glob("last_greedy_*.json")
    report = json.loads(path.read_text())
    final = summary["final_eval"]
    assert report["result"]["episode_return_sum"]["mean"] == pytest.approx(final["return_mean"])
    assert report["result"]["episode_return_sum"]["std"] == pytest.approx(final["return_std"])
    assert report["random_policy"]["episodes"] == 7
    spread = report["result"]["episode_return_sum"]
    assert spread["min"] <= spread["max"]
    assert report["global_step"] == summary["total_timesteps"]
    assert f"{final['return_mean']:.2f}" in p.stdout
    video = Path(report["video"])
    assert video.parent == cartpole_run / "videos" and video.suffix == ".mp4"
    assert_real_video(video)
    assert list((cartpole_run / "evals" / "tb").glob("events.out.tfevents.*"))


@pytest.mark.slow
def test_a_second_evaluation_never_overwrites_the_first(cartpole_run: Path) -> None:
    from ppo_cli.eval_cli import run

    args = EvalArgs(run_dir=str(cartpole_run), checkpoint="best", episodes=2, video=True,
                    video_episodes=1)
    first, second = run(args), run(args)  # within the same second: the same time stamp
    for key in ("json", "video"):
        assert first[key] != second[key]
        assert Path(first[key]).is_file() and Path(second[key]).is_file()
    assert json.loads(Path(first["json"]).read_text())["checkpoint"].endswith("best.pt")


@pytest.mark.slow
def test_random_policy_on_a_runs_env(cartpole_run: Path) -> None:
    from ppo_cli.eval_cli import run

    report = run(EvalArgs(run_dir=str(cartpole_run), policy="random", episodes=5))
    assert report["policy"] == "random" and report["checkpoint"] is None
    assert report["result"] == report["random_policy"]


@pytest.mark.slow
def test_a_preset_replaces_the_runs_env(spread_run: Path) -> None:
    """env=simple on a Simple Spread run: the preset's env, not Simple Spread's kwargs merged
    into it (N=3 would not build simple); its spaces then differ from the trained ones."""
    p = run_tool("ppo-eval", [str(spread_run), "env=simple"], spread_run)
    assert p.returncode == 2
    assert "agents ['agent_0'] differ from the trained agents" in p.stderr


@pytest.mark.slow
def test_random_policy_on_an_mpe_preset_with_video(tmp_path: Path) -> None:
    p = run_tool("ppo-eval", ["policy=random", "env=simple_spread", "episodes=4", "video=true",
                              "video.episodes=1", f"out={tmp_path / 'r'}"], tmp_path)
    assert p.returncode == 0, p.stderr
    (path,) = (tmp_path / "r" / "evals").glob("random_*.json")
    report = json.loads(path.read_text())
    assert report["env"] == "mpe2.simple_spread_v4" and report["checkpoint"] is None
    assert report["result"] == report["random_policy"]  # the same policy, the same episodes
    assert report["result"]["episode_return_sum"]["mean"] < -20
    assert_real_video(Path(report["video"]))


def test_gif_where_no_ffmpeg(tmp_path: Path, monkeypatch) -> None:
    from ppo_cli import video

    monkeypatch.setattr(video, "has_ffmpeg", lambda: False)
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 255, (32, 48, 3), dtype=np.uint8) for _ in range(4)]
    assert video.suffix() == ".gif"
    path = video.write(frames, tmp_path / f"clip{video.suffix()}", fps=10)
    back = frames_of(path)
    assert back.shape[0] == 4 and back.shape[1:3] == (32, 48)


@pytest.fixture(scope="module")
def spread_run(tmp_path_factory) -> Path:
    run_dir = tmp_path_factory.mktemp("spread")
    train(compose_cfg(["env=simple_spread", "algo=mappo", "total_timesteps=400",
                       "progress=false", "eval.every=0", "eval.final_episodes=2"]), run_dir)
    return run_dir


@pytest.mark.slow
def test_env_override_that_fits_and_one_that_does_not(spread_run: Path) -> None:
    ok = run_tool("ppo-eval", [str(spread_run), "episodes=2", "env.kwargs.local_ratio=0.9"],
                  spread_run)
    assert ok.returncode == 0, ok.stderr
    assert "trained return (sum)" in ok.stdout
    bad = run_tool("ppo-eval", [str(spread_run), "env.kwargs.N=4"], spread_run)
    assert bad.returncode == 2
    assert bad.stderr.strip().splitlines() == [
        "ppo-eval: error: env.id='mpe2.simple_spread_v4': agents ['agent_0', 'agent_1', "
        "'agent_2', 'agent_3'] differ from the trained agents ['agent_0', 'agent_1', 'agent_2']"]


@pytest.mark.slow
def test_space_mismatch_names_the_agent_and_space(spread_run: Path) -> None:
    bad = run_tool("ppo-eval", [str(spread_run), "env.kwargs.continuous_actions=true"],
                   spread_run)
    assert bad.returncode == 2
    (line,) = bad.stderr.strip().splitlines()
    assert line.startswith("ppo-eval: error: env.id='mpe2.simple_spread_v4': the action space "
                           "of agent_0 is Box(")
    assert "the agents were trained on Discrete(5)" in line


@pytest.mark.slow
def test_a_checkpoint_from_another_env_is_refused(cartpole_run: Path,
                                                  spread_run: Path) -> None:
    other = spread_run / "checkpoints" / "last.pt"
    p = run_tool("ppo-eval", [str(cartpole_run), f"checkpoint={other}"], cartpole_run)
    assert p.returncode == 2
    assert p.stderr.strip().splitlines() == [
        "ppo-eval: error: env.id='CartPole-v1': agents ['agent_0'] differ from the trained "
        "agents ['agent_0', 'agent_1', 'agent_2']"]


@pytest.mark.slow
def test_bad_input_one_line(tmp_path: Path, cartpole_run: Path) -> None:
    (tmp_path / "norun").mkdir()
    torn = tmp_path / "torn"
    (torn / "checkpoints").mkdir(parents=True)
    good = (cartpole_run / "checkpoints" / "last.pt").read_bytes()
    (torn / "checkpoints" / "last.pt").write_bytes(good[: len(good) // 2])
    cases = [
        ([str(tmp_path / "norun")], "no checkpoints/best.pt"),
        ([str(torn), "checkpoint=last"], "cannot read checkpoint"),
        ([str(cartpole_run), "episods=3"], "episods: unknown key; did you mean episodes?"),
        ([str(cartpole_run), "episodes=abc"], "episodes='abc': expected an integer"),
        ([str(cartpole_run), "deterministic=maybe"], "expected true or false"),
        ([str(cartpole_run), "checkpoint=/nope.pt"], "checkpoint='/nope.pt': no such file"),
        ([str(cartpole_run), "video=true", "video.fps=x"], "video.fps='x': expected an integer"),
        ([], "a run dir is required with policy=trained"),
        ([str(cartpole_run), "seed=-1"], "seed=-1: must be in [0, 2**31 - 1]"),
    ]
    for args, needle in cases:
        before = sorted(p.name for p in cartpole_run.rglob("*"))
        p = run_tool("ppo-eval", args, tmp_path)
        assert p.returncode == 2, (args, p.stderr)
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and needle in lines[0], (args, lines)
        assert sorted(p.name for p in cartpole_run.rglob("*")) == before


@pytest.mark.slow
def test_the_runs_own_evaluation_mode_is_the_default(tmp_path: Path) -> None:
    """A run that evaluates its sampled policy (eval.deterministic=false, as the pistonball
    preset does) is evaluated sampled by ppo-eval unless deterministic= says otherwise."""
    from ppo_cli.eval_cli import run

    train(compose_cfg(["total_timesteps=1024", "progress=false", "eval.every=0",
                       "eval.final_episodes=2", "eval.num_envs=2",
                       "eval.deterministic=false"]), tmp_path)
    default = run(EvalArgs(run_dir=str(tmp_path), checkpoint="last", episodes=2))
    greedy = run(parse([str(tmp_path), "checkpoint=last", "episodes=2", "deterministic=true"]))
    assert default["deterministic"] is False and "last_sampled_" in default["json"]
    assert greedy["deterministic"] is True and "last_greedy_" in greedy["json"]
    assert parse(["run"]).deterministic is None


@pytest.mark.slow
def test_sampled_periodic_evaluations_leave_the_training_alone(tmp_path: Path) -> None:
    """Sampled evaluation actions draw from a fork of torch's generator: a run that
    evaluates its sampled policy every iteration trains the same weights as one that never
    evaluates."""
    runs = {}
    for every in (0, 1):
        run_dir = tmp_path / f"every{every}"
        train(compose_cfg(["total_timesteps=3072", "progress=false", f"eval.every={every}",
                           "eval.episodes=2", "eval.best_episodes=2", "eval.final_episodes=2",
                           "eval.num_envs=2", "eval.deterministic=false"]), run_dir)
        data = torch.load(run_dir / "checkpoints" / "last.pt", weights_only=False)
        runs[every] = next(iter(data["groups"].values()))["model"]
    assert all(torch.equal(runs[0][k], runs[1][k]) for k in runs[0])


def test_parse() -> None:
    a = parse(["run", "episodes=1e2", "video=true", "video.episodes=3", "env.kwargs.N=4"])
    assert (a.run_dir, a.episodes, a.video, a.video_episodes) == ("run", 100, True, 3)
    assert a.env_overrides == ["env.kwargs.N=4"]
    with pytest.raises(ConfigError, match="video.fps=0: must be positive"):
        parse(["run", "video.fps=0"])
    with pytest.raises(ConfigError, match="policy='best': must be trained or random"):
        parse(["run", "policy=best"])


def test_best_policy_is_chosen_by_its_longer_score(tmp_path: Path, monkeypatch) -> None:
    """A periodic evaluation that beats the best score is extended to eval.best_episodes
    episodes, and replaces the best only if that longer score beats it: a lucky short
    evaluation does not make best.pt. (evaluate is scripted: screens and extensions by seed.)"""
    import ppo_cli.train as train_module
    from ppo_cli.checkpoint import load
    from ppo_cli.evaluate import EvalResult
    from tests.conftest import tiny_cartpole

    screens = iter([10.0, 8.0, 5.0, 9.0])  # the 2-episode periodic evaluations
    extensions = iter([2.0, 0.0, 9.0])  # episodes 2-3 of the candidates (evaluations 1, 2, 4)
    calls = []

    def scripted(policy, envs, episodes, seed, check=None, max_steps=None):
        kind = {0: "screen", 2: "extension"}.get(seed, "other") if episodes == 2 else "other"
        calls.append(kind)
        value = {"screen": lambda: next(screens), "extension": lambda: next(extensions),
                 "other": lambda: 0.0}[kind]()
        return EvalResult([value] * episodes, [value] * episodes, [1] * episodes,
                          [[value]] * episodes)

    import ppo_cli.evaluate as evaluate_module

    monkeypatch.setattr(evaluate_module, "evaluate", scripted)  # what the Evaluator runs
    cfg = tiny_cartpole(**{"eval.every": 1, "eval.best_episodes": 4, "checkpoint.every": 0})
    summary = train_module.train(cfg, tmp_path)
    assert [c for c in calls if c != "other"] == [
        "screen", "extension", "screen", "extension", "screen", "screen", "extension"]
    steps = [e["step"] for e in summary["evals"]]
    assert [e["return_mean"] for e in summary["evals"]] == [10.0, 8.0, 5.0, 9.0]
    # evaluation 1 scores (10+10+2+2)/4 = 6; evaluation 2 (8+8+0+0)/4 = 4 stays out;
    # evaluation 3 (5 < 6) is not a candidate; evaluation 4 scores 9
    assert summary["best_eval"]["step"] == steps[3]
    assert summary["best_eval"]["return_mean"] == 9.0 and summary["best_eval"]["episodes"] == 4
    assert load(tmp_path / "checkpoints" / "best.pt")["global_step"] == steps[3]


def test_episodes_an_env_never_ends_are_cut_at_eval_max_episode_steps(tmp_path: Path) -> None:
    """An env without a step limit of its own (a chain of 50 cells, 5 steps to walk: no
    policy reaches its end) evaluates to eval.max_episode_steps and says so, rather than
    forever; an episode the env ends in time is not cut."""
    from ppo_cli.cli import final_line
    from ppo_cli.envs import make_env
    from ppo_cli.evaluate import evaluate

    cfg = compose_cfg(["env=gym", "env.id=tests.envs_for_tests:ChainEnv", "+env.kwargs.length=50",
                       "total_timesteps=256", "env.num_envs=2", "algo.num_steps=64",
                       "progress=false", "eval.every=1", "eval.episodes=2",
                       "eval.final_episodes=3", "eval.max_episode_steps=5"])
    def hung(*_: object) -> None:
        raise TimeoutError("an evaluation ran on past eval.max_episode_steps")

    before = signal.signal(signal.SIGALRM, hung)
    signal.alarm(60)  # the run takes about a second; without the cut it would never end
    try:
        summary = train(cfg, tmp_path / "run")
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, before)
    for key in ("final_eval_greedy", "final_eval_sampled", "random_policy", "best_final_eval"):
        e = summary[key]
        assert e["episodes_cut"] == 3 and e["episode_length_mean"] == 5, (key, e)
        assert e["terminated_rate"] == 0.0
    assert "3 of its episodes cut at eval.max_episode_steps before the env ended them" in (
        final_line(summary, tmp_path))

    out = run_tool("ppo-eval", [str(tmp_path / "run"), "episodes=2"], tmp_path)
    assert out.returncode == 0, out.stderr
    assert "trained: 2 of 2 episodes cut at eval.max_episode_steps before the env" in out.stdout
    assert "random: 2 of 2 episodes cut" in out.stdout
    report = json.loads(next((tmp_path / "run" / "evals").glob("*.json")).read_text())
    assert report["result"]["episodes_cut"] == 2

    short = compose_cfg(["env=gym", "env.id=tests.envs_for_tests:ChainEnv"]).env
    envs = [make_env(short)]

    def right(obs: np.ndarray, masks: np.ndarray | None) -> list[np.ndarray]:
        return [np.ones(len(obs), dtype=np.int64)]

    done = evaluate(right, envs, 2, 0, max_steps=3)  # 3 steps to the end of 4 cells
    assert done.cut == 0 and done.length == [3, 3] and done.terminated == [True, True]
    assert "episodes_cut" not in done.summary()
    cut = evaluate(right, envs, 2, 0, max_steps=2)
    assert cut.cut == 2 and cut.length == [2, 2] and cut.terminated == [False, False]


def test_a_preset_env_for_evaluation_keeps_the_runs_training_copies() -> None:
    """env=<preset> replaces the run's env, but not the number of training copies that the
    run's batch (total_timesteps, algo.num_steps) was checked with: a preset of 64 copies on
    a run of 4 x 64 steps and 256 in all is an env to evaluate on, not a batch too big."""
    from ppo_cli.config import TrainConfig
    from ppo_cli.eval_cli import env_config

    run = TrainConfig(total_timesteps=256, progress=False)
    run.env.num_envs, run.algo.num_steps = 4, 64
    cfg = env_config(run.to_dict(), "cartpole_v0", [])
    assert cfg.env.id == "CartPole-v0" and cfg.env.num_envs == 4
    assert env_config(run.to_dict(), "cartpole_v0", ["env.num_envs=2"]).env.num_envs == 2


def test_a_video_that_cannot_be_made_keeps_the_evaluation(tmp_path: Path) -> None:
    """An env without rgb_array rendering fails the video in one line; the episodes already
    played are written (evals/*.json), and the line says where."""
    p = run_tool("ppo-eval", ["policy=random", "env=gym", "env.id=tests.envs_for_tests:ChainEnv",
                              "episodes=2", "video=true"], tmp_path)
    assert p.returncode == 2
    line = p.stderr.strip()
    assert "render_mode" in line and "(the evaluation, without its video: " in line, line
    written = list(tmp_path.rglob("evals/*.json"))
    assert len(written) == 1 and str(written[0]) in line
    report = json.loads(written[0].read_text())
    assert report["result"]["episodes"] == 2 and report["video"] is None


@pytest.mark.slow
def test_a_video_cuts_its_episodes_where_the_evaluation_does() -> None:
    """eval.max_episode_steps cuts an evaluation episode there: the video's episode too
    (simple_spread's own end is 25 steps; cut at 10, each episode is 11 frames)."""
    from ppo_cli import video
    from ppo_cli.envs import make_env
    from ppo_cli.evaluate import random_policy

    cfg = compose_cfg(["env=simple_spread"]).env
    env = make_env(dataclasses.replace(cfg, kwargs={**cfg.kwargs, "render_mode": "rgb_array"}))
    try:
        policy = random_policy([env.action_spaces[a] for a in env.agents], 0)
        assert len(video.record(policy, env, 2, seed=0)) == 2 * 26
        assert len(video.record(policy, env, 2, seed=0, max_steps=10)) == 2 * 11
    finally:
        env.close()
