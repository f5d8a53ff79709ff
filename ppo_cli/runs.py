"""Reading a finished (or running) run directory: summary, config, checkpoints, scalars, and
the trained agents as a policy.

What later tools (evaluation, plots, transfer) need, without knowing how the run was made.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ppo_cli.errors import ConfigError

if TYPE_CHECKING:
    from ppo_cli.config import EnvConfig, TrainConfig
    from ppo_cli.envs.types import AgentEnv
    from ppo_cli.evaluate import Policy
    from ppo_cli.groups import Group

CHECKPOINTS = ("best", "last")
RECORD = "run.json"  # what produced the run (ppo_cli.provenance)
FINISHED = ("finished", "stopped")  # run.json's status of a run whose summary is its own


def is_run(path: Path) -> bool:
    """A run dir: it holds a summary, checkpoints or Hydra's record of the run."""
    path = Path(path)
    return ((path / "summary.json").is_file() or (path / "checkpoints").is_dir()
            or (path / ".hydra").is_dir())


def find_runs(paths: list[Path]) -> list[Path]:
    """The run dirs with TensorBoard events at or below ``paths`` (a run dir, or a sweep dir
    holding runs), sorted."""
    found: set[Path] = set()
    for path in paths:
        for events in Path(path).rglob("events.out.tfevents.*"):
            if is_run(events.parent):
                found.add(events.parent.resolve())
    return sorted(found)


def is_finished(run_dir: Path) -> bool:
    """The run's training and final evaluations are done: a summary.json that is not that of
    a run stopped on a signal (``status: "interrupted"``), written by the run's newest
    attempt. Where run.json says a later attempt is running, or ended otherwise (an extension
    to more env steps killed, or failed), the summary is an earlier attempt's, and the run is
    not finished until a resume finishes it."""
    path = Path(run_dir) / "summary.json"
    if not path.is_file():
        return False
    try:
        if read_summary(run_dir).get("status") == "interrupted":
            return False
    except (OSError, ValueError):
        return False
    record = read_record(run_dir)
    return record is None or record.get("status") in FINISHED


def read_summary(run_dir: Path) -> dict[str, Any]:
    data: dict[str, Any] = json.loads((Path(run_dir) / "summary.json").read_text())
    return data


def read_record(run_dir: Path) -> dict[str, Any] | None:
    """The run's record of what produced it (``run.json``, :mod:`ppo_cli.provenance`): its
    status, error line, presets, overrides and one attempt per process; None where there is
    none or it is unreadable (torn, or not such a record)."""
    from ppo_cli.files import read_json

    data = read_json(Path(run_dir) / RECORD)
    return data if data is not None and isinstance(data.get("attempts"), list) else None


def attempt_starts(run_dir: Path) -> list[float]:
    """When each process that trained the run started (run.json's attempts, in order, from
    the last that started it from its first env step: a sweep's failed job started again
    leaves its failed attempt out), as POSIX seconds; [] for a run without a record."""
    from datetime import datetime

    record = read_record(run_dir)
    attempts = [a for a in (record or {}).get("attempts", []) if isinstance(a, dict)]
    fresh = [i for i, a in enumerate(attempts) if a.get("resumed") is False]
    out = []
    for attempt in attempts[fresh[-1] if fresh else 0:]:
        try:
            out.append(datetime.fromisoformat(str(attempt["started"])).timestamp())
        except (KeyError, TypeError, ValueError):
            continue
    return out


def read_presets(run_dir: Path) -> dict[str, str | None]:
    """The preset of each config group the run was composed from (``{"env": "cartpole",
    "algo": "ppo", "model": "mlp", "experiment": None, ...}``; Hydra's own ``hydra/`` groups
    left out): run.json's, else Hydra's ``.hydra/hydra.yaml`` (``hydra.runtime.choices``);
    {} for a run made without Hydra."""
    record = read_record(run_dir)
    choices: Any = record.get("presets") if record else None
    if not isinstance(choices, dict):
        path = Path(run_dir) / ".hydra" / "hydra.yaml"
        if not path.is_file():
            return {}
        from omegaconf import DictConfig, OmegaConf

        node = OmegaConf.select(OmegaConf.load(path), "hydra.runtime.choices")
        if not isinstance(node, DictConfig):
            return {}
        choices = OmegaConf.to_container(node)
    return {str(k): None if v is None else str(v) for k, v in choices.items()
            if not str(k).startswith("hydra/")}


def read_overrides(run_dir: Path) -> list[str]:
    """The command-line overrides the run was started with: run.json's, else Hydra's
    ``.hydra/overrides.yaml`` (a resume keeps both as the first process wrote them); [] for a
    run made without Hydra."""
    record = read_record(run_dir)
    if record and isinstance(record.get("overrides"), list):
        return [str(o) for o in record["overrides"]]
    path = Path(run_dir) / ".hydra" / "overrides.yaml"
    if not path.is_file():
        return []
    from omegaconf import OmegaConf

    return [str(o) for o in OmegaConf.load(path)]


