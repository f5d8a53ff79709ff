"""Typed run configuration.

Hydra composes the YAML in ``configs/``; :func:`from_omegaconf` checks it against these
dataclasses once (unknown keys and wrong types fail there) and :func:`validate` checks the
values. Below the CLI, code sees only these dataclasses, never a ``DictConfig``.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import re
import typing
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field, fields, is_dataclass
from typing import Any

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from ppo_cli.errors import ConfigError


@dataclass
class EnvConfig:
    # preset name, written into summary.json
    name: str = "cartpole"
    # "gymnasium", "pettingzoo" (parallel: agents move at once), "aec" (PettingZoo's turn-based
    # games: one agent moves at a time, see ppo_cli.envs.aec_env) or "vmas" (batched VMAS
    # scenarios, see ppo_cli.envs.vmas_env)
    family: str = "gymnasium"
    # gymnasium: a registered id ("CartPole-v1") or a class path ("pkg.module:MyEnv");
    # pettingzoo: a module with parallel_env()/env() ("mpe2.simple_spread_v4") or a
    # "pkg.module:factory" returning a ParallelEnv; aec: a module with env()
    # ("pettingzoo.classic.connect_four_v3") or a factory path; vmas: a scenario name
    id: str = "CartPole-v1"
    # passed to the env constructor
    kwargs: dict[str, Any] = field(default_factory=dict)
    # episode step limit added on top of the env's own (gymnasium TimeLimit); null = env's own;
    # vmas: the scenario's horizon (VMAS max_steps), required; pettingzoo and aec: refused
    # (their envs keep their own limit, such as env.kwargs.max_cycles)
    max_episode_steps: int | None = None
    # parallel env copies for training rollouts
    num_envs: int = 4
    # "sync" (all copies in this process), "subprocess" (copies split over worker processes) or
    # "native" (the gymnasium env's own vectorized implementation, e.g. CartPole's numpy one)
    vectorization: str = "sync"
    # worker processes for vectorization=subprocess; null = one per CPU core
    num_workers: int | None = None
    # global state for a centralised critic: "auto" (env.state() where the env has one, else
    # the concatenation of all agents' observations), "env" (env.state(), required) or "concat"
    state: str = "auto"
    # wrappers around each env copy, applied in order: a path ("pkg.module.Name",
    # "pkg.module:Name") or {_target_: <path>, <kwarg>: <value>, ...}; Gymnasium wrapper classes
    # for env.family=gymnasium (not with env.vectorization=native), SuperSuit's wrappers (any
    # callable that takes and returns a PettingZoo env) for env.family=pettingzoo
    wrappers: list[Any] = field(default_factory=list)
    # append t / T to every agent's observation and to the global state: the share of the
    # episode's step limit T used so far (T: env.max_episode_steps, else env.kwargs.max_cycles),
    # so that the critic can tell how many steps are left (ppo_cli.envs.time_feature);
    # env.family gymnasium or pettingzoo, flat observations
    time_feature: bool = False
    # named slices of an agent's observation, {name: "start:stop"}, for transfer maps
    # (transfer.obs_map); the MPE presets name their features
    obs_features: dict[str, str] = field(default_factory=dict)
    # named slices of the global state, {name: "start:stop"}, for transfer.state_map
    state_features: dict[str, str] = field(default_factory=dict)


@dataclass
class AlgoConfig:
    # preset name, written into summary.json
    name: str = "ppo"
    # Adam learning rate
    lr: float = 2.5e-4
    # the critic's own learning rate (annealed with lr, in proportion); null: lr, one for both
    critic_lr: float | None = None
    # anneal the learning rate linearly to 0 over training
    anneal_lr: bool = True
    # Adam epsilon
    adam_eps: float = 1e-5
    # env steps per env copy per rollout; batch = num_envs * num_steps env steps
    num_steps: int = 128
    # discount factor
    gamma: float = 0.99
    # GAE lambda
    gae_lambda: float = 0.95
    # where an episode is truncated (a time limit, not a terminal state): true = bootstrap
    # from the critic's value of the final observation (the limit is not part of the task:
    # Stable-Baselines3's handling of TimeLimit.truncated); false = the return ends there, as at
    # a terminal state (the horizon is part of the task: CleanRL's ppo.py, and the official
    # MAPPO code for MPE's 25-step episodes, whose observations carry no time)
    bootstrap_truncated: bool = True
    # minibatches per epoch; must divide num_envs * num_steps
    num_minibatches: int = 4
    # for a global critic without agent ids and a group of several agents: draw minibatches
    # as whole env steps (every agent of a step together) rather than as agent rows, so that
    # the critic runs once per step instead of once per agent (a full batch,
    # num_minibatches=1, does so either way); no effect otherwise. null: whole env steps for
    # a feed-forward policy, and a recurrent one's sequences (which true refuses), as the
    # VMAS, pistonball and simple_spread MAPPO presets set it
    minibatch_by_step: bool | None = False
    # recurrent policies (model.recurrent) train on sequences of at most this many steps of one
    # agent in one env copy (the official MAPPO code's data_chunk_length), cut where an episode
    # starts and padded; each starts from the state stored at its first step (zeros at an
    # episode start), and minibatches draw whole sequences. null = the whole rollout
    # (algo.num_steps), as CleanRL's ppo_atari_lstm. Ignored by the MLP
    chunk_length: int | None = None
    # passes over each rollout
    update_epochs: int = 4
    # normalize advantages per minibatch
    norm_adv: bool = True
    # PPO surrogate clipping epsilon; null = no clipping (vanilla policy gradient, as in A2C)
    clip_coef: float | None = 0.2
    # anneal clip_coef linearly to 0 with training progress (rl-baselines3-zoo's "lin_0.2")
    anneal_clip: bool = False
    # clip the value loss around the old values with clip_coef (as in the PPO paper's code)
    clip_vloss: bool = False
    # entropy bonus coefficient
    ent_coef: float = 0.0
    # value loss coefficient
    vf_coef: float = 0.5
    # a continuous (Box) policy's bounds loss (rl_games' bounds_loss_coef): this coefficient
    # times the squared distance of the Gaussian's mean outside the action bounds, so that a
    # mean past a bound, where the clipped action no longer changes, is pulled back; 0 = off
    bounds_coef: float = 0.0
    # gradient-norm clipping
    max_grad_norm: float = 0.5
    # clip the actor's and the critic's gradients each to max_grad_norm on its own (as the
    # official MAPPO code does) instead of one norm over both: with one norm, a large critic
    # gradient (values in return units) shrinks the actor's step
    separate_grad_clip: bool = False
    # value loss: "mse" (0.5 (V - R)^2) or "huber" (quadratic within huber_delta of the
    # target, linear beyond: the official MAPPO code's, delta 10)
    value_loss: str = "mse"
    huber_delta: float = 10.0
    # stop the epochs of an update once a minibatch's approx KL exceeds this; null = never
    target_kl: float | None = None
    # run each minibatch step's forward passes and loss (and their backward) through
    # torch.compile (inductor; on the CPU it needs a C++ compiler): fewer, fused kernels per
    # step, for a one-time compile at the first update (6-10 s on a 2-core CPU). Pays on long
    # runs with many minibatch steps, not on short ones (docs/benchmarks.md); the figures
    # differ from the uncompiled run's by rounding, and so do the runs that follow from them
    compile: bool = False
    # what the critic reads: "local" (each agent's observation: PPO, IPPO) or "global"
    # (the global state: MAPPO)
    critic: str = "local"
    # append a one-hot agent id to actor and critic inputs (shared networks)
    agent_id: bool = False
    # running mean/std normalization of value targets (official MAPPO's ValueNorm)
    value_norm: bool = False
    # reward each agent trains on: "individual", or the team reward "sum" / "mean" over its
    # group's agents (with parameter_sharing=none: over the agents alike to it, as "group"
    # would group them)
    reward: str = "individual"
    # normalize observations and the global state by running mean/std of the training data
    # (statistics saved in checkpoints, used at evaluation), then clip to +-clip_obs
    norm_obs: bool = False
    clip_obs: float = 10.0
    # divide rewards by the running std of the discounted return, then clip to +-clip_reward
    # (training rewards only: logged and evaluated returns stay raw)
    norm_reward: bool = False
    clip_reward: float = 10.0
    # which agents share a network (actor, critic, optimizer, value normalization): "all" (one
    # for all agents, the seed paper), "group" (one per group: agents with the same spaces and
    # name prefix, or algo.groups) or "none" (one per agent)
    parameter_sharing: str = "group"
    # explicit groups for parameter_sharing=group, {name: [agent, ...]}, covering every agent
    # once; {} = by spaces and name prefix
    groups: dict[str, list[str]] = field(default_factory=dict)


@dataclass
class ModelConfig:
    # hidden layer sizes of the actor MLP
    actor_hidden: list[int] = field(default_factory=lambda: [64, 64])
    # hidden layer sizes of the critic MLP (a separate network from the actor)
    critic_hidden: list[int] = field(default_factory=lambda: [64, 64])
    # "tanh" or "relu"
    activation: str = "tanh"
    # the observation encoder before the actor's and the critic's MLPs: "auto" (a CNN for image
    # observations, 3-D Boxes channels last or first, uint8 scaled by 1/255; none otherwise),
    # "cnn", or "mlp" (the flattened observation straight into the MLP)
    encoder: str = "auto"
    # a recurrent layer after the MLP of the actor and of the critic (each its own, the critic's
    # on the global state under MAPPO): "gru" or "lstm"; null = the MLP alone. Its state is
    # carried per agent through a rollout and reset where that agent's episode ends
    recurrent: str | None = None
    # the recurrent layer's hidden size (the official MAPPO code: 64)
    recurrent_hidden: int = 64
    # where the recurrent layer sits: false = after the hidden layers, before the output layer
    # (the official MAPPO code, CleanRL's ppo_atari_lstm); true = on the observation (or the
    # critic's state) itself, the hidden layers after it (Stable-Baselines3's RecurrentPPO:
    # the LSTM, then net_arch), which on small observations costs about a quarter less
    # (docs/benchmarks.md, "Recurrent policies"). Not with a CNN encoder; ignored without
    # model.recurrent
    recurrent_first: bool = False
    # continuous (Box) actions: the Gaussian's initial log standard deviation (0: std 1;
    # rl-baselines3-zoo's log_std_init); with model.sde, that of each entry of the noise
    # matrix
    log_std_init: float = 0.0
    # continuous actions: generalized state-dependent exploration (gSDE, Raffin et al. 2022;
    # Stable-Baselines3's use_sde): the exploration noise is the actor's last hidden features
    # times a random matrix, drawn again every model.sde_sample_freq steps, so that it is
    # smooth in time and state; the action's std then depends on the state. false = a
    # Gaussian with a state-independent std
    sde: bool = False
    # with model.sde: draw a new noise matrix every this many rollout steps; -1 = once per
    # rollout (Stable-Baselines3's default)
    sde_sample_freq: int = -1
    # orthogonal weights and zero biases in every layer (gain sqrt 2, 0.01 for the action
    # head, 1 for the value layer: the PPO implementation detail of CleanRL and
    # Stable-Baselines3); false = PyTorch's default initialisation of each layer
    # (Stable-Baselines3's ortho_init=False, which some rl-baselines3-zoo presets use)
    ortho_init: bool = True


@dataclass
class EvalConfig:
    # evaluate every this many iterations (0 = only the final evaluation)
    every: int = 10
    # episodes per periodic evaluation
    episodes: int = 10
    # episodes of the final evaluation (and of the random-policy baseline)
    final_episodes: int = 100
    # episodes that score a best-policy candidate: a periodic evaluation whose return beats the
    # best score so far is extended to this many episodes (the same seeds as the final
    # evaluation's first ones), and best.pt is kept only if that longer score beats the best
    best_episodes: int = 50
    # the headline evaluation: greedy actions (argmax / mean) instead of sampling; the final
    # evaluation of the last policy is also run the other way (summary.json keeps both)
    deterministic: bool = True
    # env copies stepped side by side during evaluation (VMAS and env.vectorization=native
    # evaluate on one batch of 100 copies instead)
    num_envs: int = 10
    # an evaluation episode that reaches this many steps is cut there (not terminated): an env
    # without a step limit of its own (gymnasium's CliffWalking-v1, with env.max_episode_steps
    # null) would otherwise evaluate forever once a policy never ends its episodes. 27,000 is
    # ALE's limit of 108,000 frames at 4 frames a step; an env's own limit ends its episodes
    # before it
    max_episode_steps: int = 27000
    # episode j of an evaluation (and of the random baseline) is reset with seed + j
    seed: int = 0
    # return (summed over agents) that counts as solved; summary.json's "reached" is the first
    # env step at which a periodic evaluation met it; null = not tracked
    target_return: float | None = None


@dataclass
class CheckpointConfig:
    # write checkpoints/iter_<n>.pt every this many iterations (0 = only last and best)
    every: int = 50
    # keep only the newest this many iter_<n>.pt, deleting older ones as new ones are written
    # (null = keep them all); last.pt and best.pt are always kept
    keep: int | None = None
    # also write last.pt at the first iteration end this many minutes after the last one was
    # written, so that a kill -9 or a power cut loses at most about this much training
    # (0 = off)
    every_minutes: float = 0.0
    # keep the env copies with their episodes in flight in checkpoints, so that a resume
    # continues them (on the CPU, to the figures of a run never stopped); false: a resume
    # starts new episodes, and each iteration skips pickling the envs (about 1 to 5% of it)
    envs: bool = True


@dataclass
class TransferConfig:
    """How ``init_from``'s weights enter this run's networks (see ppo_cli/transfer.py)."""

    # best, last, or a checkpoint file name in the source run's checkpoints/
    checkpoint: str = "best"
    # {target feature: source feature} for the actor's first layer (and a local critic's):
    # names of env.obs_features here and in the source run, or "start:stop" slices; the
    # target's other input columns keep their fresh initialisation. {} = inputs must match
    obs_map: dict[str, str] = field(default_factory=dict)
    # the critic: "copy" (as the actor; its first layer through state_map where given, else
    # obs_map between local critics) or "fresh" (left as initialised)
    critic: str = "copy"
    # the actor's action head (and a Gaussian's log-std): "copy" (where the shapes match) or
    # "fresh": left as initialised, so the run starts from the source's features with a
    # near-uniform policy (its full entropy) instead of the source's near-deterministic actions
    head: str = "copy"
    # with head=copy and layers=all, the share of the source's head: it starts at head_share x
    # the source's + (1 - head_share) x its fresh initialisation, so that below 1 the run
    # keeps the source's preferred actions with more of the entropy (a categorical head's
    # logits scaled toward uniform, a Gaussian's log-std toward model.log_std_init)
    head_share: float = 1.0
    # which layers: "all" (the first through the maps, every later one where the shapes
    # match) or "first" (the first layer of actor and critic alone, through the maps: the
    # source's input features, and nothing of what it learned to do with them)
    layers: str = "all"
    # {target state feature: source critic-input feature} for a critic's first layer: names of
    # env.state_features here (global critic) and of the source's critic input, or slices
    state_map: dict[str, str] = field(default_factory=dict)
    # {target group: source group}; {} = by name, or the source's only group
    groups: dict[str, str] = field(default_factory=dict)


@dataclass
class SelfPlayConfig:
    """Turn-based games (``env.family=aec``): every seat plays the learner, and some episodes
    a past snapshot of it, so that training does not cycle (ppo_cli.selfplay)."""

    # add a snapshot of the learner's policy to the opponent pool every this many iterations
    # (0 = no pool)
    snapshot_every: int = 10
    # snapshots kept in the pool; the oldest leaves first
    pool_size: int = 20
    # the chance that an episode faces a snapshot from the pool (drawn uniformly, at a random
    # seat) rather than the learner itself; that seat's moves are not trained on
    opponent_prob: float = 0.5
    # the chance that an episode faces the uniformly random legal policy instead
    random_prob: float = 0.0
    # each episode opens with a number of moves drawn uniformly from 0 to this, played by the
    # uniformly random legal policy at every seat and not trained on: the learner then plays
    # on from positions its own lines of play would never reach (0 = off)
    random_opening: int = 0
    # the fixed earlier snapshot that the final evaluation (and ppo-eval opponent=reference)
    # plays against: the policy when this share of the iterations is done, kept in
    # checkpoints/reference.pt
    reference_at: float = 0.5


@dataclass
class WandbConfig:
    """Weights & Biases (``logger=[...,wandb]``; the ``wandb`` extra): offline by default, in the
    run dir's ``wandb/`` folder, uploaded later with ``wandb sync``."""

    # the W&B project
    project: str = "ppo_cli"
    # the W&B entity (user or team); null = your default entity
    entity: str | None = None
    # the W&B run group; null = the sweep dir's name in a sweep, none for a single run
    group: str | None = None
    # tags of the W&B run
    tags: list[str] = field(default_factory=list)
    # the W&B run's display name; null = the run dir's name
    name: str | None = None
    # "offline" (no account or network; `wandb sync <run dir>/wandb/offline-run-*` uploads it)
    # or "online" (needs `wandb login` or WANDB_API_KEY)
    mode: str = "offline"


