"""A run: what it owns (envs, evaluator, learners, reward scaler, generator, loggers), the
state of a fresh or resumed run (iteration, env steps, progress, clocks), and its one
checkpoint format.

:class:`Run` builds everything in the order that fixes the random streams (so a run is the
same run whichever way it is started), closes it all at the end, restores a resumed run from
its checkpoint, and turns an env that raised into the one-line :class:`EnvError` that names
the last checkpoint.
"""

from __future__ import annotations

import contextlib
import copy
import logging
import random
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ppo_cli import checkpoint
from ppo_cli.config import TrainConfig, is_turn_based
from ppo_cli.distributed import World
from ppo_cli.envs import make_vector_env
from ppo_cli.errors import ConfigError, EnvError, RemoteError
from ppo_cli.evaluate import EvalResult, Policy
from ppo_cli.games import make_evaluator
from ppo_cli.groups import make_groups
from ppo_cli.interrupts import Interrupts
from ppo_cli.learner import GroupLearner, make_learners
from ppo_cli.logger_backends import open_loggers
from ppo_cli.loggers import Logger, Loggers, SweepInfo, close_all
from ppo_cli.normalization import RewardScaler, RunningMeanStd
from ppo_cli.policy import joint_policy

log = logging.getLogger(__name__)

# (the freshly built learners) -> what was done to them, for the summary (ppo_cli.transfer)
Init = Callable[[Sequence[GroupLearner]], dict[str, Any]]


@dataclass
class Progress:
    """What a run has seen so far; saved in every checkpoint."""

    evals: list[dict[str, Any]] = field(default_factory=list)  # {step, return_mean, ...}
    best: dict[str, Any] | None = None
    reached: int | None = None
    reached_time_s: float | None = None
    random_policy: dict[str, Any] | None = None
    wall_time_s: float = 0.0
    eval_time_s: float = 0.0  # of wall_time_s, spent in periodic evaluations
    init_from: dict[str, Any] | None = None  # what a transfer copied (ppo_cli.transfer)


@dataclass
class Clock:
    """Wall time of this process's part of the run, beside what earlier parts (before a
    resume) took."""

    start: float = field(default_factory=time.time)
    wall_before: float = 0.0  # wall time of the run before this process
    eval_before: float = 0.0  # of which in periodic evaluations
    steps_before: int = 0  # env steps done before this process

    def restart(self) -> None:
        """Start this process's clock now (the loop begins)."""
        self.start = time.time()

    def now(self) -> float:
        """The run's wall time so far, earlier parts included."""
        return self.wall_before + time.time() - self.start


def resolve_device(name: str, world: World | None = None) -> torch.device:
    """``device`` as a torch device; each rank of a data-parallel run takes the GPU of its
    local rank."""
    device = torch.device(("cuda" if torch.cuda.is_available() else "cpu")
                          if name == "auto" else name)
    if world is not None and world.active and device.type == "cuda" and device.index is None:
        return torch.device("cuda", world.local_rank)
    return device


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def best_on_disk(path: Path, best: dict[str, Any] | None) -> dict[str, Any] | None:
    """The best record that ``best.pt`` holds, where it is better than ``best``: a killed run
    may have written a better best.pt after its last.pt."""
    if not path.is_file():
        return best
    try:
        on_disk = checkpoint.load(path)["progress"]["best"]
    except ConfigError:
        return best
    if on_disk is not None and (best is None or on_disk["return_mean"] > best["return_mean"]):
        return dict(on_disk)
    return best


def _copied(x: Any) -> Any:
    """A copy of state dicts as :func:`copy.deepcopy` makes it (tensors and arrays cloned,
    containers rebuilt), without deepcopy's memo and dispatch for each of the many small
    entries of a model's and an optimizer's state; anything else is deep-copied."""
    if isinstance(x, torch.Tensor):
        return x.detach().clone()
    if isinstance(x, np.ndarray):
        return x.copy()
    if isinstance(x, dict):
        out = type(x)((k, _copied(v)) for k, v in x.items())
        meta = getattr(x, "_metadata", None)  # a module's state dict: its layers' versions
        if meta is not None:
            out._metadata = copy.deepcopy(meta)  # type: ignore[attr-defined]
        return out
    if type(x) in (list, tuple):  # not a named tuple: deep-copied below
        return type(x)(_copied(v) for v in x)
    if x is None or isinstance(x, (bool, int, float, str)):
        return x
    return copy.deepcopy(x)


