"""One group of agents' learner: its networks, optimizer, normalizers and rollout storage.

The trainer holds one :class:`GroupLearner` per group of agents (see :mod:`ppo_cli.groups`);
with ``algo.parameter_sharing=all`` (or on an env whose agents are alike) there is one. Each
reads its agents' rows ``[:, indices, :obs_dim]`` of the env arrays, and the global state.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import torch
from torch.distributions import Distribution

from ppo_cli.advantages import compute_gae, compute_gae_turns
from ppo_cli.config import TrainConfig, is_turn_based
from ppo_cli.distributed import World
from ppo_cli.envs.spaces import action_shape, state_space
from ppo_cli.groups import Group, make_groups
from ppo_cli.networks import CategoricalHead, MultiCategorical, SDEHead, StateDependentNormal
from ppo_cli.normalization import RunningMeanStd
from ppo_cli.optim import Adam
from ppo_cli.policy import Array, GroupPolicy, as_tensor
from ppo_cli.update import (
    Batch,
    Sequences,
    compiled_loss,
    explained_variance,
    minibatch_loss,
    ppo_update,
)


def team_reward(reward: torch.Tensor, alive: torch.Tensor, mode: str) -> torch.Tensor:
    """A group's per-agent rewards ``[..., A]`` -> what each agent trains on: ``individual``,
    or the team reward ``sum`` / ``mean`` over the group's (present) agents."""
    if mode == "individual":
        return reward
    team = reward.sum(-1, keepdim=True)
    if mode == "mean":
        team = team / alive.sum(-1, keepdim=True).clamp(min=1)
    return team.expand_as(reward)


class Pieces:
    """A recurrent policy's rollout ``[T, E, A, ...]`` as sequences: each agent's steps in one
    env copy, cut at every ``length``-th step and where an episode starts, each piece padded
    to ``length`` rows.

    No episode starts inside a piece, so that the update runs each network once over all
    pieces (a reset inside a sequence would split the layer's call); a piece starts from the
    state stored at its first step, or from zeros where an episode starts there
    (:meth:`initial`). Padding rows repeat a real row and are left out of every loss by the
    mask.
    """

    def __init__(self, starts: torch.Tensor, length: int):
        T, E, A = starts.shape
        rows = E * A
        grid = torch.zeros(T, dtype=torch.bool, device=starts.device)
        grid[::length] = True
        starts = starts.permute(1, 2, 0).reshape(-1)  # [rows * T], row by row
        cut = starts | grid.repeat(rows)
        piece = cut.long().cumsum(0) - 1
        steps = torch.arange(rows * T, device=starts.device)
        self.begin = steps[cut]  # each piece's first step (of the rows * T)
        pos = steps - self.begin[piece]
        index = torch.full((len(self.begin), length), -1, dtype=torch.long,
                           device=starts.device)
        index[piece, pos] = steps
        self.valid = (index >= 0).reshape(-1)
        self.index = index.clamp(min=0).reshape(-1)
        self.length = length
        self.reset = starts[self.begin]  # the piece begins an episode: from zeros

    def rows(self, x: torch.Tensor) -> torch.Tensor:
        """``x [T, E, A, ...]`` -> ``[pieces * length, ...]``."""
        return x.movedim(0, 2).reshape(-1, *x.shape[3:])[self.index]

    def first(self, states: torch.Tensor) -> torch.Tensor:
        """Stored states ``[T, E, A, k, H]`` -> each piece's state at its first step."""
        return states.movedim(0, 2).reshape(-1, *states.shape[3:])[self.begin]

    def initial(self, states: torch.Tensor) -> torch.Tensor:
        """Stored states ``[T, E, A, k, H]`` -> the state each piece runs from: the state at
        its first step, zeros where an episode starts there (the reset, applied once here
        rather than at every epoch's forward)."""
        first = self.first(states)
        return first * (~self.reset).to(first.dtype)[:, None, None]