@dataclass
class MlflowConfig:
    """MLflow (``logger=[...,mlflow]``; the ``mlflow`` extra, mlflow-skinny)."""

    # where runs are tracked (http(s)://host:port of a tracking server, or a store URI); null
    # = a local file store: the mlruns folder in the run dir's parent dir (in a sweep, the
    # sweep dir), as a file: URI
    tracking_uri: str | None = None
    # the MLflow experiment; null = the sweep dir's name in a sweep, else "ppo_cli"
    experiment: str | None = None


@dataclass
class TrainConfig:
    env: EnvConfig = field(default_factory=EnvConfig)
    algo: AlgoConfig = field(default_factory=AlgoConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)
    selfplay: SelfPlayConfig = field(default_factory=SelfPlayConfig)
    seed: int = 1
    # env steps to train for (summed over env copies; one step of a multi-agent env counts once)
    total_timesteps: int = 100_000
    # "auto" (cuda when available), "cpu" or "cuda"
    device: str = "auto"
    # torch intra-op threads; 1 is fastest for small MLPs on a CPU
    torch_threads: int = 1
    # show a progress bar
    progress: bool = True
    # where metrics go, any of: tensorboard (events in the run dir), csv (the run dir's
    # progress.csv, a row per iteration), wandb, mlflow (see the wandb and mlflow sections)
    logger: list[str] = field(default_factory=lambda: ["tensorboard"])
    wandb: WandbConfig = field(default_factory=WandbConfig)
    mlflow: MlflowConfig = field(default_factory=MlflowConfig)
    # a run directory to continue (its checkpoints/last.pt); the run's own config is used
    resume: str | None = None
    # start from another run's weights (a run dir or a checkpoint file): a new run with a fresh
    # optimizer and schedules; the source may differ in env, algo and agents (see transfer)
    init_from: str | None = None
    transfer: TransferConfig = field(default_factory=TransferConfig)

    @property
    def batch_size(self) -> int:
        """Env steps per rollout (each holds one row per agent)."""
        return self.env.num_envs * self.algo.num_steps

    @property
    def minibatch_size(self) -> int:
        return self.batch_size // self.algo.num_minibatches

    @property
    def num_iterations(self) -> int:
        return self.total_timesteps // self.batch_size

    @property
    def sequence_length(self) -> int | None:
        """A recurrent policy's sequence length (``algo.chunk_length``, else the whole
        rollout); None for a policy without a recurrent layer."""
        if self.model.recurrent is None:
            return None
        return self.algo.num_steps if self.algo.chunk_length is None else self.algo.chunk_length

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


