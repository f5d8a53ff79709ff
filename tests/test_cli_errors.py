"""Every mistake a new user makes gets one useful line: unknown keys with the closest real
ones, values of the wrong type with the expected type, required values, renamed env versions,
an env that raises during training. And a fuzz test over random bad overrides."""

from __future__ import annotations

import contextlib
import io
import json
import sys
from importlib.metadata import version
from pathlib import Path

import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ppo_cli import cli
from ppo_cli.config import CHOICES, EnvConfig
from ppo_cli.envs import make_env
from ppo_cli.errors import ConfigError
from ppo_cli.overrides import schema_types
from tests.conftest import compose_cfg, examples, run_cli, run_cli_process


def main_in_process(argv: list[str], monkeypatch: pytest.MonkeyPatch | None = None
                    ) -> tuple[int | str | None, str, str]:
    """``ppo-train argv`` up to the point where Hydra would start a run (which must not be
    reached): exit code, stdout and stderr."""
    out, err = io.StringIO(), io.StringIO()

    def no_run(*a, **k):  # noqa: ARG001
        raise AssertionError(f"ppo-train {' '.join(argv)} passed the checks and would train")

    saved = sys.argv
    import hydra

    real_main = hydra.main
    hydra.main = lambda *a, **k: (lambda f: no_run)  # type: ignore[assignment]
    sys.argv = ["ppo-train", *argv]
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            cli.main()
    except SystemExit as e:
        return e.code, out.getvalue(), err.getvalue()
    finally:
        sys.argv = saved
        hydra.main = real_main
    raise AssertionError("ppo-train returned without exiting")


def error_line(argv: list[str]) -> str:
    code, out, err = main_in_process(argv)
    lines = err.splitlines()
    assert code == 2, (argv, code, err)
    assert len(lines) == 1 and lines[0].startswith("ppo-train: error: "), err
    assert "Traceback" not in out + err
    return lines[0].removeprefix("ppo-train: error: ")


@pytest.mark.parametrize("argv", [["env=simple_spread"], ["env=tictactoe"]])
def test_a_step_limit_that_a_pettingzoo_env_would_not_apply_is_one_line(argv: list[str]
                                                                         ) -> None:
    # PettingZoo envs end their episodes by their own limit: the key is refused, not ignored
    line = error_line([*argv, "env.max_episode_steps=5"])
    assert line.startswith("env.max_episode_steps=5: not applied to env.family=")
    assert "env.kwargs.max_cycles" in line


def test_a_run_saved_with_a_step_limit_its_pettingzoo_env_never_applied_still_loads() -> None:
    # an older version took env.max_episode_steps there without effect: a resume or an
    # evaluation of such a run reads its config without it
    from ppo_cli.config import TrainConfig, saved_config
    from ppo_cli.runs import run_config

    saved = TrainConfig().to_dict()
    saved["env"].update(family="pettingzoo", id="mpe2.simple_v3", max_episode_steps=25)
    assert run_config({"config": saved}).env.max_episode_steps is None
    plain = TrainConfig().to_dict()
    plain["env"]["max_episode_steps"] = 25
    assert saved_config(plain) is plain


@pytest.mark.parametrize("argv,expected", [
    (["-m", "seed=1,2", "--cfg", "job"], "--cfg: prints the config of one run; leave out -m"),
    (["--cfg", "job", "algo.num_minibatches=0"], "algo.num_minibatches=0: must be positive"),
])
def test_printing_the_config_checks_it_as_a_run_would(argv: list[str], expected: str
                                                       ) -> None:
    assert error_line(argv).startswith(expected)


def test_tuned_null_names_how_to_leave_the_tuned_values_out() -> None:
    assert error_line(["tuned=null"]) == ("tuned=null: the (algo, env) pair's tuned values "
                                          "apply where their file exists; train without them "
                                          "with ~tuned")


@pytest.mark.parametrize("argv,expected", [
    (["algo.lrr=1e-3"], "algo.lrr: unknown key; did you mean algo.lr?"),
    (["+algo.lrr=1e-3"], "algo.lrr: unknown key; did you mean algo.lr?"),
    (["total_timestep=1000"], "total_timestep: unknown key; did you mean total_timesteps?"),
    (["lr=1e-3"], "lr: unknown key; did you mean algo.lr?"),
    (["algo.gama=0.9"], "did you mean algo.gamma?"),
    (["num_envs=8"], "did you mean env.num_envs or eval.num_envs?"),
    (["eval=3"], "eval: a section, not a key"),
])
def test_unknown_key_names_the_closest_keys(argv: list[str], expected: str) -> None:
    assert expected in error_line(argv)


