"""Every env x algo preset composes, passes the typed schema and validates."""

from __future__ import annotations

import importlib.metadata
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from ppo_cli.cli import presets
from ppo_cli.config import TrainConfig
from ppo_cli.errors import ConfigError
from tests.conftest import REPO, compose_cfg

ENVS = presets("env")
ALGOS = presets("algo")
# presets that need a value from the command line
REQUIRED = {"gym": ["env.id=Acrobot-v1"], "pettingzoo": ["env.id=mpe2.simple_v3"],
            "vmas": ["env.id=navigation"], "aec": ["env.id=pettingzoo.classic.tictactoe_v3"]}
# turn-based games (env.family=aec) take no recurrent policy: algo=rmappo is refused there
GAMES = {e for e in ENVS
         if "\nfamily: aec\n" in (REPO / "configs" / "env" / f"{e}.yaml").read_text()}


@pytest.mark.parametrize("algo", ALGOS)
@pytest.mark.parametrize("env", ENVS)
@pytest.mark.slow
def test_preset_composes_and_validates(env: str, algo: str) -> None:
    if env in GAMES and algo == "rmappo":
        with pytest.raises(ConfigError, match="model.recurrent=gru: not with env.family=aec"):
            compose_cfg([f"env={env}", f"algo={algo}", *REQUIRED.get(env, [])])
        return
    cfg = compose_cfg([f"env={env}", f"algo={algo}", *REQUIRED.get(env, [])])
    assert cfg.env.name == env
    assert cfg.algo.name == algo
    assert cfg.num_iterations >= 1


def test_presets_exist() -> None:
    assert {"cartpole", "cartpole_v0", "gym"} <= set(ENVS)
    assert {"ppo", "a2c"} <= set(ALGOS)


def test_tuned_files_name_existing_presets() -> None:
    for name in presets("tuned"):
        if name.startswith("_"):  # a shared base that tuned files chain, not a pair
            continue
        algo, _, env = name.partition("_")
        assert algo in ALGOS and env in ENVS, name


def leaves(node: object, prefix: str = "") -> list[tuple[str, object]]:
    """``(dotted key, value)`` of every leaf of a nested dict."""
    if not isinstance(node, dict):
        return [(prefix, node)]
    return [kv for k, v in node.items() for kv in leaves(v, f"{prefix}{k}.")]


TUNED = [name for name in presets("tuned") if not name.startswith("_")]


@pytest.mark.parametrize("name", TUNED)
@pytest.mark.slow
def test_a_tuned_pair_composes_to_what_its_file_says(name: str) -> None:
    """Each key that configs/tuned/<algo>_<env>.yaml sets is the composed run's value (a key
    that the schema renamed, or that a later default overrides, fails here)."""
    from omegaconf import OmegaConf

    def get_key(node: object, key: str) -> object:
        for part in key.split("."):
            node = node[part] if isinstance(node, dict) else getattr(node, part)
        return node

    algo, _, env = name.partition("_")
    raw = OmegaConf.to_container(OmegaConf.load(REPO / "configs" / "tuned" / f"{name}.yaml"))
    assert isinstance(raw, dict)
    raw.pop("defaults", None)
    cfg = compose_cfg([f"env={env}", f"algo={algo}", *REQUIRED.get(env, [])])
    for key, value in leaves(raw):
        key = key.rstrip(".")
        assert get_key(cfg, key) == value, f"{name}: {key}"


@pytest.mark.slow
def test_tuned_values_apply_to_their_pair_only() -> None:
    """configs/tuned/<algo>_<env>.yaml applies when that pair is chosen, and only then."""
    schema = TrainConfig()
    ppo = compose_cfg(["env=cartpole", "algo=ppo"])  # configs/tuned/ppo_cartpole.yaml
    assert (ppo.env.vectorization, ppo.env.num_envs) == ("native", 64)
    assert (ppo.algo.lr, ppo.algo.num_steps, ppo.algo.update_epochs) == (1e-3, 16, 8)
    assert ppo.algo.anneal_clip and (ppo.algo.gamma, ppo.algo.gae_lambda) == (0.98, 0.8)
    assert ppo.eval.target_return == 475
    # ~tuned: the pair's tuned file left out, the presets' own values
    untuned = compose_cfg(["env=cartpole", "algo=ppo", "~tuned"])
    assert (untuned.env.vectorization, untuned.algo.lr) == ("sync", 2.5e-4)
    a2c = compose_cfg(["env=cartpole", "algo=a2c"])  # configs/tuned/a2c_cartpole.yaml
    assert (a2c.env.num_envs, a2c.total_timesteps, a2c.algo.lr) == (8, 200000, 7e-4)
    # a pair with no tuned file: the presets and the schema's defaults
    plain = compose_cfg(["env=cartpole", "algo=ippo"])
    assert (plain.env.vectorization, plain.env.num_envs) == ("sync", schema.env.num_envs)
    assert plain.algo.lr == 7e-4 and plain.eval.target_return is None  # algo/mappo.yaml's
    assert plain.total_timesteps == schema.total_timesteps
    # a tuned file that chains a shared base (mappo_simple_tag -> _mpe_150k), then its own
    tag = compose_cfg(["env=simple_tag", "algo=mappo"])
    assert (tag.algo.lr, tag.algo.num_steps, tag.algo.gamma, tag.algo.ent_coef) == (
        1e-3, 50, 0.95, 0.0)
    assert tag.model.activation == "relu"
    # the base keeps the loss and clipping details these presets were measured with, whatever
    # algo/mappo.yaml's own values are
    for env, algo in (("simple_tag", "mappo"), ("simple_adversary", "mappo"),
                      ("simple_speaker_listener", "mappo"), ("simple_spread_continuous", "mappo"),
                      ("multiwalker", "mappo"), ("simple_spread", "ippo")):
        a = compose_cfg([f"env={env}", f"algo={algo}"]).algo
        assert (a.max_grad_norm, a.separate_grad_clip, a.value_loss, a.clip_vloss) == (
            0.5, False, "mse", False), env