def checkpoint_path(run_dir: Path, which: str = "best") -> Path:
    """``best`` / ``last`` of a run dir, a file name in its ``checkpoints/``
    (``iter_000050.pt``, or ``iter_000050``), or a checkpoint file; ConfigError naming what is
    missing. ``best`` falls back to ``last`` for a run that never evaluated."""
    run_dir = Path(run_dir)
    if which not in CHECKPOINTS:
        for path in (run_dir / "checkpoints" / which, run_dir / "checkpoints" / f"{which}.pt",
                     Path(which).expanduser()):
            if path.is_file():
                return path
        raise ConfigError(f"checkpoint={which!r}: no such file (nor in {run_dir}/checkpoints)")
    if not run_dir.is_dir():
        raise ConfigError(f"{run_dir}: not a run directory")
    names = [which] + (["last"] if which == "best" else [])
    for name in names:
        path = run_dir / "checkpoints" / f"{name}.pt"
        if path.is_file():
            return path
    raise ConfigError(f"{run_dir}: no checkpoints/{which}.pt (is it a ppo-train run dir?)")


def load_checkpoint(path: Path) -> dict[str, Any]:
    """A checkpoint's contents (ConfigError naming the file when torn or foreign)."""
    from ppo_cli import checkpoint

    try:
        return checkpoint.load(Path(path))
    except ConfigError as e:
        raise ConfigError(str(e).removeprefix("resume: ")) from None


def run_config(data: dict[str, Any]) -> TrainConfig:
    """The resolved config a checkpoint was trained with."""
    from ppo_cli.config import from_omegaconf, saved_config

    return from_omegaconf(saved_config(data["config"]))


def read_scalars(run_dir: Path) -> dict[str, list[tuple[int, float]]]:
    """Every TensorBoard scalar of a run: ``{tag: [(step, value), ...]}`` in step order."""
    return {tag: [(s, v) for s, _, v in events]
            for tag, events in read_scalar_events(run_dir).items()}


def read_scalar_events(run_dir: Path) -> dict[str, list[tuple[int, float, float]]]:
    """Every TensorBoard scalar of a run: ``{tag: [(step, wall_time, value), ...]}``.

    Uses TensorBoard's own event reader, which drops the events that a resumed run
    superseded (the writer's ``purge_step``).
    """
    from tensorboard.backend.event_processing.event_accumulator import (
        SCALARS,
        EventAccumulator,
    )

    acc = EventAccumulator(str(run_dir), size_guidance={SCALARS: 0})
    acc.Reload()
    return {tag: [(e.step, e.wall_time, e.value) for e in acc.Scalars(tag)]
            for tag in acc.Tags()[SCALARS]}


def _space_line(space: Any) -> str:
    return str(space).replace("\n", " ")


def check_spaces(trained: AgentEnv, env: AgentEnv, what: str) -> None:
    """ConfigError naming the first agent and space where ``env`` differs from the env the
    agents were trained on."""
    if list(env.agents) != list(trained.agents):
        raise ConfigError(f"{what}: agents {env.agents} differ from the trained agents "
                          f"{trained.agents}")
    for agent in trained.agents:
        for kind in ("observation", "action"):
            a = getattr(trained, f"{kind}_spaces")[agent]
            b = getattr(env, f"{kind}_spaces")[agent]
            if a != b:
                raise ConfigError(f"{what}: the {kind} space of {agent} is {_space_line(b)}; "
                                  f"the agents were trained on {_space_line(a)}")
    if env.state_dim != trained.state_dim:
        raise ConfigError(f"{what}: the global state has {env.state_dim} features; the agents "
                          f"were trained on {trained.state_dim}")


@dataclass
class TrainedAgents:
    """The actors of a checkpoint, with their observation statistics, for one env."""

    policy_for: Any  # (deterministic: bool) -> Policy
    groups: list[Group]
    config: TrainConfig

    def policy(self, deterministic: bool = True) -> Policy:
        return self.policy_for(deterministic)


def load_agents(data: dict[str, Any], env_cfg: EnvConfig | None = None) -> TrainedAgents:
    """The checkpoint's agents, ready to act on ``env_cfg`` (default: the run's own env).

    An env whose agents or spaces differ from the run's is refused with one line naming the
    agent and the space.
    """
    import dataclasses

    import torch

    from ppo_cli.envs import make_env
    from ppo_cli.envs.spaces import state_space
    from ppo_cli.groups import make_groups
    from ppo_cli.policy import GroupPolicy, joint_policy

    cfg = run_config(data)
    if env_cfg is not None and env_cfg != cfg.env:
        trained_env = make_env(cfg.env)
        env = make_env(env_cfg)
        try:
            check_spaces(trained_env, env, f"env.id={env_cfg.id!r}")
        finally:
            trained_env.close()
        cfg = dataclasses.replace(cfg, env=env_cfg)
    else:
        env = make_env(cfg.env)
    try:
        a = cfg.algo
        groups = make_groups(env.agents, env.observation_spaces, env.action_spaces,
                             a.parameter_sharing, a.groups)
        policies = []
        for g in groups:
            if g.name not in data["groups"]:
                raise ConfigError(f"checkpoint has no group {g.name!r} (it has "
                                  f"{', '.join(data['groups'])})")
            policy = GroupPolicy(g, env.obs_dims[g.indices[0]], env.state_dim,
                                 env.action_spaces[g.agents[0]], cfg, torch.device("cpu"),
                                 env.observation_spaces[g.agents[0]], state_space(env))
            policy.load(data["groups"][g.name])
            policy.train(False)
            policies.append(policy)
        num_agents = len(env.agents)
    finally:
        env.close()

    def policy_for(deterministic: bool) -> Policy:
        return joint_policy(policies, num_agents, deterministic)

    return TrainedAgents(policy_for, groups, cfg)