CHOICES: dict[str, tuple[str | None, ...]] = {
    "env.family": ("gymnasium", "pettingzoo", "aec", "vmas"),
    "env.vectorization": ("sync", "subprocess", "native"),
    "env.state": ("auto", "env", "concat"),
    "algo.critic": ("local", "global"),
    "algo.reward": ("individual", "sum", "mean"),
    "algo.parameter_sharing": ("all", "group", "none"),
    "algo.value_loss": ("mse", "huber"),
    "model.activation": ("tanh", "relu"),
    "model.recurrent": (None, "gru", "lstm"),
    "model.encoder": ("auto", "mlp", "cnn"),
    "device": ("auto", "cpu", "cuda"),
    "transfer.critic": ("copy", "fresh"),
    "transfer.head": ("copy", "fresh"),
    "transfer.layers": ("all", "first"),
    "wandb.mode": ("offline", "online"),
}

def choices(allowed: tuple[str | None, ...]) -> str:
    """``a, b, null``: a key's allowed values as the command line writes them."""
    return ", ".join("null" if x is None else x for x in allowed)


# the metric backends that ``logger`` may name (ppo_cli.loggers opens them)
LOGGERS = ("tensorboard", "csv", "wandb", "mlflow")

POSITIVE: tuple[str, ...] = (
    "env.num_envs",
    "algo.lr",
    "algo.num_steps",
    "algo.num_minibatches",
    "algo.update_epochs",
    "algo.adam_eps",
    "algo.max_grad_norm",
    "algo.huber_delta",
    "algo.clip_obs",
    "algo.clip_reward",
    "model.recurrent_hidden",
    "eval.episodes",
    "eval.final_episodes",
    "eval.best_episodes",
    "eval.num_envs",
    "eval.max_episode_steps",
    "total_timesteps",
    "torch_threads",
)