def test_command_line_overrides_win_over_tuned_values() -> None:
    cfg = compose_cfg(["env=cartpole", "algo=ppo", "algo.lr=0.123", "seed=7",
                       "env.num_envs=3", "eval.target_return=null"])
    assert cfg.algo.lr == 0.123
    assert cfg.seed == 7
    assert cfg.env.num_envs == 3 and cfg.eval.target_return is None
    # the tuned values not given on the command line still apply
    assert cfg.env.vectorization == "native" and cfg.algo.num_steps == 16


@pytest.mark.e2e
def test_configs_found_after_a_non_editable_install(tmp_path: Path) -> None:
    """Slow-ish (about 10-20 s: builds and installs a wheel). The configs ship inside the
    package: a wheel installed into a plain folder finds its presets from any directory."""
    # setuptools: the build backend, no build isolation. Looked up by their installed metadata:
    # importlib.util.find_spec("pip") would run setuptools' distutils hack's pip hook, which
    # turns the hack off for the rest of the process, and a later torch.compile in the same
    # process then fails on importing setuptools (AssertionError: .../distutils/core.py).
    for needed in ("pip", "setuptools"):
        try:
            importlib.metadata.version(needed)
        except importlib.metadata.PackageNotFoundError:
            pytest.skip(f"{needed} is not installed")
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / name, src / name)
    for name in ("ppo_cli", "configs"):
        shutil.copytree(REPO / name, src / name,
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    wheels, target, cwd = tmp_path / "wheels", tmp_path / "site", tmp_path / "elsewhere"
    cwd.mkdir()
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run([*pip, "wheel", "--no-deps", "--no-build-isolation", str(src), "-w",
                    str(wheels)], check=True, capture_output=True, timeout=300)
    (wheel,) = wheels.glob("ppo_cli-*.whl")
    subprocess.run([*pip, "install", "--no-deps", "--target", str(target), str(wheel)],
                   check=True, capture_output=True, timeout=300)
    script = (
        "import json, ppo_cli, ppo_cli.cli as c\n"
        "from hydra import compose, initialize_config_dir\n"
        "c.register_schema()\n"
        "with initialize_config_dir(str(c.config_dir()), version_base=None):\n"
        "    cfg = compose('config', overrides=['env=simple_spread', 'algo=mappo'])\n"
        "print(json.dumps({'package': ppo_cli.__file__, 'configs': str(c.config_dir()),\n"
        "    'groups': {g: c.presets(g) for g in ('env', 'algo', 'model', 'tuned')},\n"
        "    'env_id': cfg.env.id, 'lr': cfg.algo.lr}))\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run([sys.executable, "-c", script], cwd=cwd, capture_output=True,
                         text=True, timeout=120, env={**env, "PYTHONPATH": str(target)})
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout.strip().splitlines()[-1])
    assert Path(info["package"]).resolve().is_relative_to(target.resolve())
    configs = Path(info["configs"]).resolve()
    assert configs.is_relative_to(target.resolve()), info["configs"]
    assert (configs / "config.yaml").is_file()
    assert info["groups"] == {g: presets(g) for g in ("env", "algo", "model", "tuned")}
    # the tuned file for (mappo, simple_spread) came from the installed package too
    assert info["env_id"] == "mpe2.simple_spread_v4" and info["lr"] == 1e-3


def test_a2c_is_unclipped_single_step() -> None:
    cfg = compose_cfg(["algo=a2c"])
    assert cfg.algo.clip_coef is None
    assert cfg.algo.update_epochs == 1 and cfg.algo.num_minibatches == 1


