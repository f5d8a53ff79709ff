"""Self-play for turn-based games (``env.family=aec``): an opponent pool of past snapshots.

Every seat of a game plays the learner (one shared network with the seat in its input by
default, or one network per seat with ``algo.parameter_sharing=none``). Every
``selfplay.snapshot_every`` iterations a copy of the learner's policy joins a pool of at most
``selfplay.pool_size``; each new episode of an env copy faces, with chance
``selfplay.opponent_prob``, a snapshot drawn from the pool (or, with ``selfplay.random_prob``,
the random legal policy) at a random seat. That seat's moves are played by the opponent and
left out of training; the other seats' moves train as usual. Playing past selves keeps the
learner from cycling through strategies that only beat its latest self.

The fixed earlier snapshot that the final evaluation plays against (the reference) is the
policy when ``selfplay.reference_at`` of the iterations are done, saved as
``checkpoints/reference.pt``. The pool, the draws and the reference are in every checkpoint.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
import torch

from ppo_cli.evaluate import Policy, random_policy
from ppo_cli.policy import GroupPolicy, joint_policy

NONE, RANDOM = -1, -2  # an env copy's opponent: the learner itself, the random policy


class SelfPlay:
    """The opponent pool of one run, and which opponent each env copy's episode faces."""

    def __init__(self, run: Any):
        self.run, self.cfg = run, run.cfg.selfplay
        E, self.num_agents = run.num_envs, run.envs.num_agents
        self.rng = np.random.default_rng(run.cfg.seed + 7919)
        self.random = random_policy(run.agent_spaces, run.cfg.seed + 7919)
        self.pool: list[int] = []  # snapshot ids, oldest first
        self.snapshots: dict[int, tuple[int, list[GroupPolicy]]] = {}  # id -> (iteration, ...)
        self.next_id = 0
        self.opponent = np.full(E, NONE, dtype=np.int64)
        self.seat = np.zeros(E, dtype=np.int64)
        self.opening = np.zeros(E, dtype=np.int64)  # random moves each copy's episode opens with
        self.moves = np.zeros(E, dtype=np.int64)  # moves played in each copy's episode
        self.reference: tuple[int, list[GroupPolicy]] | None = None

    # -- snapshots --------------------------------------------------------------------------

    def _copy_policies(self) -> list[GroupPolicy]:
        out = []
        for learner in self.run.learners:
            policy = copy.deepcopy(learner.policy)
            policy.train(False)
            out.append(policy)
        return out

    def iteration_end(self, iteration: int) -> None:
        """Add a snapshot every ``snapshot_every`` iterations; take the reference once."""
        cfg = self.cfg
        if cfg.snapshot_every and iteration % cfg.snapshot_every == 0 and cfg.pool_size:
            self.snapshots[self.next_id] = (iteration, self._copy_policies())
            self.pool.append(self.next_id)
            self.next_id += 1
            del self.pool[:-cfg.pool_size]
            self._forget()
        if self.reference is None and iteration >= math.ceil(
                cfg.reference_at * self.run.cfg.num_iterations):
            self.reference = (iteration, self._copy_policies())
            self.run.save("reference")

    def _forget(self) -> None:
        """Drop snapshots that left the pool and that no episode in flight still faces."""
        used = set(self.pool) | set(self.opponent[self.opponent >= 0].tolist())
        for key in [k for k in self.snapshots if k not in used]:
            del self.snapshots[key]

    def reference_policy(self, deterministic: bool = False) -> Policy | None:
        """The reference snapshot (sampled: a fixed but not a single line of play; None
        before it was taken)."""
        if self.reference is None:
            return None
        return joint_policy(self.reference[1], self.num_agents, deterministic)

    @property
    def reference_step(self) -> int | None:
        return None if self.reference is None else self.reference[0] * self.run.cfg.batch_size

    # -- the episodes' opponents ---------------------------------------------------------------

    def draw(self, copies: Any) -> None:
        """New episodes in the env copies ``copies`` (indices): each faces the learner
        itself, a snapshot or the random policy, at a random seat."""
        cfg = self.cfg
        for e in copies:
            u = self.rng.random()
            if u < cfg.opponent_prob:  # a past self; the learner itself before the first
                self.opponent[e] = (self.pool[int(self.rng.integers(len(self.pool)))]
                                    if self.pool else NONE)
            elif u < cfg.opponent_prob + cfg.random_prob:
                self.opponent[e] = RANDOM
            else:
                self.opponent[e] = NONE
            self.seat[e] = int(self.rng.integers(self.num_agents))
            self.moves[e] = 0
            if cfg.random_opening:
                self.opening[e] = int(self.rng.integers(cfg.random_opening + 1))

    def play(self, t: int, actions: list[Any], obs: np.ndarray, mask: np.ndarray | None
             ) -> None:
        """Step ``t``'s actions: the opponents' seats get their opponent's move, and the
        episodes still in their random opening get random moves at every seat (in place);
        those rows are left out of the learners' training."""
        opening = self.moves < self.opening
        self.moves += 1
        faced = self.opponent != NONE
        for who in np.unique(self.opponent[faced]):
            policy = (self.random if who == RANDOM else
                      joint_policy(self.snapshots[int(who)][1], self.num_agents, False))
            rows = np.flatnonzero(self.opponent == who)
            self._override(actions, policy(obs[rows], None if mask is None else mask[rows]),
                           rows, self.seat[rows])
        if opening.any():
            rows = np.flatnonzero(opening)
            moves = self.random(obs[rows], None if mask is None else mask[rows])
            for s in range(self.num_agents):
                self._override(actions, moves, rows, np.full(rows.size, s))
        for learner in self.run.learners:
            for j, i in enumerate(learner.group.indices):
                out = (faced & (self.seat == i)) | opening
                if out.any():
                    learner.alive[t, torch.as_tensor(out), j] = 0.0

    @staticmethod
    def _override(actions: list[Any], moves: Any, rows: np.ndarray, seats: np.ndarray
                  ) -> None:
        """``moves`` (one policy's, for the env copies ``rows``) in place of the actions of
        copy ``rows[k]``'s seat ``seats[k]``."""
        for s in np.unique(seats):
            mine = seats == s
            actions[s][torch.as_tensor(rows[mine])] = torch.as_tensor(
                np.asarray(moves[s])[mine]).to(actions[s].device, actions[s].dtype)

    # -- checkpoints ----------------------------------------------------------------------------

    @staticmethod
    def _weights(policies: list[GroupPolicy]) -> list[dict[str, Any]]:
        return [{"model": p.agent.state_dict(),
                 "obs_norm": p.obs_norm.state_dict() if p.obs_norm is not None else None}
                for p in policies]

    def state_dict(self) -> dict[str, Any]:
        return {
            "pool": list(self.pool), "next_id": self.next_id,
            "snapshots": {k: (it, self._weights(p)) for k, (it, p) in self.snapshots.items()},
            "reference": (None if self.reference is None else
                          (self.reference[0], self._weights(self.reference[1]))),
            "opponent": self.opponent.copy(), "seat": self.seat.copy(),
            "opening": self.opening.copy(), "moves": self.moves.copy(),
            "rng": self.rng.bit_generator.state,
        }

    def _policies(self, weights: list[dict[str, Any]]) -> list[GroupPolicy]:
        out = self._copy_policies()
        for policy, saved in zip(out, weights, strict=True):
            policy.load(saved)
        return out

    def load_state_dict(self, data: dict[str, Any]) -> None:
        self.pool, self.next_id = list(data["pool"]), int(data["next_id"])
        self.snapshots = {int(k): (it, self._policies(w))
                          for k, (it, w) in data["snapshots"].items()}
        ref = data["reference"]
        self.reference = None if ref is None else (ref[0], self._policies(ref[1]))
        self.opponent, self.seat = data["opponent"].copy(), data["seat"].copy()
        if "opening" in data:  # checkpoints from before random openings have none
            self.opening, self.moves = data["opening"].copy(), data["moves"].copy()
        self.rng.bit_generator.state = data["rng"]