# Keys that do not define a run, listed once. Execution keys set how a run is executed, not
# what it computes: a sweep's rerun job may differ in them, and ppo-plot and ppo-summary never
# tell configurations apart by them.
# Where metrics go (``logger`` and its sections) is one of them.
LOGGER_KEYS = ("logger", "wandb", "mlflow")
EXECUTION_KEYS = ("resume", "progress", "device", "torch_threads", "algo.compile",
                  *LOGGER_KEYS)


# keys that name input columns for transfer maps and change nothing a run computes (a rerun's
# job may differ in them: a preset's names grow with a version)
NAMING_KEYS = ("env.obs_features", "env.state_features")


def is_execution_key(key: str) -> bool:
    """A key (dotted) that sets how a run is executed (:data:`EXECUTION_KEYS`, or a key
    below one), not what it computes."""
    return any(key == k or key.startswith(k + ".") for k in EXECUTION_KEYS)


# what a resume may change: the budget, and how the run is executed; not the loggers (a
# resumed run goes on logging where it logged: the same CSV, W&B run and MLflow run)
RESUME_CHANGEABLE = ("total_timesteps", "progress", "device", "torch_threads", "algo.compile")
# left out of a sweep job's dir name (Hydra's override_dirname): paths, and what does not
# change the job (Hydra matches whole keys: each logger key by name)
JOB_NAME_EXCLUDED = ("resume", "progress", "device", "torch_threads", "algo.compile",
                     "hparams_search", "init_from", "logger",
                     *(f"{section}.{f.name}" for section, schema in
                       (("wandb", WandbConfig), ("mlflow", MlflowConfig))
                       for f in fields(schema)))


