"""``ppo-train``: the thin Hydra entry point over :func:`ppo_cli.train.train`.

Before Hydra starts a run, the command line is checked once (preset names, a dry compose,
the typed schema), so bad input gives one line and exit code 2 without creating a run dir.
"""

from __future__ import annotations

import re
import shutil
import sys
from pathlib import Path
from typing import Any

from ppo_cli.errors import ConfigError

GROUPS = ("env", "algo", "model", "experiment", "tuned")
EXIT_BAD_INPUT = 2


def config_dir() -> Path:
    """The YAML configs: inside the installed package, or beside it in a source checkout."""
    here = Path(__file__).resolve().parent
    for candidate in (here / "configs", here.parent / "configs"):
        if (candidate / "config.yaml").is_file():
            return candidate
    raise RuntimeError(f"ppo_cli configs not found beside {here}")


def presets(group: str) -> list[str]:
    return sorted(p.stem for p in (config_dir() / group).glob("*.yaml"))


def register_schema() -> None:
    from hydra.core.config_store import ConfigStore

    from ppo_cli.config import TrainConfig

    ConfigStore.instance().store(name="base_config", node=TrainConfig)


def fail(message: str) -> None:
    print(f"ppo-train: error: {message}", file=sys.stderr)
    raise SystemExit(EXIT_BAD_INPUT)


def _check_presets(overrides: list[str]) -> None:
    for arg in overrides:
        m = re.fullmatch(r"\+?(\w+)=(.*)", arg)
        if not m or m.group(1) not in GROUPS:
            continue
        group, value = m.groups()
        known = presets(group)
        for choice in value.split(","):
            if choice not in known and choice != "null":
                raise ConfigError(
                    f"{group}={choice!r}: unknown preset (available: {', '.join(known)})")


def _compose(overrides: list[str]) -> Any:
    """A dry compose of the task overrides; one-line ConfigError for what Hydra rejects."""
    from hydra import compose, initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    try:
        with initialize_config_dir(str(config_dir()), version_base=None):
            return compose("config", overrides=overrides)
    except (HydraException, OmegaConfBaseException) as e:
        lines = [line.strip() for line in str(e).splitlines() if line.strip()]
        raise ConfigError(": ".join(lines[:2])) from None


def preflight(argv: list[str]) -> list[str]:
    """Check the command line; returns the argv to hand to Hydra (resume adds its run dir)."""
    overrides = [a for a in argv if not a.startswith("-") and not a.startswith("hydra")]
    _check_presets(overrides)
    resume = next((a.split("=", 1)[1] for a in overrides if a.startswith("resume=")), None)
    if resume is not None:
        from ppo_cli import checkpoint

        run_dir = Path(resume).expanduser().resolve()
        if not run_dir.is_dir():
            raise ConfigError(f"resume={resume!r}: not a run directory")
        checkpoint.load(run_dir / "checkpoints" / "last.pt")
        changeable = ("resume=", "total_timesteps=", "progress=")
        others = [a for a in overrides if not a.startswith(changeable)]
        if others:
            raise ConfigError(
                f"resume={resume!r}: continues with the run's own config; drop {others[0]!r}")
        rest = [a for a in argv if not a.startswith("resume=")]
        return [*rest, f"resume={run_dir}", f"hydra.run.dir={run_dir}",
                "hydra.output_subdir=null"]
    if not any(a in ("-m", "--multirun") for a in argv) and not any(
            a.startswith("-") for a in argv):
        from ppo_cli.config import from_omegaconf

        from_omegaconf(_compose(overrides))
    return argv


def run(cfg: Any) -> float:
    """The Hydra task: returns the final evaluation return (the objective for a sweeper)."""
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import OmegaConf

    from ppo_cli import checkpoint
    from ppo_cli.config import from_omegaconf
    from ppo_cli.train import train

    run_dir = Path(HydraConfig.get().runtime.output_dir)
    resume_from = None
    try:
        if cfg.resume:
            resume_from = checkpoint.load(run_dir / "checkpoints" / "last.pt")
            saved = OmegaConf.create(resume_from["config"])
            saved.total_timesteps = cfg.total_timesteps if _overridden("total_timesteps") \
                else saved.total_timesteps
            saved.resume = str(run_dir)
            tcfg = from_omegaconf(saved)
        else:
            tcfg = from_omegaconf(cfg)
        summary = train(tcfg, run_dir, resume_from)
    except ConfigError as e:
        if resume_from is None:
            _remove_if_empty(run_dir)
        fail(str(e))
        raise  # unreachable
    final, rand = summary["final_eval"], summary["random_policy"]
    print(
        f"final evaluation over {final['episodes']} episodes: return "
        f"{final['return_mean']:.2f} ± {final['return_std']:.2f} (random policy "
        f"{rand['return_mean']:.2f} ± {rand['return_std']:.2f}); run dir: {run_dir}"
    )
    return float(final["return_mean"])


def _overridden(key: str) -> bool:
    from hydra.core.hydra_config import HydraConfig

    return any(o.split("=", 1)[0].lstrip("+") == key
               for o in HydraConfig.get().overrides.task)


def _remove_if_empty(run_dir: Path) -> None:
    """Remove a run dir that this invocation created and that holds only Hydra's files."""
    if run_dir.is_dir() and all(p.name == ".hydra" or p.suffix == ".log"
                                for p in run_dir.iterdir()):
        shutil.rmtree(run_dir)


def main() -> None:
    import hydra

    argv = sys.argv[1:]
    try:
        register_schema()
        argv = preflight(argv)
    except ConfigError as e:
        fail(str(e))
    sys.argv = [sys.argv[0], *argv]
    hydra.main(version_base=None, config_path=str(config_dir()), config_name="config")(run)()


if __name__ == "__main__":
    main()
