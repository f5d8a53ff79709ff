"""``ppo-train``: the thin Hydra entry point over :func:`ppo_cli.train.train`.

Before Hydra starts a run, the command line is checked once (preset names, a dry compose,
the typed schema), so bad input gives one line and exit code 2 without creating a run dir.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import re
import secrets
import shutil
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

from ppo_cli.commands import EXIT_FAILED, CommandFailed, argv_of, error_line
from ppo_cli.commands import fail as command_fail
from ppo_cli.config import JOB_NAME_EXCLUDED, RESUME_CHANGEABLE
from ppo_cli.distributed import World
from ppo_cli.errors import ConfigError, RunError
from ppo_cli.interrupts import Abort, Interrupted, Interrupts, exit_code, signal_name
from ppo_cli.overrides import GROUPS

if TYPE_CHECKING:
    pass

log = logging.getLogger(__name__)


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
    """The typed schema as Hydra's base config; ``env.kwargs`` and ``algo.groups`` stay open
    to new keys, so ``env.kwargs.max_cycles=25`` and ``algo.groups={a:[x],b:[y]}`` work
    without a ``+``. ``env.id`` has no default there, so a preset that leaves it out
    (``id: ???``) makes it required on the command line."""
    from hydra.core.config_store import ConfigStore
    from omegaconf import OmegaConf

    from ppo_cli.config import TrainConfig, register_resolvers

    register_resolvers()  # for what resolves the composed config (--cfg job --resolve)
    store = ConfigStore.instance()
    if "base_config.yaml" in store.repo:  # once per process: it never changes
        return
    node = OmegaConf.structured(TrainConfig)
    node.env.id = "???"  # every env preset names its id; env=gym and env=pettingzoo leave it
    OmegaConf.set_struct(node.env.kwargs, False)
    for open_node in (node.algo.groups, node.env.obs_features, node.env.state_features,
                      node.transfer.obs_map, node.transfer.state_map, node.transfer.groups):
        OmegaConf.set_struct(open_node, False)
    store.store(name="base_config", node=node)


def fail(message: str) -> NoReturn:
    command_fail("ppo-train", message)


def _check_presets(overrides: list[str]) -> None:
    for arg in overrides:
        m = re.fullmatch(r"\+?(\w+)=(.*)", arg)
        if not m or m.group(1) not in GROUPS:
            continue
        group, value = m.groups()
        if "(" in value:  # a sweep function such as choice(...) or glob(...): Hydra checks it
            continue
        known = presets(group)
        for choice in value.split(","):
            if choice == "null" and group in ("env", "algo", "model"):
                raise ConfigError(f"{group}=null: a preset is required (available: "
                                  f"{', '.join(known)})")
            if choice == "null" and group == "tuned":
                raise ConfigError("tuned=null: the (algo, env) pair's tuned values apply where "
                                  "their file exists; train without them with ~tuned")
            if choice == "null":
                raise ConfigError(f"{group}=null: none is the default; leave {group} out")
            if choice not in known and choice != "null":
                raise ConfigError(
                    f"{group}={choice!r}: unknown preset (available: {', '.join(known)})")


# the Hydra plugin (module, extra) behind each launcher and sweeper choice
PLUGINS = {
    **{("hydra/launcher", n): ("hydra_plugins.hydra_joblib_launcher", "sweep")
       for n in ("joblib", "parallel")},
    **{("hydra/launcher", n): ("hydra_plugins.hydra_submitit_launcher", "slurm")
       for n in ("submitit_local", "submitit_slurm", "slurm", "local")},
    **{("hydra/launcher", n): ("hydra_plugins.hydra_ray_launcher", "ray")
       for n in ("ray", "ray_local", "ray_aws")},
    ("hydra/sweeper", "optuna"): ("hydra_plugins.hydra_optuna_sweeper", "optuna"),
}


def _check_plugins(argv: list[str]) -> None:
    """A launcher or sweeper whose Hydra plugin is missing: one line naming the extra."""
    import importlib.util

    wanted = []
    for arg in argv:
        key, _, value = arg.partition("=")
        key = key.lstrip("+")
        if (key, value) in PLUGINS:
            wanted.append((arg, PLUGINS[(key, value)]))
        elif key == "hparams_search" and value:
            path = config_dir() / "hparams_search" / f"{value}.yaml"
            if path.is_file() and "override /hydra/sweeper: optuna" in path.read_text():
                wanted.append((arg, PLUGINS[("hydra/sweeper", "optuna")]))
    for arg, (module, extra) in wanted:
        try:
            found = importlib.util.find_spec(module) is not None
        except ModuleNotFoundError:  # no hydra_plugins namespace at all
            found = False
        if not found:
            package = module.removeprefix("hydra_plugins.").replace("_", "-")
            raise ConfigError(f"{arg}: needs the Hydra plugin {package}, which is not "
                              f"installed; install the extra: pip install 'ppo_cli[{extra}]'")


def _compose(overrides: list[str], hydra: bool = False) -> Any:
    """A dry compose of the task overrides (with ``hydra``, Hydra's own part as well); one-line
    ConfigError for what Hydra rejects."""
    from hydra import compose, initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    register_schema()  # the base config the presets build on (stored once per process)
    try:
        with initialize_config_dir(str(config_dir()), version_base=None):
            return compose("config", overrides=overrides, return_hydra_config=hydra)
    except (HydraException, OmegaConfBaseException, ValueError) as e:
        lines = [line.strip() for line in str(e).splitlines() if line.strip()]
        raise ConfigError(": ".join(lines[:2])) from None


# Hydra's flags that take the next argument as their value (``--cfg job``)
FLAGS_WITH_VALUE = ("--cfg", "-c", "--package", "-p", "--config-path", "-cp", "--config-name",
                    "-cn", "--config-dir", "-cd", "--experimental-rerun")
INFO_TOPICS = ("all", "config", "defaults", "defaults-tree", "plugins", "searchpath")


def override_positions(argv: list[str]) -> list[int]:
    """Indices of the overrides in ``argv``: not Hydra's flags, nor the values they take."""
    positions, skip = [], False
    for i, arg in enumerate(argv):
        if skip:
            skip = False
        elif arg.startswith("-"):
            skip = arg in FLAGS_WITH_VALUE or (
                arg in ("--info", "-i") and i + 1 < len(argv) and argv[i + 1] in INFO_TOPICS)
        else:
            positions.append(i)
    return positions


def preflight(argv: list[str]) -> list[str]:
    """Check the command line; returns the argv to hand to Hydra (overrides in the schema's
    types; resume adds its run dir)."""
    from ppo_cli.overrides import check_overrides

    argv = list(argv)
    positions = override_positions(argv)
    for i, checked in zip(positions, check_overrides([argv[i] for i in positions]),
                          strict=True):
        argv[i] = checked
    _check_plugins([argv[i] for i in positions])
    overrides = [argv[i] for i in positions if not argv[i].startswith("hydra")]
    _check_presets(overrides)
    printing = any(a in ("--cfg", "-c") for a in argv)  # Hydra prints the config and stops
    # ``--cfg job`` (the job's config, which a resume takes from its checkpoint)
    job = any(a in ("--cfg", "-c") and argv[i + 1:i + 2] == ["job"] for i, a in enumerate(argv))
    if printing and is_multirun(argv):
        raise ConfigError("--cfg: prints the config of one run; leave out -m (and "
                          "hparams_search), or print one job's with its values")
    resume = next((a.split("=", 1)[1] for a in overrides if a.startswith("resume=")), None)
    if resume is not None and resume != "null":
        own = next((argv[i] for i in positions
                    if argv[i].startswith(("hydra.run.dir=", "hydra.output_subdir="))), None)
        if own is not None:
            raise ConfigError(f"{own}: a resume continues in the run's own dir; leave it out "
                              "beside resume= (to train a copy, copy the run dir and resume "
                              "the copy)")
        return _preflight_resume(resume.strip("'\""), argv, overrides, job)
    run_dir = next((a.split("=", 1)[1].strip("'\"") for a in argv
                    if a.startswith("hydra.run.dir=")), None)
    if run_dir is not None:
        from ppo_cli.locks import check_free

        check_free(Path(run_dir).expanduser(), f"hydra.run.dir={run_dir}")
        refuse_held("hydra.run.dir", run_dir)
    # Hydra's flags other than those that print the config (--cfg job --resolve): no run
    flags = [a for a in argv if a.startswith("-")
             and a not in ("--cfg", "-c", "--resolve", "--package", "-p")]
    if not flags:
        from ppo_cli.config import from_omegaconf
        from ppo_cli.loggers import check_loggers

        composed = _compose(overrides, hydra=run_dir is None)
        default_dir = None if run_dir is not None else _pop_run_dir(composed, not printing)
        cfg = from_omegaconf(composed)
        check_loggers(cfg)
        if cfg.init_from is not None:
            from ppo_cli import runs
            from ppo_cli.transfer import source_checkpoint

            runs.load_checkpoint(source_checkpoint(cfg.init_from, cfg.transfer.checkpoint))
        if default_dir is not None and "'" not in default_dir and not printing:
            argv = with_override(argv, f"hydra.run.dir='{claim_run_dir(default_dir)}'")
    return argv


def _pop_run_dir(composed: Any, check: bool = True) -> str | None:
    """The default run dir of a composed config with Hydra's part, where it names the second
    the run starts in (``${now:...}``, resolved now); None for a fixed dir a preset gives
    (with ``check``, refused where it holds a run, as ``hydra.run.dir`` is) and for a
    multirun (a search preset's ``hydra.mode``), whose jobs go to the sweep dir. Hydra's part
    is then taken out of it."""
    from omegaconf import OmegaConf, open_dict

    raw = OmegaConf.to_container(composed.hydra.run, resolve=False)
    timed = isinstance(raw, dict) and "${now:" in str(raw.get("dir"))
    multirun = "MULTIRUN" in str(composed.hydra.get("mode"))
    run_dir = str(composed.hydra.run.dir)
    with open_dict(composed):
        del composed["hydra"]
    if multirun:
        return None
    if check and not timed:
        refuse_held("hydra.run.dir", run_dir)
    return run_dir if timed else None


def claim_run_dir(pattern: str) -> str:
    """``pattern`` (the default run dir, of the second the run starts in), made as an empty
    dir; where that is taken (another run started in the same second with the same env,
    algo and seed), ``pattern_2``, ``pattern_3``, ...: a new run never writes into another's
    dir, even one that started beside it. The dir is made here, so that two processes cannot
    both take it; Hydra then writes into it."""
    for n in range(1, 1000):
        candidate = Path(pattern if n == 1 else f"{pattern}_{n}").expanduser()
        try:
            candidate.parent.mkdir(parents=True, exist_ok=True)
            candidate.mkdir()
        except FileExistsError:
            continue
        return str(candidate)
    raise ConfigError(f"hydra.run.dir={pattern!r}: it and 999 numbered dirs beside it are taken")


def _holds_run(run_dir: Path) -> bool:
    return (run_dir / "checkpoints").is_dir() or (run_dir / "summary.json").exists()


def refuse_held(key: str, run_dir: str) -> None:
    """One line where the dir ``key`` gives (``hydra.run.dir``, the API's ``run_dir``)
    already holds a run: a new run never writes into it."""
    if _holds_run(Path(run_dir).expanduser()):
        raise ConfigError(f"{key}={run_dir!r}: already holds a run; continue it with "
                          f"resume={run_dir} or choose another directory")


def _resume_config(data: dict[str, Any], overrides: dict[str, str], run_dir: Path) -> Any:
    """The checkpoint's config with the few overrides a resume accepts, validated; a run
    whose training is done is accepted while its final evaluations are not (killed or
    stopped in them)."""
    from omegaconf import OmegaConf

    from ppo_cli.config import from_omegaconf
    from ppo_cli.runs import is_finished

    finish = not is_finished(run_dir)

    from ppo_cli.config import saved_config

    saved = OmegaConf.create(saved_config(data["config"]))
    for key, value in overrides.items():
        OmegaConf.update(saved, key, value)  # a string; the schema converts it or names the key
    saved.resume = str(run_dir)
    cfg = from_omegaconf(saved)
    if cfg.num_iterations < data["iteration"] + (0 if finish else 1):
        raise ConfigError(
            f"total_timesteps={cfg.total_timesteps}: the run already did {data['global_step']} "
            "env steps; give a larger total_timesteps to train it further")
    return cfg


def resume_changes(resume: str, overrides: list[str]) -> dict[str, str]:
    """The overrides beside ``resume=`` as ``{key: value}``; ConfigError for a key a resume
    may not change (``RESUME_CHANGEABLE``)."""
    changes = {}
    for arg in overrides:
        key, _, value = arg.partition("=")
        if key == "resume":
            continue
        if key not in RESUME_CHANGEABLE:
            raise ConfigError(f"resume={resume!r}: continues with the run's own config; only "
                              f"{', '.join(RESUME_CHANGEABLE)} may change, not {key!r}")
        changes[key] = value
    return changes


def _preflight_resume(resume: str, argv: list[str], overrides: list[str],
                      printing: bool = False) -> list[str]:
    from ppo_cli import checkpoint

    run_dir = Path(resume).expanduser().resolve()
    if not run_dir.is_dir():
        raise ConfigError(f"resume={resume!r}: not a run directory")
    if "'" in str(run_dir):
        raise ConfigError(f"resume={resume!r}: a path with a single quote is not supported")
    from ppo_cli.locks import check_free

    if not printing:
        check_free(run_dir, f"resume={resume}")
    data = checkpoint.load(run_dir / "checkpoints" / "last.pt")
    cfg = _resume_config(data, resume_changes(resume, overrides), run_dir)
    if printing:  # what the resume trains: the checkpoint's config, not a fresh compose
        from omegaconf import OmegaConf

        print(OmegaConf.to_yaml(cfg.to_dict()), end="")
        raise SystemExit(0)
    out = [a for a in argv if not a.startswith("resume=")]
    for extra in (f"resume='{run_dir}'", f"hydra.run.dir='{run_dir}'",
                  "hydra.output_subdir=null"):
        out = with_override(out, extra)  # in the block of overrides, before any flag
    return out


def run(cfg: Any) -> float:
    """The Hydra task: returns the final evaluation return (the objective for a sweeper). In a
    multirun a failed job is recorded and the sweep goes on (:mod:`ppo_cli.sweeps`). A signal
    stops the run at its next safe point (:mod:`ppo_cli.interrupts`); where a handler was
    there before ours (submitit's, in a SLURM job), it runs after the run has saved."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    from ppo_cli.loggers import SweepInfo
    from ppo_cli.sweeps import SWEEP, objective
    from ppo_cli.sweeps import run_job as sweep_job

    hc = HydraConfig.get()
    run_dir = Path(hc.runtime.output_dir)
    marks = (ranks_interrupts() if WORLD.active
             else {"grace_s": RANKS_GRACE_S} if in_launcher_worker()
             else {})  # a launcher's worker: a Ctrl-C comes from the terminal and the sweep
    with Interrupts(**marks) as stops:
        stops.signum = SWEEP.signum  # a signal that came between two jobs of this sweep
        try:
            if hc.mode != RunMode.MULTIRUN:
                from ppo_cli.locks import InUse, RunLock

                try:
                    with RunLock(run_dir, f"resume={run_dir}" if cfg.resume else
                                 f"hydra.run.dir={run_dir}"):
                        return objective(run_job(cfg, run_dir, "start", stops))
                except InUse as e:  # run_job turns its own ConfigErrors into one line
                    fail(str(e))

            def config() -> dict[str, Any]:
                from ppo_cli.config import from_omegaconf

                return from_omegaconf(cfg).to_dict()

            sweep = SweepInfo(Path(hc.sweep.dir), tuple(hc.overrides.task))
            value = sweep_job(run_dir, list(hc.overrides.task), config,
                              lambda action: run_job(cfg, run_dir, action, stops, sweep),
                              Path(hc.sweep.dir))
            if stops.signum is not None:  # it came after the job's last safe point
                print(f"ppo-train: stopped ({signal_name(stops.signum)}) after the job in "
                      f"{run_dir}; the same command goes on with the sweep", file=sys.stderr)
                raise Interrupted(stops.signum)
            if math.isnan(value) and "optuna" in str(hc.sweeper.get("_target_", "")).lower():
                # Optuna takes a failed trial as an exception (a NaN objective it refuses);
                # its max_failure_rate (1.0 in the presets) lets the search go on
                raise RunError(f"the trial in {run_dir} failed (its status.json says why)")
            return value
        except Interrupted as stop:
            stops.chain(stop.signum)  # submitit: requeue the job (it exits there)
            raise


def run_job(cfg: Any, run_dir: Path, action: str, stops: Interrupts | None = None,
            sweep: Any = None) -> dict[str, Any]:
    """Train one job in ``run_dir`` (``action``: ``start``, or ``resume`` a sweep's killed
    job); one-line errors as ``SystemExit``; a stop on a signal prints where it stopped and
    raises :class:`~ppo_cli.interrupts.Interrupted`. Returns the summary."""
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import OmegaConf

    from ppo_cli import checkpoint
    from ppo_cli.config import from_omegaconf
    from ppo_cli.train import train

    resume_from = None
    try:
        if cfg.resume or action == "resume":
            resume_from = checkpoint.load(run_dir / "checkpoints" / "last.pt")
            changes = {key: str(OmegaConf.select(cfg, key)) for key in _overridden()
                       if key in RESUME_CHANGEABLE}
            tcfg = _resume_config(resume_from, changes, run_dir)
        else:
            if _holds_run(run_dir):
                raise ConfigError(f"{run_dir}: already holds a run (same name in the same "
                                  "second?); continue it with resume= or start again")
            tcfg = from_omegaconf(cfg)
        from ppo_cli.distributed import check_resume, send_job

        check_resume(WORLD, resume_from, run_dir)
        if WORLD.active:  # the other ranks train the same run beside this one
            send_job(WORLD, tcfg, run_dir, resume_from)
        init = None
        if tcfg.init_from is not None and resume_from is None:
            from ppo_cli.transfer import initializer

            init = initializer(tcfg)
        summary = train(tcfg, run_dir, resume_from, init=init, sweep=sweep, interrupts=stops,
                        command=COMMAND or None, world=WORLD)
    except Interrupted as stop:
        print(stopped_line(stop, run_dir), file=sys.stderr, flush=True)
        raise
    except ConfigError as e:
        if resume_from is None:
            _remove_if_empty(run_dir)
        fail(str(e))
    except Exception as e:  # an env that raised, or a fault of ours: one line, the rest logged
        logfile = run_dir / f"{HydraConfig.get().job.name}.log"
        kept = getattr(e, "checkpoint", None)
        again = (f"continue with: {resume_command(run_dir)}" if WORLD.active
                 else f"continue with resume={run_dir}")
        where = ("; no checkpoint was written" if not kept else
                 f"; last checkpoint {kept} ({again})"
                 if getattr(e, "resumable", True) else f"; last good checkpoint {kept}")
        what = error_line(e)
        log.error(f"ppo-train: error: {what}; traceback in {logfile}{where}", exc_info=e)
        raise CommandFailed(EXIT_FAILED, what) from None
    log.info(final_line(summary, run_dir))
    if len(summary["groups"]) > 1:
        for name, g in summary["groups"].items():
            log.info(f"  group {name} ({', '.join(g['agents'])}): return {g['return_sum']:.2f} "
                     f"summed over its agents; {g['vs_random_return_sum']:.2f} with the others "
                     f"acting at random (random policy {g['random_return_sum']:.2f})")
    return summary


def resume_command(run_dir: Path) -> str:
    """The command that continues the run in ``run_dir`` (a data-parallel run on as many
    ranks)."""
    per_node = WORLD.local_size or WORLD.size
    nodes = f"--nnodes={WORLD.size // per_node} " if per_node < WORLD.size else ""
    launch = (f"torchrun {nodes}--nproc-per-node={per_node} --no-python " if WORLD.active
              else "")
    return f"{launch}ppo-train resume={run_dir}"


def stopped_line(stop: Interrupted, run_dir: Path) -> str:
    """The one line of a run stopped on a signal (a data-parallel run continues on as many
    ranks)."""
    where = (f"last checkpoint {stop.checkpoint}; continue with: {resume_command(run_dir)}"
             if stop.checkpoint is not None else "no checkpoint was written")
    return f"ppo-train: stopped at env step {stop.step} ({signal_name(stop.signum)}); {where}"


def final_line(summary: dict[str, Any], run_dir: Path) -> str:
    """The run's last line: the last policy (headline mode first, then the other), the best
    policy and the random policy, over the final evaluation's episodes."""
    final, rand, best = summary["final_eval"], summary["random_policy"], summary["best_final_eval"]
    other = "sampled" if final["mode"] == "greedy" else "greedy"
    alt = summary[f"final_eval_{other}"]

    def fig(e: dict[str, Any]) -> str:
        return f"{e['return_mean']:.2f} ± {e['return_std']:.2f}"

    best_part = (f"; best policy (env step {best['step']}) {fig(best)} ({best['mode']})"
                 if best else "")
    if summary.get("games"):  # a turn-based game: the seats' outcomes
        from ppo_cli.games import games_lines

        best_part += "".join(f"; {line}" for line in games_lines(summary["games"], "random"))
    cut = final.get("episodes_cut", 0)
    cut_part = (f"; {cut} of its episodes cut at eval.max_episode_steps before the env ended "
                "them" if cut else "")
    return (f"final evaluation over {final['episodes']} episodes: return {fig(final)} "
            f"({final['mode']}; {fig(alt)} {other}){cut_part}{best_part}; random policy "
            f"{fig(rand)}; run dir: {run_dir}")


def _overridden() -> list[str]:
    """The keys given on the command line of this Hydra job."""
    from hydra.core.hydra_config import HydraConfig

    return [o.split("=", 1)[0].lstrip("+") for o in HydraConfig.get().overrides.task]


def _remove_if_empty(run_dir: Path) -> None:
    """Remove a run dir that this invocation created and that holds only Hydra's files."""
    from ppo_cli.locks import LOCK

    if run_dir.is_dir() and all(p.name in (".hydra", LOCK) or p.suffix == ".log"
                                for p in run_dir.iterdir()):
        shutil.rmtree(run_dir)


def with_sweep_dir(argv: list[str]) -> list[str]:
    """A multirun that keeps the default sweep dir gets it as a literal path, with an id new
    for every command: two sweeps started in the same second never share a dir, and every
    job process (joblib, submitit, Ray) sees the same dir without resolving it again."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    overrides = [argv[i] for i in override_positions(argv)]
    if not is_multirun(argv) or any(o.startswith("hydra.sweep.dir=") for o in overrides):
        return argv
    groups = [o for o in overrides if o.lstrip("+").split("=", 1)[0] in ("experiment",
              "hparams_search") and "," not in o]
    with initialize_config_dir(str(config_dir()), version_base=None):
        sweep = compose("config", overrides=groups, return_hydra_config=True).hydra.sweep
    raw = OmegaConf.to_container(sweep)
    if not isinstance(raw, dict) or "PPO_CLI_SWEEP_ID" not in str(raw["dir"]):
        return argv  # an experiment's own sweep dir
    os.environ["PPO_CLI_SWEEP_ID"] = secrets.token_hex(3)
    return with_override(argv, f"hydra.sweep.dir={sweep.dir}")  # resolved now, with this id


NAME_MAX = 255  # bytes in a file name on Linux and macOS file systems


def longest_job_name(argv: list[str]) -> int:
    """The bytes of the longest job dir name a sweep of ``argv`` can make
    (``<job number>_<key=value,...>``, Hydra's ``override_dirname``: its overrides sorted,
    the keys of ``config.JOB_NAME_EXCLUDED`` left out), each swept key at its longest
    value."""
    items, jobs = [], 1
    for i in override_positions(argv):
        key, _, value = argv[i].partition("=")
        if key.lstrip("+~").startswith("hydra") or key.lstrip("+~") in JOB_NAME_EXCLUDED:
            continue
        # a sweep's a,b,c; one value where it is a list, a dict, quoted, or a function
        values = [value] if "(" in value or value[:1] in "[{'\"" else value.split(",")
        jobs *= len(values)
        items.append(max((f"{key}={v}" for v in values), key=lambda t: len(t.encode())))
    return len(str(max(jobs - 1, 0))) + 1 + len(",".join(sorted(items)).encode())


def with_short_job_names(argv: list[str]) -> list[str]:
    """A multirun whose jobs' dir names would pass the file system's limit (many overrides,
    long values) names them by number alone, rather than failing when Hydra makes the
    first one; each job's overrides stay in its ``.hydra/overrides.yaml`` and run.json."""
    named = ("hydra.sweep.subdir=", "experiment=", "+experiment=", "hparams_search=",
             "+hparams_search=")  # a subdir given, or a preset's own (s${seed}, trial_<n>)
    if not is_multirun(argv) or any(argv[i].startswith(named)
                                    for i in override_positions(argv)):
        return argv
    longest = longest_job_name(argv)
    if longest <= NAME_MAX:
        return argv
    print(f"ppo-train: the sweep's job dirs are named by number: their overrides make names "
          f"of up to {longest} bytes, over the {NAME_MAX} a file name may have (each job's "
          "overrides are in its .hydra/overrides.yaml)", flush=True)
    return with_override(argv, "hydra.sweep.subdir=${hydra.job.num}")


def with_job_name_excluded(argv: list[str]) -> list[str]:
    """The keys a sweep job's dir name leaves out (``config.JOB_NAME_EXCLUDED``), as a Hydra
    override among the others; a user's own ``exclude_keys`` wins."""
    key = "hydra.job.config.override_dirname.exclude_keys"
    if any(a.lstrip("+").startswith(key + "=") for a in argv):
        return argv
    return with_override(argv, f"{key}=[{','.join(JOB_NAME_EXCLUDED)}]")


def with_override(argv: list[str], override: str) -> list[str]:
    """``override`` added to the block of overrides in ``argv`` (Hydra takes them as one block:
    ``-m a=1 b=2``, ``a=1 --cfg job``), or first where there are none."""
    at = next(iter(override_positions(argv)), 0)
    return [*argv[:at], override, *argv[at:]]


def sweep_marks() -> dict[str, str]:
    """What a sweep command gives each of its jobs (Hydra's ``hydra.job.env_set``, which
    every launcher applies where it runs the job): the command's own mark, which its jobs'
    records carry (:data:`ppo_cli.sweeps.COMMAND_VAR`), and this process's pid, by which a
    job tells whether it runs in a launcher's worker."""
    from ppo_cli.sweeps import COMMAND_VAR, PID_VAR

    return {COMMAND_VAR: secrets.token_hex(4), PID_VAR: str(os.getpid())}


def in_launcher_worker() -> bool:
    """This job of a sweep runs in a launcher's worker process, not in the sweep's own."""
    from ppo_cli.sweeps import PID_VAR

    pid = os.environ.get(PID_VAR)
    return pid is not None and pid != str(os.getpid())


def is_multirun(argv: list[str]) -> bool:
    """A multirun: ``-m``, or an Optuna search preset among the overrides."""
    return any(a in ("-m", "--multirun") for a in argv) or any(
        argv[i].startswith(("hparams_search=", "+hparams_search="))
        for i in override_positions(argv))


# the command line as the user gave it, for run.json (Hydra's task sees the argv ppo-train
# hands it, with the overrides it adds)
COMMAND: list[str] = []
# this process's rank of a data-parallel run (torchrun); a one-process World outside one
WORLD = World()
# under torchrun a Ctrl-C reaches each rank twice (from the terminal, and forwarded by
# torchrun): a second signal within this many seconds is the same stop
RANKS_GRACE_S = 3.0


def ranks_interrupts(main: bool = True) -> dict[str, Any]:
    """The stop mark of a rank under torchrun: a second signal within RANKS_GRACE_S is the
    same stop, and torchrun's SIGTERM (it stops every rank when one fails) gets no notice
    line: the run's last line says where it stopped. The other ranks give no notice at all
    (the main rank's is the run's)."""
    import signal

    from ppo_cli.interrupts import SIGNALS

    return {"grace_s": RANKS_GRACE_S, "quiet": (signal.SIGTERM,) if main else SIGNALS}


def main(argv: list[str] | None = None) -> None:
    """``ppo-train [OVERRIDE ...]`` (Hydra's flags too); ``argv`` default: ``sys.argv[1:]``.
    Under ``torchrun`` (several ranks) the main rank does all of this and the others train
    beside it (:func:`follow`)."""

    global WORLD
    args = argv_of(argv)
    COMMAND[:] = ["ppo-train", *args]
    from ppo_cli import distributed

    try:
        if distributed.launched() > 1:
            WORLD = distributed.start()
    except ConfigError as e:
        fail(str(e))
    try:
        if WORLD.main:
            _main(args)
        else:  # the main rank reads the command line and shares the run it starts
            follow(WORLD)
    finally:
        if WORLD.active:
            distributed.release(WORLD)  # a rank left waiting for a run learns there is none
            WORLD = World()


def follow(world: World) -> None:
    """A rank other than the main one: train the run the main rank shares, beside it. It
    writes nothing and says nothing unless it fails: the main rank reports the run."""
    from omegaconf import OmegaConf

    from ppo_cli.config import from_omegaconf
    from ppo_cli.train import train

    job = world.share(None)
    world.sent = True
    if job is None:  # the main rank stopped before a run (and said why)
        return
    cfg = from_omegaconf(OmegaConf.create(job["config"]))
    with Interrupts(**ranks_interrupts(main=False)) as stops:
        try:
            train(cfg, Path(job["run_dir"]), job["resume"], interrupts=stops, world=world)
        except Interrupted as stop:  # the main rank says where the run stopped
            raise SystemExit(stop.exit_code) from None
        except Exception as e:  # an env of this rank's, or the main rank gone: one line
            print(f"ppo-train: rank {world.rank}: error: {error_line(e)}", file=sys.stderr,
                  flush=True)
            raise SystemExit(1) from None


def _main(args: list[str]) -> None:
    import hydra

    try:
        register_schema()
        if WORLD.active and is_multirun(args):
            flag = next((a for a in args if a in ("-m", "--multirun")), "hparams_search")
            raise ConfigError(f"{flag}: torchrun runs one run on its ranks; sweep with a "
                              "launcher (hydra/launcher=...) instead")
        args = preflight(args)
        args = with_sweep_dir(args)
        args = with_short_job_names(args)
    except ConfigError as e:
        fail(str(e))
    from ppo_cli.sweeps import SWEEP

    SWEEP.signum, SWEEP.forward = None, False  # SweepEnd sets forward for joblib
    marks = sweep_marks() if is_multirun(args) else {}
    for key, value in marks.items():  # each job's, in whatever process a launcher runs it
        args = with_override(args, f"+hydra.job.env_set.{key}={value}")
    saved, sys.argv = sys.argv, [sys.argv[0], *with_job_name_excluded(args)]
    before = {key: os.environ.get(key) for key in marks}
    os.environ.update(marks)  # and this process's, for the sweep's end (sweeps.SweepEnd)
    try:
        # a sweep's process waits for its jobs (in launcher workers, or here) to stop on a
        # signal and save, rather than ending them with a KeyboardInterrupt
        with SWEEP if is_multirun(args) else contextlib.nullcontext():
            hydra.main(version_base=None, config_path=str(config_dir()),
                       config_name="config")(run)()
        if is_multirun(args) and SWEEP.signum is not None:  # its workers' jobs ended first
            print(f"ppo-train: stopped ({signal_name(SWEEP.signum)}); the same command goes "
                  "on with the sweep", file=sys.stderr, flush=True)
            raise SystemExit(exit_code(SWEEP.signum))
    except Interrupted as stop:  # the one line is printed: no traceback
        raise SystemExit(stop.exit_code) from None
    except Abort as stop:
        print(f"ppo-train: stopped at once ({signal_name(stop.signum)} again); the last "
              "checkpoint on disk is what remains", file=sys.stderr, flush=True)
        raise SystemExit(stop.exit_code) from None
    except KeyboardInterrupt:  # Ctrl-C outside a run (starting up, between a sweep's jobs)
        print("ppo-train: stopped (SIGINT)", file=sys.stderr, flush=True)
        raise SystemExit(130) from None
    finally:
        sys.argv = saved
        for key, earlier in before.items():
            if earlier is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = earlier


if __name__ == "__main__":  # python -m ppo_cli.cli: the module's own globals, not a copy's
    from ppo_cli import cli

    cli.main()