def test_env_kwargs_accept_new_keys_without_plus() -> None:
    cfg = compose_cfg(["env=pettingzoo", "env.id=mpe2.simple_reference_v3",
                       "env.kwargs.max_cycles=25"])
    assert cfg.env.kwargs == {"max_cycles": 25}
    cfg = compose_cfg(["env=simple_spread", "env.kwargs.N=4"])
    assert cfg.env.kwargs["N"] == 4 and cfg.env.kwargs["max_cycles"] == 25


def test_simple_spread_sees_every_landmark_and_agent_nearest_first_for_any_n() -> None:
    """The neighbour caps of env=simple_spread follow N (N landmarks, N - 1 other agents, none
    for one agent alone), so that no N hides an entity; null gives mpe2's world order back."""
    for n in (2, 3, 5):
        kwargs = compose_cfg(["env=simple_spread", f"env.kwargs.N={n}"]).env.kwargs
        assert (kwargs["num_landmark_neighbors"], kwargs["num_agent_neighbors"]) == (n, n - 1)
    kwargs = compose_cfg(["env=simple_spread", "env.kwargs.N=1"]).env.kwargs
    assert (kwargs["num_landmark_neighbors"], kwargs["num_agent_neighbors"]) == (1, None)
    kwargs = compose_cfg(["env=simple_spread", "env.kwargs.num_landmark_neighbors=null",
                          "env.kwargs.num_agent_neighbors=null"]).env.kwargs
    assert kwargs["num_landmark_neighbors"] is None and kwargs["num_agent_neighbors"] is None


def test_a_bad_value_under_an_interpolation_is_one_line(capsys: pytest.CaptureFixture) -> None:
    from ppo_cli.cli import main

    with pytest.raises(SystemExit) as e:
        main(["env=simple_spread", "algo=mappo", "env.kwargs.N=three"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "env.kwargs" in err[0] and "'three'" in err[0], err


# the seed paper's budgets in env steps (its iterations x episodes x episode length)
PAPER = {"paper_cartpole_ppo": ("cartpole_v0", "ppo", 200_000),
         "paper_cartpole_a2c": ("cartpole_v0", "a2c", 200_000),
         "paper_simple_ppo": ("simple", "ppo", 25_000),
         "paper_spread_mappo": ("simple_spread", "mappo", 150_000),
         "paper_spread_transfer": ("simple_spread", "mappo", 150_000)}


@pytest.mark.parametrize("name", presets("experiment"))
def test_experiment_composes_at_the_papers_budget(name: str) -> None:
    cfg = compose_cfg([f"experiment={name}", "seed=3"])
    env, algo, steps = PAPER[name]
    assert (cfg.env.name, cfg.algo.name, cfg.total_timesteps) == (env, algo, steps)
    assert cfg.eval.every > 0 and cfg.num_iterations // cfg.eval.every >= 40  # a curve
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from ppo_cli.cli import config_dir

    GlobalHydra.instance().clear()
    with initialize_config_dir(str(config_dir()), version_base=None):
        hydra_cfg = compose("config", overrides=[f"experiment={name}"], return_hydra_config=True)
    assert str(hydra_cfg.hydra.sweeper.params.seed) == "0,1,2,3,4"
    assert hydra_cfg.hydra.sweep.dir == f"outputs/paper/{name.removeprefix('paper_')}"


def test_paper_experiments_are_all_there() -> None:
    assert set(presets("experiment")) == set(PAPER)


def test_transfer_experiment_maps_name_real_features() -> None:
    from ppo_cli.transfer import parse_slice

    cfg = compose_cfg(["experiment=paper_spread_transfer", "seed=3"])
    source = compose_cfg(["experiment=paper_simple_ppo", "seed=3"])
    assert cfg.init_from == "outputs/paper/simple_ppo/s3"  # seed k starts from Simple seed k
    for target, src in cfg.transfer.obs_map.items():
        t = parse_slice(target, cfg.env.obs_features, 18, "t")
        s = parse_slice(src, source.env.obs_features, 4, "s")
        assert t.stop - t.start == s.stop - s.start
    for target, src in cfg.transfer.state_map.items():
        t = parse_slice(target, cfg.env.state_features, 54, "t")
        s = parse_slice(src, source.env.obs_features, 4, "s")
        assert t.stop - t.start == s.stop - s.start
    assert cfg.model == source.model  # hidden layers that copy one to one


def test_checking_one_config_leaves_the_next_its_own_defaults() -> None:
    """from_omegaconf merges into one schema node built once per process: a check must not
    change it, or one run's values would leak into the next config checked."""
    from ppo_cli.config import TrainConfig, from_omegaconf

    first = from_omegaconf({"algo": {"lr": 0.5}, "env": {"num_envs": 3, "kwargs": {"N": 7}}})
    assert first.algo.lr == 0.5 and first.env.num_envs == 3 and first.env.kwargs == {"N": 7}
    second = from_omegaconf({})
    assert second.to_dict() == TrainConfig().to_dict()