class Run:
    """Everything one training run owns, built in a fixed order; a context manager that
    closes it."""

    def __init__(self, cfg: TrainConfig, run_dir: Path, resume_from: dict[str, Any] | None = None,
                 init: Init | None = None, loggers: Sequence[Logger] = (),
                 sweep: SweepInfo | None = None, interrupts: Interrupts | None = None,
                 world: World | None = None):
        self.cfg, self.run_dir, self.resumed = cfg, Path(run_dir), resume_from is not None
        # the ranks of a data-parallel run (ppo_cli.distributed): this process steps
        # ``num_envs`` of the run's env copies, from copy ``env_offset``; only the main rank
        # evaluates, logs and writes
        self.world = world if world is not None else World()
        self.world.check(cfg.env.num_envs, cfg.algo.num_steps, cfg.algo.num_minibatches,
                         cfg.sequence_length)
        self.num_envs = self.world.envs_of(cfg.env.num_envs)
        self.env_offset = self.world.rank * self.num_envs
        # the stop mark that the rollout, the update and evaluations check at their safe points
        self.interrupts = interrupts if interrupts is not None else Interrupts()
        self.rollout: Any = None  # the run's Rollout (it registers itself): its envs' snapshot
        self.env_snapshot: dict[str, Any] | None = None  # a resumed run's saved envs
        # (iteration, payload) at the end of the last whole iteration: what a stop writes
        self.boundary: tuple[int, dict[str, Any]] | None = None
        self.ckpt_dir = self.run_dir / "checkpoints"
        if self.world.main:  # rank 0 alone writes (the others' nodes may have no such dir)
            self.run_dir.mkdir(parents=True, exist_ok=True)
        torch.set_num_threads(cfg.torch_threads)
        self.device = resolve_device(cfg.device, self.world)
        seed_everything(cfg.seed)
        self.envs = make_vector_env(cfg.env, self.num_envs, device=self.device)
        self._owned: list[Any] = [self.envs]
        try:
            self._build(init, resume_from)
            self.logger = Loggers([*open_loggers(
                cfg, self.run_dir, resumed_step=self.global_step if self.resumed else None,
                sweep=sweep), *loggers] if self.world.main else [])
        except BaseException:
            with contextlib.suppress(Exception):  # the build's own error is the one to see
                self.close()
            raise
        self.clock = Clock(wall_before=self.progress.wall_time_s,
                           eval_before=self.progress.eval_time_s, steps_before=self.global_step)
        self.trained_s: float | None = None  # training time, once the loop is over

    def _eval_check(self) -> None:
        """Before each evaluation step: a stop asked raises; the waiting ranks hear that the
        main rank is still evaluating."""
        self.interrupts.check()
        self.world.beat()

    def _build(self, init: Init | None, resume_from: dict[str, Any] | None) -> None:
        cfg, envs, ev = self.cfg, self.envs, self.cfg.eval
        most = max(ev.episodes, ev.final_episodes, ev.best_episodes)
        self.evaluator: Any = None  # the main rank's
        if self.world.main:
            self.evaluator = make_evaluator(cfg.env, min(ev.num_envs, most), self.device,
                                            ev.max_episode_steps)
            self.evaluator.check = self._eval_check
            self._owned.append(self.evaluator)
        a = cfg.algo
        self.groups = make_groups(envs.agents, envs.observation_spaces, envs.action_spaces,
                                  a.parameter_sharing, a.groups)
        self.learners = make_learners(envs, self.groups, cfg, self.device, self.world)
        self.agent_spaces = [envs.action_spaces[name] for name in envs.agents]  # agent order
        self.reward_scaler = (RewardScaler((self.num_envs, envs.num_agents), a.gamma,
                                           a.clip_reward) if a.norm_reward else None)
        self.generator = torch.Generator().manual_seed(cfg.seed)
        # a turn-based game's opponent pool (ppo_cli.selfplay)
        self.selfplay: Any = None
        if is_turn_based(cfg.env):
            from ppo_cli.selfplay import SelfPlay

            self.selfplay = SelfPlay(self)
        self.progress = Progress()
        self.start_iteration = self.iteration = self.global_step = 0
        if init is not None and resume_from is None:
            self.progress.init_from = init(self.learners)
        if resume_from is not None:
            self.restore(resume_from)
        if self.world.active:
            self._join_ranks()

    def _join_ranks(self) -> None:
        """A data-parallel run: every rank starts from the main rank's weights and
        statistics, and the other ranks draw their own actions and minibatches."""
        world = self.world
        for learner in self.learners:
            world.broadcast([*learner.agent.parameters(), *learner.agent.buffers()])
        world.track(self.statistics())
        if not world.main:  # rank 0 keeps the random streams a one-process run has
            seed = self.cfg.seed + 1_000_003 * world.rank + 7919 * self.start_iteration
            seed_everything(seed)
            self.generator.manual_seed(seed)

    def statistics(self, targets: bool = True) -> list[RunningMeanStd]:
        """The running statistics the ranks of a data-parallel run merge: observations and
        state (per group), value targets (``targets``), returns."""
        out = []
        for learner in self.learners:
            if learner.obs_norm is not None:
                out += [learner.obs_norm.obs_rms, learner.obs_norm.state_rms]
            if targets and learner.value_norm is not None:
                out.append(learner.value_norm)
        if self.reward_scaler is not None:
            out.append(self.reward_scaler.rms)
        return out

    def merge_rollout_statistics(self) -> None:
        """After a rollout: the observation and return statistics of every rank's env steps
        (the value targets are merged in the update)."""
        self.world.merge(self.statistics(targets=False))

    # -- the one checkpoint format ----------------------------------------------------------

    def payload(self, iteration: int) -> dict[str, Any]:
        """What a checkpoint holds (:mod:`ppo_cli.checkpoint`); between iterations, ``envs``
        holds the env copies' episodes in flight (:meth:`ppo_cli.rollout.Rollout.snapshot`;
        None where they cannot be pickled)."""
        scaler = self.reward_scaler
        return {
            "config": self.cfg.to_dict(),
            # per group: its agents, model, optimizer, value_norm and obs_norm state
            "groups": {g.group.name: g.state_dict() for g in self.learners},
            "reward_scaler": scaler.state_dict() if scaler is not None else None,
            "iteration": iteration,
            "global_step": self.global_step,
            "rng": {**checkpoint.rng_state(), "generator": self.generator.get_state()},
            "progress": self.progress.__dict__.copy(),
            "agents": list(self.envs.agents),
            "envs": self.rollout.snapshot() if self.rollout is not None else None,
            "selfplay": self.selfplay.state_dict() if self.selfplay is not None else None,
            "world_size": self.world.size,  # ranks of a data-parallel run (a resume keeps it)
        }

    def mark(self) -> None:
        """The end of a whole iteration (or the start of the loop): keep a copy of the run as
        it stands, which a stop before the next iteration ends writes (:meth:`interrupted`).
        Only the main rank keeps it: it alone writes checkpoints."""
        if not self.world.main:
            return
        self.progress.wall_time_s = self.clock.now()
        data = self.payload(self.iteration)
        # the networks' and optimizers' tensors change in place in the next update; the rest
        # of the payload is fresh copies, and evaluation records are never changed
        data["groups"] = _copied(data["groups"])
        data["progress"]["evals"] = list(data["progress"]["evals"])
        self.boundary = (self.iteration, data)
        self.logger.flush()  # the iteration is whole: its metrics go out

    def save(self, *names: str) -> None:
        """``checkpoints/<name>.pt`` for each name: one payload of this run as it stands at
        the end of an iteration (:meth:`mark`), written atomically; the progress carries the
        wall time so far. The main rank's alone."""
        if not self.world.main:
            return
        self.mark()
        assert self.boundary is not None
        for name in names:
            checkpoint.save(self.ckpt_dir / f"{name}.pt", self.boundary[1])

    def save_boundary(self, before_first: bool = True) -> Path | None:
        """last.pt from the end of the last whole iteration (a stop, or an env that raised,
        part-way through the next one); ``before_first``: also where this process has done
        no whole iteration yet and no last.pt exists (a fresh run at iteration 0). Returns
        last.pt, or None where there is none."""
        if not self.world.main:
            return None
        last = self.ckpt_dir / "last.pt"
        if self.boundary is not None and (
                self.boundary[0] > self.start_iteration
                or (before_first and not last.is_file())):
            data = {**self.boundary[1], "progress": {**self.boundary[1]["progress"],
                                                     "wall_time_s": self.clock.now()}}
            checkpoint.save(last, data)
        return last if last.is_file() else None

    def restore(self, data: dict[str, Any]) -> None:
        """Continue from a loaded checkpoint of this run (the envs' episodes in flight are the
        main rank's: the other ranks of a data-parallel run start theirs anew)."""
        self.env_snapshot = data.get("envs") if self.world.main else None
        for learner in self.learners:
            learner.load_state_dict(data["groups"][learner.group.name])
        if self.reward_scaler is not None and data.get("reward_scaler") is not None:
            self.reward_scaler.load_state_dict(data["reward_scaler"],
                                               episodes_continue=self.env_snapshot is not None)
        if self.selfplay is not None and data.get("selfplay") is not None:
            self.selfplay.load_state_dict(data["selfplay"])
        checkpoint.set_rng_state(data["rng"])
        self.generator.set_state(data["rng"]["generator"])
        self.progress = Progress(**copy.deepcopy(data["progress"]))
        self.start_iteration = self.iteration = data["iteration"]
        self.global_step = data["global_step"]
        for stale in self.ckpt_dir.glob(".*.tmp") if self.world.main else ():
            stale.unlink()  # a save the kill interrupted
        self.progress.best = best_on_disk(self.ckpt_dir / "best.pt", self.progress.best)

    # -- the loop's schedule ----------------------------------------------------------------

    @property
    def grouped(self) -> bool:
        """Several groups (tags and summaries then name each)."""
        return len(self.learners) > 1

    def iterations(self) -> Iterator[int]:
        """The iterations left to do; ``iteration`` follows them."""
        for iteration in range(self.start_iteration + 1, self.cfg.num_iterations + 1):
            self.iteration = iteration
            yield iteration

    def schedule(self) -> tuple[float, float | None]:
        """(learning rate, clip coefficient) of the current iteration (annealed linearly where
        ``algo.anneal_lr`` / ``algo.anneal_clip``)."""
        a = self.cfg.algo
        frac = 1.0 - (self.iteration - 1.0) / self.cfg.num_iterations
        lr = a.lr * frac if a.anneal_lr else a.lr
        return lr, a.clip_coef * frac if (a.anneal_clip and a.clip_coef) else a.clip_coef

    def train_time(self) -> float:
        """This process's training time: wall time without its periodic evaluations (until
        :meth:`end_training`)."""
        if self.trained_s is not None:
            return self.trained_s
        evals = self.progress.eval_time_s - self.clock.eval_before
        return time.time() - self.clock.start - evals

    def sps(self) -> float:
        """Env steps per second of this process's training (evaluations excluded)."""
        return (self.global_step - self.clock.steps_before) / max(self.train_time(), 1e-9)

    def end_training(self) -> None:
        """The loop is over: stop the training clock and write last.pt."""
        self.trained_s = self.train_time()
        self.save("last")

    # -- evaluation and env failures ----------------------------------------------------------

    def evaluate(self, episodes: int, policy: Policy | None = None, first: int = 0,
                 deterministic: bool | None = None) -> EvalResult:
        """Episodes ``first .. first + episodes - 1`` of the seeded evaluation episodes, of
        ``policy`` (default: the learners, greedy per ``eval.deterministic``)."""
        ev = self.cfg.eval
        for learner in self.learners:
            learner.train(False)
        det = ev.deterministic if deterministic is None else deterministic
        pol = policy or joint_policy([g.policy for g in self.learners], self.envs.num_agents,
                                     det)
        # sampled evaluation actions come from torch's generator, as the rollouts' do: on a
        # fork of it, so that how a run is evaluated does not change what it trains
        cuda = [self.device.index or 0] if self.device.type == "cuda" else []
        try:
            with torch.random.fork_rng(devices=cuda):
                result = self.evaluator(pol, episodes, ev.seed, first)
        except Exception as e:
            raise self.env_failed(e, "an evaluation env") from e
        for learner in self.learners:
            learner.train(True)
        return result

    def env_failed(self, e: Exception, call: str) -> EnvError:
        """An env raised: keep the last completed iteration in last.pt, and say what failed.
        Once a stop was asked, the failure is the stop (a signal to the whole process group
        also reaches env worker processes): :class:`~ppo_cli.interrupts.Interrupted` is
        raised here instead."""
        self.interrupts.check()
        last = self.save_boundary(before_first=False)
        what = (str(e) if isinstance(e, RemoteError) else f"{type(e).__name__}: {e}")
        what = what.strip().splitlines()[0]
        return EnvError(f"env.id={self.cfg.env.id!r}: {call} raised {what} (at env step "
                        f"{self.global_step})", last)

    # -- closing --------------------------------------------------------------------------------

    def close(self) -> None:
        """Close the logger, the envs and the evaluator, each even where another fails; the
        first failure is raised after all are closed."""
        parts = ([self.logger] if hasattr(self, "logger") else []) + self._owned
        self._owned = []
        close_all(parts)

    def __enter__(self) -> Run:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 tb: object) -> None:
        try:
            self.close()
        except Exception:
            if kind is None:
                raise
            log.warning("closing the run's envs failed after the run had failed", exc_info=True)
