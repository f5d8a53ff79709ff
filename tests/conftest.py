from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from ppo_cli.config import TrainConfig, validate

REPO = Path(__file__).resolve().parent.parent


def ppo_train_cmd() -> list[str]:
    """The installed console script (beside this interpreter), else the module."""
    script = Path(sys.executable).parent / "ppo-train"
    if script.exists():
        return [str(script)]
    found = shutil.which("ppo-train")
    return [found] if found else [sys.executable, "-m", "ppo_cli.cli"]


def run_cli(args: list[str], cwd: Path, timeout: float = 300, **kw) -> subprocess.CompletedProcess:
    env = {**os.environ, "HYDRA_FULL_ERROR": "0", "SDL_VIDEODRIVER": "dummy",
           "PYTHONPATH": str(REPO)}
    return subprocess.run([*ppo_train_cmd(), *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env=env, **kw)


def run_tool(tool: str, args: list[str], cwd: Path, timeout: float = 300
             ) -> subprocess.CompletedProcess:
    """``ppo-eval`` / ``ppo-plot`` / ``ppo-summary`` as a subprocess (the console script, else
    the module)."""
    script = Path(sys.executable).parent / tool
    module = {"ppo-eval": "ppo_cli.eval_cli", "ppo-plot": "ppo_cli.plot_cli",
              "ppo-summary": "ppo_cli.summary_cli"}[tool]
    cmd = [str(script)] if script.exists() else [sys.executable, "-m", module]
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "PYTHONPATH": str(REPO)}
    return subprocess.run([*cmd, *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env=env)


def compose_cfg(overrides: list[str]) -> TrainConfig:
    """The config ``ppo-train <overrides>`` would run, composed in-process."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from ppo_cli.cli import config_dir, register_schema
    from ppo_cli.config import from_omegaconf

    GlobalHydra.instance().clear()
    register_schema()
    with initialize_config_dir(str(config_dir()), version_base=None):
        return from_omegaconf(compose("config", overrides=overrides))


def tiny_cartpole(**overrides) -> TrainConfig:
    """A CartPole run of a few iterations."""
    cfg = TrainConfig(total_timesteps=1024, progress=False)
    cfg.env.num_envs = 4
    cfg.algo.num_steps = 64
    cfg.eval.every = 2
    cfg.eval.episodes = 2
    cfg.eval.final_episodes = 3
    cfg.eval.num_envs = 2
    cfg.checkpoint.every = 2
    for key, value in overrides.items():
        obj = cfg
        *parents, last = key.split(".")
        for p in parents:
            obj = getattr(obj, p)
        setattr(obj, last, value)
    return validate(cfg)


@pytest.fixture
def tiny():
    return tiny_cartpole