class GroupLearner:
    """Actor, critic, optimizer, value / observation normalization and the ``[T, E, A_g, ...]``
    rollout storage of one group of agents."""

    def __init__(self, group: Group, obs_dim: int, state_dim: int,
                 action_space: gym.Space[Any], has_action_mask: bool, cfg: TrainConfig,
                 device: torch.device, obs_space: gym.Space[Any] | None = None,
                 state_space: gym.Space[Any] | None = None, num_envs: int | None = None,
                 world: World | None = None, team: tuple[int, ...] | None = None):
        a = cfg.algo
        T, E, A = a.num_steps, num_envs or cfg.env.num_envs, len(group.indices)
        self.group, self.algo, self.device = group, a, device
        # the ranks of a data-parallel run (ppo_cli.distributed): this process's env copies
        # are ``E`` of the run's; gradients and statistics are summed over the ranks
        self.world = world if world is not None else World()
        # a turn-based game (env.family=aec): ``alive`` is the agent whose move it is, and
        # advantages run over each agent's own moves (compute_gae_turns)
        self.turns = is_turn_based(cfg.env)
        # the acting part (networks, observation statistics), shared with evaluation
        self.policy = GroupPolicy(group, obs_dim, state_dim, action_space, cfg, device,
                                  obs_space, state_space)
        self.agent, self.obs_norm = self.policy.agent, self.policy.obs_norm
        self.rows, self.sel, self.obs_dim = self.policy.rows, self.policy.sel, obs_dim
        # the agents (env order) whose rewards make this group's team reward (reward_teams),
        # where they are not the group's own: None for the group itself
        self.team = (list(team) if team is not None and tuple(team) != tuple(group.indices)
                     else None)
        # fused Adam: one kernel for all parameters (CPU and CUDA, torch >= 2.4); with
        # algo.critic_lr, the actor's and the critic's parameters are its two groups, each
        # with its own rate (``scale``: its share of algo.lr, which the schedule anneals)
        params: Any = self.agent.parameters()
        if a.critic_lr is not None:
            params = [{"params": self.agent.actor_parameters(), "scale": 1.0},
                      {"params": self.agent.critic_parameters(), "scale": a.critic_lr / a.lr}]
        self.optimizer = Adam(params, lr=a.lr, eps=a.adam_eps, fused=True)
        # the minibatch step's forward passes and loss, compiled where algo.compile asks
        self.loss_fn = compiled_loss(device) if a.compile else minibatch_loss
        self.value_norm = RunningMeanStd() if a.value_norm else None
        discrete = isinstance(action_space, gym.spaces.Discrete)
        self.n_actions = self.policy.n_actions

        def zeros(*shape: int, dtype: torch.dtype = torch.float32) -> torch.Tensor:
            return torch.zeros(shape, dtype=dtype, device=device)

        self.act_shape = action_shape(action_space)
        continuous = isinstance(action_space, gym.spaces.Box)
        self.obs = zeros(T, E, A, obs_dim)
        self.state = zeros(T, E, state_dim)
        self.alive = zeros(T, E, A)
        self.actions = zeros(T, E, A, *self.act_shape,
                             dtype=torch.float32 if continuous else torch.long)
        self.logprobs = zeros(T, E, A)
        # critic values in return units (denormalized), computed for the whole rollout in one
        # batched pass after it (rollout_values), not at every step
        self.values = zeros(T, E, A)
        self.final_values = zeros(T, E, A)  # bootstrap values of truncated agents
        # (step, critic inputs of the observation that ended it) for steps that truncated; a
        # recurrent critic's (step, value) of it, taken at once from its state after the step
        self._finals: list[tuple[int, torch.Tensor, torch.Tensor]] = []
        self._final_values: list[tuple[int, torch.Tensor]] = []
        self.masks = (zeros(T, E, A, self.n_actions, dtype=torch.bool)
                      if has_action_mask and discrete else None)
        self.next_obs, self.next_state = self.obs[0], self.state[0]
        self.next_alive = self.alive[0]
        self.next_mask: torch.Tensor | None = None
        # a recurrent policy's states: the actor's and critic's at each step ([T, E, A, k, H],
        # before that step's reset) and the steps where an agent's episode starts anew; the
        # states carried from step to step, and where the next step starts an episode
        self.recurrent = self.agent.recurrent
        if self.recurrent:
            memory = self.agent.actor_memory
            assert memory is not None
            self.actor_states = memory.initial(T, E, A, device=device)
            self.critic_states = memory.initial(T, E, A, device=device)
            self.starts = zeros(T, E, A, dtype=torch.bool)
            self.actor_state = memory.initial(E, A, device=device)
            self.critic_state = memory.initial(E, A, device=device)
            self.next_start = torch.ones((E, A), dtype=torch.bool, device=device)
        # gSDE (model.sde): one noise matrix per (env copy, agent) row, drawn at the first step
        # of each rollout and every model.sde_sample_freq steps
        self.sde_every = cfg.model.sde_sample_freq if isinstance(self.agent.head, SDEHead) else 0
        self.exploration: torch.Tensor | None = None

    # -- env arrays -> this group's network inputs -------------------------------------------

    def rows_of(self, obs: Array) -> torch.Tensor:
        """This group's rows of ``obs [..., A_all, D]``, without the padding."""
        return self.policy.rows_of(obs)

    def inputs(self, obs: Array, state: Array, alive: Array | None
               ) -> tuple[torch.Tensor, torch.Tensor]:
        """This group's rows of ``obs`` and the state ``[..., S]``, normalized
        where ``algo.norm_obs`` is on (statistics updated when ``alive`` is given: training
        data)."""
        o = self.rows_of(obs)
        st = as_tensor(state, self.device)
        if self.obs_norm is None:
            return o, st
        update = alive is not None
        mask = as_tensor(alive, self.device)[..., self.sel] if alive is not None else None
        return self.obs_norm.obs(o, mask, update), self.obs_norm.state(st, update)

    def legal(self, mask: Array | None) -> torch.Tensor | None:
        """This group's columns of the env's ``[..., A_all, n]`` action mask."""
        return self.policy.legal(mask)

    def receive(self, obs: Array, state: Array, alive: Array, mask: Array | None,
                ended: torch.Tensor | None = None) -> None:
        """The env's next observation (training data: normalizer statistics are updated).
        ``ended [E, A_all]``: the agents whose episode ended at the step before (None: every
        episode starts here, after a reset); a recurrent policy starts their state anew, and
        that of agents not present and of agents present again after a step absent (the
        first real step after a numpy vector env's autoreset step)."""
        was_absent = self.next_alive == 0
        self.next_obs, self.next_state = self.inputs(obs, state, alive)
        self.next_alive = as_tensor(alive, self.device)[:, self.sel].float()
        self.next_mask = self.legal(mask)
        if self.recurrent:
            absent = self.next_alive == 0
            self.next_start = (absent | was_absent | ended[:, self.sel]) if ended is not None else (
                torch.ones_like(absent))

    def _team_reward(self, rewards: torch.Tensor, present: Array | None) -> torch.Tensor:
        """What this group's agents train on, ``[T, E, A_g]``, of the rollout's ``[T, E,
        A_all]`` rewards: their own (``algo.reward=individual``), or their team's summed or
        averaged over its present agents."""
        if self.team is None:
            return team_reward(rewards[:, :, self.sel], self.alive, self.algo.reward)
        assert present is not None, "a team of other groups' agents needs who was present"
        team = team_reward(rewards[:, :, self.team],
                           as_tensor(present, self.device)[:, :, self.team].float(),
                           self.algo.reward)
        return team[..., :1].expand(*team.shape[:-1], len(self.group.indices))

    def carry(self) -> dict[str, Any]:
        """The last observation as received (normalized), which the next rollout starts from,
        and a recurrent policy's states."""
        held = [("obs", self.next_obs), ("state", self.next_state), ("alive", self.next_alive),
                ("mask", self.next_mask)]
        if self.recurrent:
            held += [("actor_state", self.actor_state), ("critic_state", self.critic_state),
                     ("start", self.next_start)]
        return {k: None if v is None else v.clone() for k, v in held}

    def set_carry(self, carry: dict[str, Any]) -> None:
        """Put back what :meth:`carry` returned."""
        dev = self.device
        self.next_obs, self.next_state = carry["obs"].to(dev), carry["state"].to(dev)
        self.next_alive = carry["alive"].to(dev)
        self.next_mask = None if carry["mask"] is None else carry["mask"].to(dev)
        if self.recurrent:
            self.actor_state = carry["actor_state"].to(dev)
            self.critic_state = carry["critic_state"].to(dev)
            self.next_start = carry["start"].to(dev)

    def _denormalized(self, v: torch.Tensor) -> torch.Tensor:
        return self.value_norm.denormalize(v) if self.value_norm is not None else v

    def _recurrent_value(self, obs: torch.Tensor, state: torch.Tensor, start: torch.Tensor
                         ) -> tuple[torch.Tensor, torch.Tensor]:
        """A recurrent critic's values (return units) of one step from its carried state, and
        the state after it."""
        v, after = self.agent.value_sequence(self.agent.critic_input(obs, state)[None],
                                             self.critic_state, start[None])
        return self._denormalized(v[0]), after

    def values_of(self, obs: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """Values in return units (the critic's outputs, denormalized under value_norm)."""
        if self.agent.global_critic and not self.agent.agent_id:  # once per step, not agent
            v = self.agent.value(state).unsqueeze(-1).expand(*state.shape[:-1], len(self.rows))
        else:
            v = self.agent.value(self.agent.critic_input(obs, state))
        return self._denormalized(v)

    # -- rollout --------------------------------------------------------------------------------

    @torch.no_grad()
    def act(self, t: int) -> torch.Tensor:
        """Store the current observation at step ``t``, sample actions ``[E, A_g, ...]`` (on
        the run's device; the critic's values come after the rollout, in rollout_values)."""
        self.obs[t], self.state[t], self.alive[t] = self.next_obs, self.next_state, self.next_alive
        if self.masks is not None and self.next_mask is not None:
            self.masks[t] = self.next_mask
        if self.recurrent:
            return self._act_recurrent(t)
        head = self.agent.head
        if isinstance(head, CategoricalHead):  # a Discrete action: no distribution built
            features = self.agent.actor_body(self.agent.actor_input(self.next_obs))
            action, self.logprobs[t] = head.sample(features, self.next_mask)
            self.actions[t] = action
            return action
        dist = self.agent.dist(self.agent.actor_input(self.next_obs), self.next_mask)
        action = self._sample(dist, t)
        self.actions[t] = action
        self.logprobs[t] = dist.log_prob(action)
        return action

    def _act_recurrent(self, t: int) -> torch.Tensor:
        """One step of a recurrent actor and critic from their carried states (the critic's
        value is taken here: its state moves with every step)."""
        start = self.next_start
        self.starts[t], self.actor_states[t] = start, self.actor_state
        self.critic_states[t] = self.critic_state
        mask = None if self.next_mask is None else self.next_mask[None]
        dist, self.actor_state = self.agent.dist_sequence(
            self.agent.actor_input(self.next_obs)[None], self.actor_state, start[None], mask)
        action = self._sample(dist, t)
        self.actions[t] = action[0]
        self.logprobs[t] = dist.log_prob(action)[0]
        self.values[t], self.critic_state = self._recurrent_value(
            self.next_obs, self.next_state, start)
        return action[0]

    def _sample(self, dist: Distribution | MultiCategorical, t: int) -> torch.Tensor:
        """The rollout's action of step ``t``: a sample of ``dist``; under gSDE, the mean plus
        the features times the rows' noise matrices, drawn anew where it is due."""
        if not self.sde_every:
            return dist.sample()
        assert isinstance(dist, StateDependentNormal) and isinstance(self.agent.head, SDEHead)
        if t == 0 or self.exploration is None or (self.sde_every > 0 and t % self.sde_every == 0):
            self.exploration = self.agent.head.noise(tuple(self.next_alive.shape))
        return dist.explore(self.exploration)

    @torch.no_grad()
    def bootstrap(self, t: int, final_obs: Array, final_state: Array) -> None:
        """Keep the observation that truncated step ``t``'s trajectories, to bootstrap from
        (nothing to keep where the time limit ends the return: algo.bootstrap_truncated=false)."""
        if not self.algo.bootstrap_truncated:
            return
        obs, state = self.inputs(final_obs, final_state, None)
        if self.recurrent:  # the critic's state after step t is the one that saw the final obs
            no_start = torch.zeros_like(self.next_start)
            self._final_values.append((t, self._recurrent_value(obs, state, no_start)[0]))
            return
        # copies: an env may hand out views of buffers that its next step overwrites
        self._finals.append((t, obs.clone(), state.clone()))

    @torch.no_grad()
    def rollout_values(self) -> torch.Tensor:
        """The critic's values of the whole rollout (``values``, ``final_values``) in one
        batched pass each, and of the observation after it (returned). The weights and the
        normalizers' statistics do not change during a rollout, so these are the values a
        step-by-step evaluation would give. A recurrent critic's values were taken step by
        step during the rollout (:meth:`act`, :meth:`bootstrap`)."""
        self.final_values.zero_()
        if self.recurrent:
            for t, value in self._final_values:
                self.final_values[t] = value
            return self._recurrent_value(self.next_obs, self.next_state, self.next_start)[0]
        self.values[:] = self.values_of(self.obs, self.state)
        if self._finals:
            steps = [t for t, _, _ in self._finals]
            fv = self.values_of(torch.stack([o for _, o, _ in self._finals]),
                                torch.stack([s for _, _, s in self._finals]))
            self.final_values[steps] = fv
        return self.values_of(self.next_obs, self.next_state)

    # -- update ---------------------------------------------------------------------------------

    def update(self, rewards: Array, terminated: Array, truncated: Array,
               done: Array, lr: float, clip_coef: float | None,
               generator: torch.Generator,
               check: Callable[[], None] | None = None,
               present: Array | None = None) -> dict[str, float]:
        """GAE and the PPO epochs on this group's rows of the rollout's ``[T, E, A_all]``
        rewards and flags (``done [T, E]``; ``present``: who acted, for a :attr:`team`'s
        mean). Returns the update's statistics. ``check`` is called before each minibatch
        step (a stop asked raises there)."""
        a, dev = self.algo, self.device
        for param_group in self.optimizer.param_groups:
            param_group["lr"] = lr * param_group.get("scale", 1.0)
        with torch.no_grad():
            rew = self._team_reward(as_tensor(rewards, dev), present)
            term = as_tensor(terminated, dev)[:, :, self.sel]
            trunc = as_tensor(truncated, dev)[:, :, self.sel]
            episode_end = term | trunc | as_tensor(done, dev)[..., None]
            if not a.bootstrap_truncated:  # a time limit ends the return as a terminal state
                term, trunc = term | trunc, torch.zeros_like(trunc)
            last_values = self.rollout_values()
            next_values = torch.cat([self.values[1:], last_values[None]])
            next_values = torch.where(trunc, self.final_values, next_values)
            if self.turns:  # a turn-based game: each agent's transitions are its own moves
                advantages, returns = compute_gae_turns(
                    rew, self.values, next_values, self.alive, term, episode_end, a.gamma,
                    a.gae_lambda)
            else:
                advantages, returns = compute_gae(rew, self.values, next_values, term,
                                                  episode_end, a.gamma, a.gae_lambda)
            self._finals.clear()  # this rollout's; the next one collects its own
            self._final_values.clear()
            # the rollout as rows: step-major, or, for a recurrent policy, in its pieces
            pieces = (Pieces(self.starts, a.chunk_length or a.num_steps) if self.recurrent
                      else None)

            def flat(x: torch.Tensor) -> torch.Tensor:
                return pieces.rows(x) if pieces is not None else x.reshape(-1, *x.shape[3:])

            mask = flat(self.alive) if pieces is None else flat(self.alive) * pieces.valid
            flat_returns = flat(returns)
            flat_values = flat(self.values)
            ev = explained_variance(flat_values, flat_returns, mask)
            if self.value_norm is not None:
                # the critic learns normalized targets; the old values that value clipping is
                # centred on are normalized with the same (updated) statistics as the targets,
                # so that the clip window is around the old prediction in the targets' units
                self.value_norm.update(flat_returns[mask > 0])
                self.world.merge([self.value_norm])  # the targets of every rank
                flat_returns = self.value_norm.normalize(flat_returns)
                flat_values = self.value_norm.normalize(flat_values)
            n = mask.shape[0]
            # a global critic without agent ids reads the same state for each agent of a
            # step: where minibatches hold whole steps, the update runs it once per step
            by_step = a.num_minibatches == 1 or a.minibatch_by_step is not False
            shared = (len(self.rows) if by_step and self.agent.global_critic
                      and not self.agent.agent_id and len(self.rows) > 1
                      and not self.recurrent else 1)
            critic_in = (self.state.reshape(n // shared, -1) if shared > 1 else
                         flat(self.agent.critic_input(self.obs, self.state)))
            sequences = None
            if pieces is not None:
                sequences = Sequences(pieces.length, pieces.initial(self.actor_states),
                                      pieces.initial(self.critic_states))
            batch = Batch(
                actor_in=flat(self.agent.actor_input(self.obs)),
                critic_in=critic_in,
                critic_shared=shared,
                actions=flat(self.actions),
                logprobs=flat(self.logprobs),
                advantages=flat(advantages),
                returns=flat_returns,
                values=flat_values,
                mask=mask,
                action_mask=None if self.masks is None else flat(self.masks),
                sequences=sequences,
            )
        stats = ppo_update(self.agent, self.optimizer, batch, a, clip_coef, generator, check,
                           self.world, self.loss_fn)
        stats["explained_variance"] = ev
        return stats

    # -- evaluation and checkpoints -------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        return {
            "agents": list(self.group.agents),
            "model": self.agent.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "value_norm": self.value_norm.state_dict() if self.value_norm is not None else None,
            "obs_norm": self.obs_norm.state_dict() if self.obs_norm is not None else None,
        }

    def load_state_dict(self, data: dict[str, Any]) -> None:
        self.policy.load(data)
        self.optimizer.load_state_dict(data["optimizer"])
        if self.value_norm is not None and data.get("value_norm") is not None:
            self.value_norm.load_state_dict(data["value_norm"])

    def train(self, mode: bool = True) -> None:
        self.policy.train(mode)


def make_learners(envs: Any, groups: list[Group], cfg: TrainConfig, device: torch.device,
                  world: World | None = None) -> list[GroupLearner]:
    """One learner per group, for ``envs`` (an env or vector env: its agents' spaces and
    observation sizes, and its number of copies; ``world``: the ranks of a data-parallel
    run)."""
    state = state_space(envs)
    teams = reward_teams(envs, groups, cfg)
    return [GroupLearner(g, envs.obs_dims[g.indices[0]], envs.state_dim,
                         envs.action_spaces[g.agents[0]], envs.has_action_mask, cfg, device,
                         envs.observation_spaces[g.agents[0]], state,
                         num_envs=getattr(envs, "num_envs", None), world=world, team=team)
            for g, team in zip(groups, teams, strict=True)]


def reward_teams(envs: Any, groups: list[Group], cfg: TrainConfig) -> list[tuple[int, ...]]:
    """Per group, the agents whose rewards make its team reward (``algo.reward=sum|mean``):
    the group itself; under ``algo.parameter_sharing=none``, where each agent is a group of
    its own, the agents that ``group`` sharing would put with it (alike spaces and name
    prefix: every agent of LBF or RWARE, a side of simple_tag), as EPyMARL's common reward
    without parameter sharing."""
    if cfg.algo.parameter_sharing != "none" or cfg.algo.reward == "individual":
        return [g.indices for g in groups]
    alike = make_groups(envs.agents, envs.observation_spaces, envs.action_spaces, "group")
    team_of = {i: g.indices for g in alike for i in g.indices}
    return [team_of[g.indices[0]] for g in groups]