def _get(cfg: TrainConfig, key: str) -> Any:
    value: Any = cfg
    for part in key.split("."):
        value = getattr(value, part)
    return value


def _floats(obj: Any, prefix: str = "") -> list[tuple[str, float]]:
    out: list[tuple[str, float]] = []
    for f in fields(obj):
        value = getattr(obj, f.name)
        if is_dataclass(value):
            out += _floats(value, f"{prefix}{f.name}.")
        elif isinstance(value, float):
            out.append((f"{prefix}{f.name}", value))
    return out


def _check_own_copies(env: EnvConfig, key: str, families: str) -> None:
    """What wraps each env copy (``key``) needs copies of their own: a gymnasium or pettingzoo
    env, not the env's own vector implementation (``families``: the first error's text)."""
    if env.family not in ("gymnasium", "pettingzoo"):
        raise ConfigError(f"{key}: {families}, not {env.family}")
    if env.vectorization == "native":
        raise ConfigError(f"{key}: not with env.vectorization=native (the env's own vector "
                          "implementation); use sync or subprocess")


def _check_wrappers(env: EnvConfig) -> None:
    from ppo_cli.envs.wrappers import wrapper_specs

    _check_own_copies(env, "env.wrappers", "wrappers wrap env.family=gymnasium (Gymnasium "
                      "wrappers) or pettingzoo (SuperSuit's) envs")
    wrapper_specs(env.wrappers)


def is_turn_based(env: EnvConfig) -> bool:
    """A turn-based game (``env.family=aec``): one agent moves at a time."""
    return env.family == "aec"


def _check_head_share(tr: TransferConfig) -> None:
    """transfer.head_share: in [0, 1], and below 1 only where the head is copied."""
    share = tr.head_share
    if not 0.0 <= share <= 1.0:
        raise ConfigError(f"transfer.head_share={share!r}: must be in [0, 1]")
    if share != 1.0 and tr.head == "fresh":
        raise ConfigError(f"transfer.head_share={share!r}: needs transfer.head=copy (a fresh "
                          "head takes nothing of the source's)")
    if share != 1.0 and tr.layers == "first":
        raise ConfigError(f"transfer.head_share={share!r}: needs transfer.layers=all "
                          "(transfer.layers=first leaves the head as initialised)")


def _check_selfplay(cfg: TrainConfig) -> None:
    """The selfplay section: for turn-based games only, chances in [0, 1]."""
    sp, default = cfg.selfplay, SelfPlayConfig()
    changed = [f"selfplay.{f.name}={getattr(sp, f.name)!r}" for f in fields(sp)
               if getattr(sp, f.name) != getattr(default, f.name)]
    if not is_turn_based(cfg.env) and changed:
        raise ConfigError(f"{changed[0]}: self-play is for turn-based games (env.family=aec), "
                          f"not env.family={cfg.env.family}")
    for key in ("opponent_prob", "random_prob", "reference_at"):
        if not 0.0 <= getattr(sp, key) <= 1.0:
            raise ConfigError(f"selfplay.{key}={getattr(sp, key)!r}: must be in [0, 1]")
    if sp.opponent_prob + sp.random_prob > 1.0:
        raise ConfigError(f"selfplay.opponent_prob={sp.opponent_prob} + selfplay.random_prob="
                          f"{sp.random_prob}: the chances of an opponent add up to more than 1")
    for key in ("snapshot_every", "pool_size", "random_opening"):
        if getattr(sp, key) < 0:
            raise ConfigError(f"selfplay.{key}={getattr(sp, key)!r}: must be non-negative")


