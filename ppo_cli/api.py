"""The Python API: a run composed from the same YAML as ``ppo-train``, for notebooks and
scripts.

    import ppo_cli

    summary = ppo_cli.run(["algo=mappo", "env=simple_spread", "total_timesteps=20000"],
                          run_dir="outputs/spread_try")
    print(summary["final_eval"]["return_mean"])

The overrides are checked as on the command line (one-line :class:`ConfigError` naming the
key); ``callbacks`` (:class:`ppo_cli.callbacks.Callback`) and ``loggers``
(:class:`ppo_cli.loggers.Logger`) run beside the trainer's own. No Hydra job is started: the
run writes its checkpoints, TensorBoard events and summary.json into ``run_dir`` and Python's
logging gets its messages.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ppo_cli.errors import ConfigError

if TYPE_CHECKING:
    from ppo_cli.callbacks import Callback
    from ppo_cli.config import TrainConfig
    from ppo_cli.loggers import Logger


def compose(overrides: Sequence[str] = ()) -> TrainConfig:
    """The typed config that ``ppo-train OVERRIDE...`` would train (presets, tuned files and
    overrides composed by Hydra, then checked against the schema)."""
    from ppo_cli.config import from_omegaconf
    from ppo_cli.overrides import check_overrides

    return from_omegaconf(_composed(check_overrides(list(overrides)))[0])


def _composed(checked: list[str]) -> tuple[Any, dict[str, str | None]]:
    """The composed config of checked overrides, and the preset of each config group it was
    composed from (Hydra's ``hydra.runtime.choices``, its own ``hydra/`` groups left out)."""
    from omegaconf import OmegaConf, open_dict

    from ppo_cli import cli
    from ppo_cli.provenance import preset_choices

    for arg in checked:
        if arg.lstrip("+").startswith("hydra"):
            raise ConfigError(f"{arg}: Hydra's own keys are for the command line; "
                              "ppo_cli.run takes run_dir")
    cli.register_schema()
    cli._check_presets(checked)
    composed = cli._compose(checked, hydra=True)
    from hydra.types import RunMode

    if composed.hydra.mode == RunMode.MULTIRUN:  # a search preset (hparams_search=...)
        search = next((a for a in checked if a.startswith("hparams_search=")), "the preset")
        raise ConfigError(f"{search}: a search is a multirun, for the command line "
                          "(ppo-train ...); ppo_cli.run trains one run")
    presets = preset_choices(OmegaConf.to_container(composed.hydra.runtime.choices))
    with open_dict(composed):
        del composed["hydra"]
    return composed, presets


def run(overrides: Sequence[str] = (), run_dir: str | Path | None = None, *,
        callbacks: Sequence[Callback] = (), loggers: Sequence[Logger] = ()) -> dict[str, Any]:
    """Train the run that ``ppo-train OVERRIDE...`` would, in ``run_dir`` (required; a new
    directory, or the run dir that ``resume=<run_dir>`` continues). Returns the summary
    (summary.json's contents). A signal (Ctrl-C, SIGTERM) stops the run at its next safe
    point: last.pt and summary.json are written, and :class:`ppo_cli.interrupts.Interrupted`
    is raised, carrying the summary; ``resume=<run_dir>`` continues it."""
    from ppo_cli import checkpoint, cli
    from ppo_cli.loggers import check_loggers

    if run_dir is None:
        raise ConfigError("run_dir: required (where the run writes its checkpoints, events "
                          "and summary.json)")
    from ppo_cli.distributed import launched

    ranks = launched()
    if ranks > 1:  # each rank would train a run of its own into the same run_dir
        raise ConfigError(f"ppo_cli.run: started by torchrun among {ranks} processes; "
                          "a data-parallel run is launched with the command: torchrun ... "
                          "--no-python ppo-train OVERRIDE...")
    from ppo_cli.overrides import check_overrides

    where = Path(run_dir).expanduser().resolve()
    overrides = check_overrides(list(overrides))  # values in the schema's types, as the CLI
    resume = next((o.split("=", 1)[1].strip("'\"") for o in overrides
                   if o.startswith("resume=")), None)
    if resume not in (None, "null"):
        if Path(str(resume)).expanduser().resolve() != where:
            raise ConfigError(f"resume={resume}: continues run_dir={run_dir}; give the same "
                              "directory to both")
        data = checkpoint.load(where / "checkpoints" / "last.pt")
        cfg = cli._resume_config(data, cli.resume_changes(str(resume), overrides), where)
        check_loggers(cfg)
        return _train(cfg, where, data, None, callbacks, loggers)
    cli.refuse_held("run_dir", str(run_dir))
    from ppo_cli.config import from_omegaconf

    composed, presets = _composed(overrides)
    cfg = from_omegaconf(composed)
    check_loggers(cfg)
    init = None
    if cfg.init_from is not None:
        from ppo_cli.transfer import initializer

        init = initializer(cfg)
    # run.json records the presets and overrides, as for a run of the command line: the
    # tools tell runs apart by them
    return _train(cfg, where, None, init, callbacks, loggers, origin=(presets, overrides))


def _train(cfg: Any, where: Path, data: dict[str, Any] | None, init: Any,
           callbacks: Sequence[Callback], loggers: Sequence[Logger],
           origin: tuple[dict[str, str | None], list[str]] | None = None) -> dict[str, Any]:
    """train(), holding the run dir's lock and with the signal handlers of a run."""
    from ppo_cli.interrupts import Interrupts
    from ppo_cli.locks import RunLock
    from ppo_cli.train import train

    with RunLock(where, f"run_dir={where}"), Interrupts() as stops:
        return train(cfg, where, data, init=init, callbacks=callbacks, loggers=loggers,
                     interrupts=stops, origin=origin)