@pytest.mark.parametrize("argv,expected", [
    (["algo.lr=abc"], "algo.lr='abc': expected a number, such as algo.lr=0.00025"),
    (["seed=abc"], "seed='abc': expected an integer, such as seed=1"),
    (["total_timesteps=1.5"], "total_timesteps=1.5: expected an integer"),
    (["model.actor_hidden=128"],
     "model.actor_hidden=128: expected a list of integers, such as model.actor_hidden=[64,64]"),
    (["algo.norm_adv=maybe"], "algo.norm_adv='maybe': expected true or false"),
    (["algo.target_kl=abc"], "algo.target_kl='abc': expected a number or null"),
    (["algo.lr=inf"], "algo.lr=inf: must be a finite number"),
])
def test_wrong_type_names_key_value_and_type(argv: list[str], expected: str) -> None:
    assert expected in error_line(argv)


@pytest.mark.parametrize("given_value,expected", [
    ("1e5", 100_000), ("1_000_000", 1_000_000), ("2.5e4", 25_000)])
def test_obvious_integers_are_accepted(given_value: str, expected: int) -> None:
    argv = cli.preflight([f"total_timesteps={given_value}"])
    assert compose_cfg(argv).total_timesteps == expected


def test_sweep_values_are_checked_and_converted() -> None:
    assert cli.preflight(["-m", "total_timesteps=1e4,2e4", "seed=1,2"]) == [
        "-m", "total_timesteps=10000,20000", "seed=1,2"]
    assert "seed='x'" in error_line(["-m", "seed=1,x"])


def test_hydra_flags_and_their_values_are_not_overrides() -> None:
    assert cli.override_positions(["--cfg", "job", "seed=2", "-m", "algo.lr=1e-3"]) == [2, 4]
    assert cli.override_positions(["--info", "defaults", "seed=2"]) == [2]


@pytest.mark.parametrize("env,form", [
    ("gym", "give a Gymnasium id (env.id=Acrobot-v1)"),
    ("pettingzoo", "give a PettingZoo env module (env.id=mpe2.simple_reference_v3)"),
])
@pytest.mark.slow
def test_open_env_presets_require_env_id(env: str, form: str) -> None:
    line = error_line([f"env={env}"])
    assert line.startswith(f"env.id: required with env={env}; ") and form in line
    assert "CartPole" not in line


def test_empty_resume_is_refused() -> None:
    assert error_line(["resume="]).startswith("resume='': give the run directory")


@pytest.mark.slow
def test_renamed_env_versions_name_what_is_installed() -> None:
    with pytest.raises(ConfigError) as e:
        make_env(EnvConfig(family="pettingzoo", id="mpe2.simple_spread_v3"))
    assert str(e.value) == (f"env.id='mpe2.simple_spread_v3': mpe2 {version('mpe2')} has "
                            "simple_spread_v4, not v3")
    with pytest.raises(ConfigError) as e:
        make_env(EnvConfig(family="pettingzoo", id="pettingzoo.sisl.multiwalker_v9"))
    assert f"pettingzoo {version('pettingzoo')} has multiwalker_v10, not v9" in str(e.value)
    with pytest.raises(ConfigError) as e:
        make_env(EnvConfig(family="pettingzoo", id="mpe2.simple_tag_v3:parallel_env"))
    assert "has simple_tag_v4, not v3" in str(e.value)
    with pytest.raises(ConfigError) as e:
        make_env(EnvConfig(id="CartPole-v2"))
    assert str(e.value) == (f"env.id='CartPole-v2': gymnasium {version('gymnasium')} has "
                            "CartPole-v0, CartPole-v1, not v2")
    with pytest.raises(ConfigError) as e:  # gone from the installed package: what it has
        make_env(EnvConfig(family="pettingzoo", id="pettingzoo.sisl.waterworld_v4"))
    assert str(e.value) == (f"env.id='pettingzoo.sisl.waterworld_v4': pettingzoo "
                            f"{version('pettingzoo')} has no pettingzoo.sisl.waterworld_v4 "
                            "(pettingzoo.sisl has multiwalker_v10, pursuit_v6)")
    with pytest.raises(ConfigError) as e:  # nothing like it in mpe2: its scenarios
        make_env(EnvConfig(family="pettingzoo", id="mpe2.no_such_scenario_v1"))
    assert f"mpe2 {version('mpe2')} has no mpe2.no_such_scenario_v1 (mpe2 has " in str(e.value)
    assert "simple_spread_v4" in str(e.value)
    with pytest.raises(ConfigError) as e:  # no such package: the import error itself
        make_env(EnvConfig(family="pettingzoo", id="no_such_package.scenario_v1"))
    assert "cannot import module (No module named 'no_such_package')" in str(e.value)


