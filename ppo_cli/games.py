"""Evaluation for turn-based games (``env.family=aec``): the policy in one seat, an opponent in
the others.

A game's evaluation episode seats the evaluated policy at one seat and an opponent (the
uniformly random legal policy, or a fixed earlier snapshot) at the others; episode ``j`` takes
seat ``j % seats``, so each seat plays its share. Its return is the evaluated seat's, so that
periodic evaluations, best.pt, ``eval.target_return`` and the summary's headline read "the
mean return against random, over the seats" (in a zero-sum game with +1 / -1 / 0 outcomes:
the win rate less the loss rate). :func:`matches` gives the win, draw and loss rates per seat.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ppo_cli.config import is_turn_based
from ppo_cli.evaluate import EvalResult, Evaluator, Policy, evaluate, random_policy


def seated(policy: Policy, opponent: Policy, seat: int) -> Policy:
    """``policy``'s action for the agent at ``seat``, ``opponent``'s for the others."""

    def act(obs: np.ndarray, masks: np.ndarray | None) -> list[np.ndarray]:
        mine, theirs = policy(obs, masks), list(opponent(obs, masks))
        theirs[seat] = mine[seat]
        return theirs

    return act


def ordinal(seat: int) -> str:
    return {0: "first", 1: "second", 2: "third"}.get(seat, f"seat {seat + 1}")


class GameEvaluator(Evaluator):
    """A turn-based game's evaluation episodes: the evaluated policy at seat ``j % seats`` of
    episode ``j`` against the random legal policy (or ``opponent``), its return the seat's."""

    def __init__(self, env_cfg: Any, copies: int, device: Any = "cpu",
                 max_steps: int | None = None):
        super().__init__(env_cfg, copies, device, max_steps)
        self.seats = len(self.agents)

    def random_opponent(self, seed: int) -> Policy:
        """The uniformly random legal policy at every seat, seeded."""
        return random_policy([self.action_spaces[a] for a in self.agents], seed)

    def first_movers(self, games: int, seed: int) -> np.ndarray:
        """The seat that moves first in each of ``games`` games (game ``i`` reset with
        ``seed + i``, as :meth:`seat_games` plays them): fixed in most board games, drawn
        at random each hand in RLCard's card games."""
        env = self.copies[0]
        return np.asarray([int(np.argmax(env.reset(seed=seed + i)[2])) for i in range(games)])

    def seat_games(self, policy: Policy, opponent: Policy, seat: int, games: int, seed: int
                   ) -> np.ndarray:
        """``games`` episodes (episode ``i`` reset with ``seed + i``) of ``policy`` at
        ``seat``: the seat's return in each."""
        if games <= 0:
            return np.zeros(0)
        result = evaluate(seated(policy, opponent, seat), self.copies, games, seed, self.check,
                          self.max_steps)
        return np.asarray(result.agent_returns)[:, seat]

    def __call__(self, policy: Policy, episodes: int, seed: int, first: int = 0,
                 opponent: Policy | None = None) -> EvalResult:
        """Episodes ``first .. first + episodes - 1``: episode ``j`` at seat ``j % seats``,
        listed seat by seat; an episode's agent returns are zero but at its seat."""
        seats = np.arange(first, first + episodes) % self.seats
        returns = np.zeros((episodes, self.seats))
        lengths = np.zeros(episodes, dtype=np.int64)
        terminated = np.zeros(episodes, dtype=bool)
        opp = opponent if opponent is not None else self.random_opponent(seed + first)
        row = cut = 0
        for seat in range(self.seats):
            games = int(np.sum(seats == seat))
            if not games:
                continue
            result = evaluate(seated(policy, opp, seat), self.copies, games,
                              seed + first + seat * episodes, self.check, self.max_steps)
            cut += result.cut
            returns[row:row + games, seat] = np.asarray(result.agent_returns)[:, seat]
            lengths[row:row + games] = result.length
            terminated[row:row + games] = result.terminated
            row += games
        return EvalResult.of(returns, lengths, terminated, cut,
                             seats=np.sort(seats, kind="stable"))  # listed seat by seat


def outcome_rates(returns: np.ndarray) -> dict[str, float]:
    """Win, draw and loss rates and the mean return of one seat's games (a positive return
    is a win, a negative one a loss)."""
    r = np.asarray(returns, dtype=float)
    return {"games": int(r.size), "won": float(np.mean(r > 0)), "drawn": float(np.mean(r == 0)),
            "lost": float(np.mean(r < 0)), "return_mean": float(r.mean())}


def matches(evaluator: GameEvaluator, policy: Policy, opponent: Policy | None, games: int,
            seed: int) -> dict[str, dict[str, Any]]:
    """``games`` games of ``policy`` at each seat against ``opponent`` (default: the random
    legal policy): per seat (keyed by the agent's name) its order, win / draw / loss rates and
    mean return. The order (``as``) is ``first``, ``second``, ... where the seats move in
    their order in every game, else the agent's name; ``moved_first``: the share of the
    seat's games it moved first in."""
    movers = evaluator.first_movers(games, seed)
    fixed = bool((movers == 0).all())
    out = {}
    for seat, agent in enumerate(evaluator.agents):
        opp = opponent if opponent is not None else evaluator.random_opponent(seed + 1000 * seat)
        r = evaluator.seat_games(policy, opp, seat, games, seed)
        out[agent] = {"seat": seat + 1, "as": ordinal(seat) if fixed else agent,
                      "moved_first": float(np.mean(movers == seat)), **outcome_rates(r)}
    return out


def matches_line(records: dict[str, dict[str, Any]], against: str) -> str:
    """``against random: as first won 97.0% (drawn 2.0%, lost 1.0%); as second ...``; where
    the first mover changes from game to game, ``as player_0 (first in 49.6%) won ...``."""
    parts = [f"as {r['as']}{first_share(r)} won {100 * r['won']:.1f}% "
             f"(drawn {100 * r['drawn']:.1f}%, lost {100 * r['lost']:.1f}%)"
             for r in records.values()]
    return f"against {against}: " + "; ".join(parts)


def first_share(record: dict[str, Any]) -> str:
    """`` (first in 49.6%)`` for a seat named by its agent (its order not fixed), else ``""``
    (records from before ``moved_first`` was kept have none)."""
    if record["as"] == ordinal(record["seat"] - 1) or "moved_first" not in record:
        return ""
    return f" (first in {100 * record['moved_first']:.1f}%)"


def make_evaluator(env_cfg: Any, copies: int, device: Any = "cpu",
                   max_steps: int | None = None) -> Evaluator:
    """The evaluator of an env config: a game's (:class:`GameEvaluator`) for a turn-based
    env, else the plain one; ``max_steps``: ``eval.max_episode_steps``."""
    if is_turn_based(env_cfg):
        return GameEvaluator(env_cfg, copies, device, max_steps)
    return Evaluator(env_cfg, copies, device, max_steps)


def games_lines(games: dict[str, Any], random_label: str) -> list[str]:
    """:func:`matches_line` for each opponent a ``games`` record holds (``vs_random``, then
    ``vs_snapshot``); ``random_label`` names the random legal policy."""
    out = []
    for key, against in (("vs_random", random_label), ("vs_snapshot", "the snapshot")):
        records = {k: v for k, v in (games.get(key) or {}).items() if isinstance(v, dict)}
        if records:
            out.append(matches_line(records, against))
    return out