def _check_turns(cfg: TrainConfig) -> None:
    """What a turn-based game (env.family=aec) cannot serve."""
    if cfg.model.recurrent is not None:
        raise ConfigError(f"model.recurrent={cfg.model.recurrent}: not with env.family=aec (a "
                          "turn-based game's agents act one at a time; the policy sees the "
                          "whole board): set model.recurrent=null")
    if cfg.env.state == "env":
        raise ConfigError("env.state='env': a turn-based PettingZoo env has no state() here; "
                          "use env.state=auto (every agent's observation, concatenated)")


def _check_recurrent(cfg: TrainConfig) -> None:
    """What a recurrent policy needs of the update: whole sequences per minibatch."""
    a = cfg.algo
    length = a.num_steps if a.chunk_length is None else a.chunk_length
    if not 0 < length <= a.num_steps or a.num_steps % length:
        raise ConfigError(f"algo.chunk_length={a.chunk_length!r}: must divide the rollout "
                          f"(algo.num_steps={a.num_steps})")
    sequences = cfg.env.num_envs * (a.num_steps // length)
    if a.num_minibatches > sequences:
        raise ConfigError(
            f"algo.num_minibatches={a.num_minibatches}: a recurrent policy's minibatches hold "
            f"whole sequences; at most env.num_envs * algo.num_steps / chunk length "
            f"= {sequences}")
    if a.minibatch_by_step is True:
        raise ConfigError(f"algo.minibatch_by_step=true: a recurrent policy "
                          f"(model.recurrent={cfg.model.recurrent}) draws whole sequences, not "
                          f"env steps; set it false")


def horizon_of(cfg: EnvConfig) -> int | None:
    """The step limit ``T`` that ``env.time_feature`` divides by: ``env.max_episode_steps``,
    else the PettingZoo convention ``env.kwargs.max_cycles`` (MPE, SISL, Butterfly); None if
    neither."""
    if cfg.max_episode_steps is not None:
        return int(cfg.max_episode_steps)
    cycles = cfg.kwargs.get("max_cycles")
    return None if cycles is None else int(cycles)


# the PettingZoo families: their envs have a state() of their own, and end their episodes by
# their own step limit (env.max_episode_steps refused)
PETTINGZOO_FAMILIES = ("pettingzoo", "aec")
OWN_LIMIT_FAMILIES = PETTINGZOO_FAMILIES


def saved_config(config: dict[str, Any]) -> dict[str, Any]:
    """A checkpoint's config as this version checks it: keys that an older version took
    without effect and this one refuses are dropped (what the run trained with is the same):
    ``env.max_episode_steps`` of a PettingZoo env, never applied there."""
    env = config.get("env") or {}
    if env.get("family") in OWN_LIMIT_FAMILIES and env.get("max_episode_steps") is not None:
        return {**config, "env": {**env, "max_episode_steps": None}}
    return config


def _check_step_limit(env: EnvConfig) -> None:
    """env.max_episode_steps: positive, and only where it is applied (gymnasium's TimeLimit,
    VMAS's max_steps); PettingZoo envs keep their own limit."""
    limit = env.max_episode_steps
    if limit is None:
        return
    if limit < 1:
        raise ConfigError(f"env.max_episode_steps={limit!r}: must be positive or null")
    if env.family in OWN_LIMIT_FAMILIES:
        raise ConfigError(f"env.max_episode_steps={limit}: not applied to env.family="
                          f"{env.family} (a PettingZoo env ends its episodes by its own limit); "
                          "set the env's own, such as env.kwargs.max_cycles for MPE, SISL and "
                          "Butterfly")


def _check_state(env: EnvConfig) -> None:
    """env.state='env': only a PettingZoo env has a state() of its own."""
    if env.state == "env" and env.family not in PETTINGZOO_FAMILIES:
        raise ConfigError(f"env.state='env': an env.family={env.family} env has no state() of "
                          "its own (its global state is the agents' observations, "
                          "concatenated); use env.state=auto")


def _check_time_feature(env: EnvConfig) -> None:
    """env.time_feature: a family whose copies are single envs, and a known step limit."""
    _check_own_copies(env, "env.time_feature=true", "for env.family gymnasium or pettingzoo")
    if horizon_of(env) is None:
        raise ConfigError("env.time_feature=true: needs the episode's step limit; set "
                          "env.max_episode_steps (or the env's env.kwargs.max_cycles)")


def check_seed(key: str, value: int) -> None:
    """A seed in [0, 2**31 - 1]: numpy takes 0 to 2**32 - 1, and the half above 2**31 is left
    for the offsets (env copy i, evaluation episode j is reset with the seed + i, + j)."""
    if not 0 <= value < 2**31:
        raise ConfigError(f"{key}={value!r}: must be in [0, 2**31 - 1]")


def validate(cfg: TrainConfig) -> TrainConfig:
    """Raise :class:`ConfigError` naming the first bad key and value."""
    for key, value in _floats(cfg):
        if not math.isfinite(value):
            raise ConfigError(f"{key}={value!r}: must be a finite number")
    for key, allowed in CHOICES.items():
        value = _get(cfg, key)
        if value not in allowed:
            raise ConfigError(f"{key}={value!r}: must be one of {choices(allowed)}")
    for key in POSITIVE:
        value = _get(cfg, key)
        if not value > 0:
            raise ConfigError(f"{key}={value!r}: must be positive")
    for key in ("seed", "eval.seed"):
        check_seed(key, _get(cfg, key))
    a = cfg.algo
    for key in ("gamma", "gae_lambda"):
        value = getattr(a, key)
        if not 0.0 <= value <= 1.0:
            raise ConfigError(f"algo.{key}={value!r}: must be in [0, 1]")
    for key in ("clip_coef", "target_kl", "critic_lr"):
        value = getattr(a, key)
        if value is not None and not value > 0:
            raise ConfigError(f"algo.{key}={value!r}: must be positive or null")
    for key in ("ent_coef", "vf_coef", "bounds_coef"):
        value = getattr(a, key)
        if value < 0:
            raise ConfigError(f"algo.{key}={value!r}: must be non-negative")
    if cfg.batch_size % a.num_minibatches != 0:
        raise ConfigError(
            f"algo.num_minibatches={a.num_minibatches}: must divide the batch "
            f"env.num_envs * algo.num_steps = {cfg.batch_size}"
        )
    if cfg.num_iterations < 1:
        raise ConfigError(
            f"total_timesteps={cfg.total_timesteps}: smaller than one batch "
            f"(env.num_envs * algo.num_steps = {cfg.batch_size})"
        )
    if is_turn_based(cfg.env):
        _check_turns(cfg)
    _check_selfplay(cfg)
    _check_head_share(cfg.transfer)
    if cfg.model.recurrent is not None:
        _check_recurrent(cfg)
    if cfg.env.wrappers:
        _check_wrappers(cfg.env)
    if cfg.env.time_feature:
        _check_time_feature(cfg.env)
    if cfg.model.sde_sample_freq == 0 or cfg.model.sde_sample_freq < -1:
        raise ConfigError(f"model.sde_sample_freq={cfg.model.sde_sample_freq!r}: must be -1 "
                          "(once per rollout) or a positive number of steps")
    if a.clip_vloss and a.clip_coef is None:
        raise ConfigError("algo.clip_vloss=true: needs algo.clip_coef to be set")
    for key in ("eval.every", "checkpoint.every", "checkpoint.every_minutes"):
        if _get(cfg, key) < 0:
            raise ConfigError(f"{key}={_get(cfg, key)!r}: must be non-negative")
    if cfg.checkpoint.keep is not None and cfg.checkpoint.keep < 1:
        raise ConfigError(f"checkpoint.keep={cfg.checkpoint.keep!r}: must be positive, or null "
                          "to keep every iter_<n>.pt")
    if cfg.env.num_workers is not None and cfg.env.num_workers < 1:
        raise ConfigError(f"env.num_workers={cfg.env.num_workers!r}: must be positive or null")
    _check_step_limit(cfg.env)
    _check_state(cfg.env)
    for key in ("model.actor_hidden", "model.critic_hidden"):
        sizes = _get(cfg, key)
        if not sizes or any(s < 1 for s in sizes):
            raise ConfigError(f"{key}={list(sizes)!r}: must be a non-empty list of positive sizes")
    for name in cfg.logger:
        if name not in LOGGERS:
            raise ConfigError(f"logger: unknown logger {name!r} (known: {', '.join(LOGGERS)});"
                              " such as logger=[tensorboard,csv]")
    if cfg.device == "cuda":
        import torch

        if not torch.cuda.is_available():
            raise ConfigError("device='cuda': no CUDA device is available")
    return cfg


# -- the schema's keys -------------------------------------------------------------------------


def _leaves(schema: type, prefix: str = "") -> Iterator[tuple[str, Any]]:
    hints = typing.get_type_hints(schema)
    for f in dataclasses.fields(schema):
        name = f"{prefix}{f.name}"
        kind = hints[f.name]
        if dataclasses.is_dataclass(kind):
            yield from _leaves(kind, f"{name}.")  # type: ignore[arg-type]
        else:
            yield name, kind


def schema_types() -> dict[str, Any]:
    """Every leaf key of the schema (``algo.lr``) and its annotated type."""
    return dict(_leaves(TrainConfig))


def sections() -> set[str]:
    return {k.rsplit(".", 1)[0] for k in schema_types() if "." in k}


def closest_keys(key: str, n: int = 3) -> list[str]:
    """The schema keys a mistyped ``key`` most likely meant: same last part first
    (``lr`` -> ``algo.lr``), then the closest full keys and last parts."""
    keys = list(schema_types())
    last = key.rsplit(".", 1)[-1]
    found = [k for k in keys if k.rsplit(".", 1)[-1] == last and k != key]
    if len(last) >= 2:  # a part cut short: ent -> ent_coef
        found += [k for k in keys if k.rsplit(".", 1)[-1].startswith(last)]
    found += difflib.get_close_matches(key, keys, n=n, cutoff=0.8)
    by_last: dict[str, list[str]] = {}
    for k in keys:
        by_last.setdefault(k.rsplit(".", 1)[-1], []).append(k)
    for part in difflib.get_close_matches(last, list(by_last), n=n, cutoff=0.8):
        found += by_last[part]
    unique = list(dict.fromkeys(k for k in found if k != key))
    prefix = key.rsplit(".", 1)[0] if "." in key else ""
    unique.sort(key=lambda k: not (prefix and k.startswith(prefix + ".")))  # same section first
    return unique[:n]


def unknown_key(key: str) -> ConfigError:
    near = closest_keys(key)
    hint = f"; did you mean {' or '.join(near)}?" if near else ""
    return ConfigError(f"{key}: unknown key{hint} (ppo-train --cfg job shows every key)")


def _check_keys(data: Any, schema: type, prefix: str = "") -> None:
    """Reject keys the schema does not have (OmegaConf lets ``+key=`` additions through)."""
    if not isinstance(data, dict):
        return
    known = {f.name: f for f in fields(schema)}
    for key, value in data.items():
        name = f"{prefix}{key}"
        if key not in known:
            raise unknown_key(name)
        sub = known[key].default_factory
        if is_dataclass(sub):
            _check_keys(value, sub, f"{name}.")


# what a required value (``???`` in a preset) looks like, per env family
REQUIRED_FORMS = {
    ("env.id", "gymnasium"): "a Gymnasium id (env.id=Acrobot-v1) or a class path "
                             "(env.id=your_pkg.your_module:YourEnv)",
    ("env.id", "pettingzoo"): "a PettingZoo env module (env.id=mpe2.simple_reference_v3) or a "
                              "factory path (env.id=your_pkg.your_module:make_env)",
    ("env.id", "aec"): "a PettingZoo turn-based env module (env.id=pettingzoo.classic.go_v5) "
                       "or a factory path (env.id=your_pkg.your_module:make_env)",
    ("env.id", "vmas"): "a VMAS scenario (env.id=navigation, balance, simple_spread, ...)",
}


def _missing(data: Any, prefix: str = "") -> list[str]:
    """Keys whose value is still Hydra's ``???`` (a preset leaves them to the command line)."""
    if isinstance(data, dict):
        return [k for key, v in data.items() for k in _missing(v, f"{prefix}{key}.")]
    return [prefix[:-1]] if data == "???" else []


def _others(n: Any) -> int | None:
    """``${ppo_cli.others:N}``: how many other agents each of N agents has, N - 1, and null
    where there are none (simple_spread's ``num_agent_neighbors`` follows ``N`` so)."""
    try:
        others = int(n) - 1
    except (TypeError, ValueError):
        raise ValueError(f"ppo_cli.others takes a number of agents, not {n!r}") from None
    return others if others > 0 else None


def _spread_feature(name: Any, n: Any) -> str:
    """``${ppo_cli.spread:<feature>,N}``: the ``start:stop`` columns of one feature of mpe2's
    simple_spread with N agents, each seeing every landmark and every other agent (the
    preset's neighbour caps): 6 N observation features, own velocity and position, the
    landmarks' and the other agents' positions relative to the agent (nearest first), the
    other agents' communication; and in env.state(), the N agents' observations one after
    another: ``agent_<i>``, ``agent_<i>_self_vel``, ``agent_<i>_nearest_landmark``."""
    try:
        agents = int(n)
    except (TypeError, ValueError):
        agents = 0
    if agents < 1:
        raise ValueError(f"ppo_cli.spread takes a number of agents, not {n!r}")
    width, landmarks, others = 6 * agents, 4 + 2 * agents, 4 + 4 * agents - 2
    own = {"self_vel": (0, 2), "self_pos": (2, 4), "landmarks": (4, landmarks),
           "nearest_landmark": (4, 6), "other_agents": (landmarks, others),
           "comm": (others, width)}
    text = str(name)
    found = re.fullmatch(r"agent_(\d+)(?:_(self_vel|nearest_landmark))?", text)
    if found:  # a block of the state (past N agents: outside it, which a map then says)
        at = int(found.group(1)) * width
        a, b = own[found.group(2)] if found.group(2) else (0, width)
        return f"{at + a}:{at + b}"
    if text not in own:
        raise ValueError(f"ppo_cli.spread: no feature {text!r} (features: "
                         f"{', '.join(own)}, agent_<i>[_self_vel|_nearest_landmark])")
    a, b = own[text]
    return f"{a}:{b}"


RESOLVERS: dict[str, typing.Callable[..., Any]] = {"ppo_cli.others": _others,
                                                  "ppo_cli.spread": _spread_feature}


def register_resolvers() -> None:
    """The interpolations the presets use beyond OmegaConf's own (``${ppo_cli.others:...}``,
    simple_spread's feature names for its N); registered once per process, before anything
    resolves a composed config."""
    for name, resolver in RESOLVERS.items():
        if not OmegaConf.has_resolver(name):
            OmegaConf.register_new_resolver(name, resolver)


@functools.cache
def _structured_schema() -> DictConfig:
    """The schema as an OmegaConf node, built once per process (about half of a config's
    check); ``OmegaConf.merge`` copies it rather than changing it."""
    return OmegaConf.structured(TrainConfig)


def from_omegaconf(cfg: DictConfig | dict[str, Any]) -> TrainConfig:
    """Check a composed config against the schema and turn it into a :class:`TrainConfig`."""
    register_resolvers()
    raw = OmegaConf.to_container(cfg) if isinstance(cfg, DictConfig) else cfg
    for key in _missing(raw):
        env = raw.get("env", {}) if isinstance(raw, dict) else {}
        form = REQUIRED_FORMS.get((key, str(env.get("family"))), f"{key}=<value>")
        where = f" with env={env['name']}" if key.startswith("env.") and "name" in env else ""
        raise ConfigError(f"{key}: required{where}; give {form}")
    _check_keys(raw, TrainConfig)
    try:
        merged = OmegaConf.merge(_structured_schema(), cfg)
        obj = OmegaConf.to_object(merged)
    except OmegaConfBaseException as e:
        key = getattr(e, "full_key", None) or "config"
        msg = str(e).splitlines()[0]
        raise ConfigError(f"{key}: {msg}") from None
    assert isinstance(obj, TrainConfig)
    return validate(obj)