def needs_box2d(**kwargs: object) -> None:
    """A registered env whose module's engine is missing, as Gymnasium reports it."""
    import gymnasium as gym

    raise gym.error.DependencyNotInstalled('Box2D is not installed, you can install it by run '
                                           '`pip install swig` followed by `pip install '
                                           '"gymnasium[box2d]"`')


def test_a_missing_box2d_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    import gymnasium as gym

    monkeypatch.setitem(gym.registry, "NeedsBox2D-v0", gym.envs.registration.EnvSpec(
        "NeedsBox2D-v0", entry_point=needs_box2d))
    with pytest.raises(ConfigError) as e:
        make_env(EnvConfig(id="NeedsBox2D-v0"))
    assert str(e.value).startswith("env.id='NeedsBox2D-v0': a package it needs is not "
                                   "installed (Box2D is not installed")
    assert str(e.value).endswith("; install the extra: pip install 'ppo_cli[box2d]'")


TINY = ["env.num_envs=4", "algo.num_steps=64", "eval.every=2", "eval.episodes=2",
        "eval.final_episodes=3", "eval.best_episodes=2", "progress=false"]


@pytest.mark.slow
def test_first_line_says_the_steps_run_and_the_log_holds_the_messages(tmp_path: Path) -> None:
    run = tmp_path / "run"
    out = run_cli([*TINY, "total_timesteps=2000", f"hydra.run.dir={run}"], cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    first, *_, last = out.stdout.strip().splitlines()
    assert first == (f"ppo-train: CartPole-v1 (env=cartpole), algo=ppo, seed 1: 1792 env steps, "
                     "7 iterations of 256 (env.num_envs=4 x algo.num_steps=64); "
                     f"total_timesteps=2000 rounded down to whole iterations; run dir: {run}")
    assert json.loads((run / "summary.json").read_text())["total_timesteps"] == 1792
    log = (run / "ppo_train.log").read_text()
    assert first in log and last in log and last.startswith("final evaluation over 3 episodes")


@pytest.mark.parametrize("vectorization", [
    "sync", pytest.param("subprocess", marks=pytest.mark.e2e)])
@pytest.mark.slow
def test_env_that_raises_in_training_gives_one_line_log_and_checkpoint(
        tmp_path: Path, vectorization: str) -> None:
    """In process for sync copies; as a process of its own where the env raises in a worker
    process (the worker's traceback must reach the run's log)."""
    run = tmp_path / "run"
    runner = run_cli_process if vectorization == "subprocess" else run_cli
    out = runner([*TINY, "env=gym", "env.id=tests.envs_for_tests:FailingChainEnv",
                   "env.kwargs.fail_at=200", "env.max_episode_steps=20", "total_timesteps=2048",
                   "checkpoint.every=0", f"env.vectorization={vectorization}",
                   "env.num_workers=2", f"hydra.run.dir={run}"], cwd=tmp_path)
    assert out.returncode == 1
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    # each copy's 200th step: 3 iterations of 4 copies x 64 steps done, then 7 steps of 4
    assert lines[0] == (
        "ppo-train: error: env.id='tests.envs_for_tests:FailingChainEnv': step() raised "
        "ValueError: chain broke at its step 200 (at env step 796); traceback in "
        f"{run}/ppo_train.log; last checkpoint {run}/checkpoints/last.pt (continue with "
        f"resume={run})")
    assert "Traceback" not in out.stdout + out.stderr and "HYDRA_FULL_ERROR" not in out.stderr
    log = (run / "ppo_train.log").read_text()
    assert "Traceback" in log and "in step" in log and "chain broke at its step 200" in log
    if vectorization == "subprocess":
        assert "Traceback in the worker process" in log
    last = torch.load(run / "checkpoints" / "last.pt", weights_only=False)
    assert (last["iteration"], last["global_step"]) == (3, 768)


# --- fuzz: random bad overrides, each one line and exit code 2 ------------------------------

TYPES = schema_types()
NUMERIC = sorted(k for k, t in TYPES.items() if t in (int, float) or str(t) in (
    "int | None", "float | None"))
BOOLS = sorted(k for k, t in TYPES.items() if t is bool)
LISTS = sorted(k for k, t in TYPES.items() if str(t).startswith("list"))
# a list of numbers also refuses what is not a number in it; a list of strings (wandb.tags)
# takes any word, so only what is not a list is wrong for it
NUMBER_LISTS = sorted(k for k in LISTS if str(TYPES[k]) != "list[str]")
# the keys the README promises to refuse unless positive (not read from the code under test)
MUST_BE_POSITIVE = ("env.num_envs", "algo.lr", "algo.num_steps", "algo.num_minibatches",
                    "algo.update_epochs", "algo.adam_eps", "algo.max_grad_norm",
                    "algo.clip_obs", "algo.clip_reward", "eval.episodes", "eval.final_episodes",
                    "eval.num_envs", "eval.max_episode_steps", "total_timesteps",
                    "torch_threads", "algo.clip_coef", "algo.target_kl")
words = st.text("abcdefghijklmnopqrstuvwxyz", min_size=1, max_size=8)


@st.composite
def bad_override(draw: st.DrawFn) -> str:
    kind = draw(st.sampled_from(["unknown", "unknown_in_section", "number", "bool", "list",
                                 "choice", "range", "preset"]))
    if kind == "unknown":
        key = draw(words.filter(lambda w: w not in TYPES and w not in cli.GROUPS and
                                not w.startswith("hydra")))
        return f"{key}={draw(st.integers())}"
    if kind == "unknown_in_section":
        section = draw(st.sampled_from(["env", "algo", "model", "eval", "checkpoint"]))
        key = draw(words.filter(lambda w, s=section: f"{s}.{w}" not in TYPES and w not in (
            "kwargs", "groups")))
        return f"{section}.{key}={draw(st.integers(0, 9))}"
    if kind == "number":
        value = draw(st.sampled_from(["abc", "[1,2]", "{a:1}", "true", "1x"]))
        return f"{draw(st.sampled_from(NUMERIC))}={value}"
    if kind == "bool":
        return f"{draw(st.sampled_from(BOOLS))}={draw(st.sampled_from(['maybe', '2', '[1]']))}"
    if kind == "list":
        key = draw(st.sampled_from(LISTS))
        value = draw(st.sampled_from(["128", "abc", "[64,x]", "[1.5]"] if key in NUMBER_LISTS
                                     else ["128", "abc"]))
        return f"{key}={value}"
    if kind == "choice":
        key = draw(st.sampled_from(sorted(CHOICES)))
        value = draw(words.filter(lambda w, k=key: w not in CHOICES[k]))
        return f"{key}={value}"
    if kind == "range":
        key = draw(st.sampled_from([*MUST_BE_POSITIVE, "algo.gamma", "algo.gae_lambda"]))
        if key in ("algo.gamma", "algo.gae_lambda"):
            return f"{key}={draw(st.sampled_from(['1.5', '-0.1', '2', 'nan']))}"
        return f"{key}={draw(st.sampled_from(['0', '-1', '-0.5']))}"
    group = draw(st.sampled_from(["env", "algo", "model"]))
    return f"{group}={draw(words.filter(lambda w: w not in cli.presets(group)))}"


@settings(max_examples=examples(100), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(bad=bad_override(), good=st.lists(st.sampled_from(
    ["seed=3", "algo.lr=1e-3", "env.num_envs=2", "progress=false"]), max_size=2))
@pytest.mark.slow
def test_fuzz_bad_overrides_give_one_line_and_exit_2(bad: str, good: list[str]) -> None:
    error_line([*good, bad])


def _every_bad_value() -> list[str]:
    """Each schema key with a value of the wrong type or out of its range."""
    bad = [f"{k}=abc" for k in NUMERIC] + [f"{k}=maybe" for k in BOOLS]
    bad += [f"{k}=128" for k in LISTS] + [f"{k}=[0]" for k in NUMBER_LISTS] + ["logger=[0]"]
    bad += [f"{k}={v}" for k in MUST_BE_POSITIVE for v in ("0", "-1")]
    bad += [f"{k}=nope" for k in CHOICES]
    bad += [f"algo.{k}={v}" for k in ("gamma", "gae_lambda") for v in ("1.5", "-0.1")]
    bad += [f"{k}=-1" for k in ("eval.every", "checkpoint.every", "env.num_workers",
                                "env.max_episode_steps")]
    bad += ["seed=-1", "eval.seed=-1", "seed=2147483648"]  # numpy seeds from 0 to 2**32 - 1
    return bad


@pytest.mark.parametrize("bad", _every_bad_value())
@pytest.mark.slow
def test_every_key_refuses_a_bad_value_in_one_line(bad: str) -> None:
    key = bad.split("=", 1)[0]
    assert error_line([bad]).startswith(key)


def test_hydra_flags_may_follow_the_overrides(tmp_path: Path) -> None:
    """What ppo-train adds to Hydra's command line goes first, so ``OVERRIDES --cfg job``
    still prints the composed config (and trains nothing)."""
    out = run_cli(["algo=mappo", "env=simple_spread", "--cfg", "job"], cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "name: mappo" in out.stdout and "simple_spread_v4" in out.stdout
    assert not (tmp_path / "outputs").exists()
