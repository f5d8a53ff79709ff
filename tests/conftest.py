from __future__ import annotations

import gc
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from ppo_cli.config import TrainConfig, validate

REPO = Path(__file__).resolve().parent.parent
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")


# Hypothesis: the test command runs every example a property test asks for; the dev loop
# (pytest -m "not slow") a tenth of them. HYPOTHESIS_PROFILE=full|dev chooses either way.
PROFILE = {"name": "full"}


def pytest_configure(config: pytest.Config) -> None:
    dev = "not slow" in (config.getoption("markexpr") or "")
    PROFILE["name"] = os.environ.get("HYPOTHESIS_PROFILE", "dev" if dev else "full")
    # one torch thread per test process, as a run uses (torch_threads=1): tests that call
    # torch outside a run (a batched VMAS evaluation) would otherwise spin a thread per core
    # beside the other xdist worker's
    import torch

    torch.set_num_threads(1)
    # a tenth of the collector's full passes: each scans the whole heap of a test process
    # (torch, Hydra, the envs' modules, well over a million objects), about 0.1-0.3 s; with
    # the default (one per 10 passes of the middle generation) they took 12-16 s of each
    # xdist worker's 296 s, and their objects still go when a full pass comes
    gc.set_threshold(700, 10, 100)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """A test that runs a command as a process of its own is slow too: the dev loop
    (``pytest -m "not slow"``) leaves out every process, training and learning bar."""
    for item in items:
        if item.get_closest_marker("e2e") and not item.get_closest_marker("slow"):
            item.add_marker(pytest.mark.slow)


def examples(n: int) -> int:
    """How many examples a property test that asks for ``n`` runs under this profile."""
    return n if PROFILE["name"] == "full" else max(10, n // 10)


def ppo_train_cmd() -> list[str]:
    """The installed console script (beside this interpreter), else the module."""
    script = Path(sys.executable).parent / "ppo-train"
    if script.exists():
        return [str(script)]
    found = shutil.which("ppo-train")
    return [found] if found else [sys.executable, "-m", "ppo_cli.cli"]


def run_cli_process(args: list[str], cwd: Path, timeout: float = 300, **kw
                    ) -> subprocess.CompletedProcess:
    """``ppo-train args`` as a process of its own: for what needs one (a kill, the launchers'
    workers, the console script itself)."""
    env = {**os.environ, "HYDRA_FULL_ERROR": "0", "SDL_VIDEODRIVER": "dummy",
           "PYTHONPATH": str(REPO)}
    return subprocess.run([*ppo_train_cmd(), *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env=env, **kw)


def run_tool_process(tool: str, args: list[str], cwd: Path, timeout: float = 300
                     ) -> subprocess.CompletedProcess:
    """``ppo-eval`` / ``ppo-plot`` / ``ppo-summary`` as a process of its own (the console
    script, else the module)."""
    script = Path(sys.executable).parent / tool
    module = TOOLS[tool]
    cmd = [str(script)] if script.exists() else [sys.executable, "-m", module]
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "PYTHONPATH": str(REPO)}
    return subprocess.run([*cmd, *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env=env)


TOOLS = {"ppo-train": "ppo_cli.cli", "ppo-eval": "ppo_cli.eval_cli",
         "ppo-plot": "ppo_cli.plot_cli", "ppo-summary": "ppo_cli.summary_cli"}


def in_process(tool: str, args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    """A command's ``main(args)`` in this process, from ``cwd``, as a finished process would
    report it: exit code, stdout and stderr (the same code runs as in the console script,
    without paying the imports again)."""
    import contextlib
    import importlib
    import io
    import logging

    from hydra.core.global_hydra import GlobalHydra

    main = importlib.import_module(TOOLS[tool]).main
    out, err = io.StringIO(), io.StringIO()
    root = logging.getLogger()
    handlers, level, environ, here = root.handlers[:], root.level, dict(os.environ), os.getcwd()
    os.environ["HYDRA_FULL_ERROR"] = "0"
    GlobalHydra.instance().clear()
    code: int | str | None = 0
    try:
        os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                main([str(a) for a in args])
            except SystemExit as e:
                code = e.code
    finally:
        os.chdir(here)
        os.environ.clear()
        os.environ.update(environ)
        for h in root.handlers[:]:  # Hydra's job logging: console, errors and the run's file
            if h not in handlers:
                root.removeHandler(h)
                h.close()
        root.handlers[:], root.level = handlers, level
        GlobalHydra.instance().clear()
    rc = code if isinstance(code, int) else (0 if code is None else 1)
    if isinstance(code, str):
        err.write(code + "\n")
    return subprocess.CompletedProcess([tool, *args], rc, out.getvalue(), err.getvalue())


def run_cli(args: list[str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    """``ppo-train args`` in this process (see :func:`in_process`)."""
    return in_process("ppo-train", args, cwd)


def run_tool(tool: str, args: list[str], cwd: Path, timeout: float = 300
             ) -> subprocess.CompletedProcess:
    """``ppo-eval`` / ``ppo-plot`` / ``ppo-summary`` in this process."""
    return in_process(tool, args, cwd)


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
    cfg.eval.best_episodes = 2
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


def signal_at_step(monkeypatch: pytest.MonkeyPatch, step: int, signum: int,
                   times: int = 1) -> None:
    """A real signal to this process once the rollout reaches env step ``step``."""
    from ppo_cli import rollout as rollout_module

    real = rollout_module.Rollout._store

    def store(self, t, data):  # type: ignore[no-untyped-def]
        real(self, t, data)
        if self.run.global_step == step:
            for _ in range(times):
                os.kill(os.getpid(), signum)

    monkeypatch.setattr(rollout_module.Rollout, "_store", store)
