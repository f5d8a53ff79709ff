"""Turn-based games (env.family=aec): the adapter against a hand-played game of tictactoe,
the turn-based advantages on it, the game evaluation's seats, self-play's opponent pool, and
bad input."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import torch

from ppo_cli.advantages import compute_gae_turns
from ppo_cli.config import TrainConfig
from ppo_cli.envs import make_env
from ppo_cli.envs.aec_env import IllegalAction, TurnBasedEnv
from ppo_cli.errors import ConfigError
from ppo_cli.evaluate import evaluate, random_policy
from ppo_cli.games import GameEvaluator, matches, outcome_rates, seated
from tests.conftest import compose_cfg, run_cli, run_tool

TICTACTOE = "pettingzoo.classic.tictactoe_v3"


def one_hot(n: int, i: int) -> list[np.ndarray]:
    """Actions for both seats: ``i`` for each (only the mover's is used)."""
    return [np.array(i), np.array(i)]


def test_a_hand_played_game_of_tictactoe() -> None:
    """player_1 takes squares 0, 1, 2 (a line), player_2 takes 3 and 4: one move per step,
    the mover alone alive, the taken squares illegal, the loser's -1 on the winner's move."""
    env = TurnBasedEnv(TICTACTOE, {})
    obs, state, alive = env.reset(seed=0)
    assert env.agents == ["player_1", "player_2"] and env.has_action_mask
    assert obs.shape == (2, 18) and state.shape == (36,)
    assert alive.tolist() == [True, False]
    assert env.action_mask is not None and env.action_mask[0].all()
    rewards, alives, ends = [], [alive.tolist()], []
    for k, move in enumerate([0, 3, 1, 4, 2]):
        step = env.step(one_hot(9, move))
        rewards.append(step.reward.tolist())
        ends.append(step.done)
        alives.append(step.alive.tolist())
        if not step.done:
            mover = alives[-1].index(True)
            taken = [0, 3, 1, 4, 2][:k + 1]
            assert not env.action_mask[mover, taken].any()
            assert env.action_mask[mover].sum() == 9 - len(taken)
            # the mover's own observation shows the board from its side: its pieces first
            np.testing.assert_array_equal(step.obs[mover].reshape(3, 3, 2).sum(), k + 1)
    assert alives[:5] == [[True, False], [False, True]] * 2 + [[True, False]]
    assert rewards == [[0, 0]] * 4 + [[1.0, -1.0]]
    assert ends == [False] * 4 + [True]
    assert step.terminated.tolist() == [True, True]
    # the turn-based advantages of this game (values 0, gamma = lambda = 1): each player's
    # every move gets its outcome, the loser's -1 arriving on the winner's move
    acting = torch.tensor(alives[:5])
    r = torch.tensor(rewards)
    term = torch.tensor([[e, e] for e in ends])
    adv, _ = compute_gae_turns(r, torch.zeros(5, 2), torch.zeros(5, 2), acting, term, term,
                               1.0, 1.0)
    assert adv[:, 0].tolist() == [1.0, 0.0, 1.0, 0.0, 1.0]
    assert adv[:, 1].tolist() == [0.0, -1.0, 0.0, -1.0, 0.0]
    env.close()


def test_an_illegal_move_never_reaches_the_env() -> None:
    env = TurnBasedEnv(TICTACTOE, {})
    env.reset(seed=0)
    env.step(one_hot(9, 4))
    board = env.env.unwrapped.board.squares.copy()
    with pytest.raises(IllegalAction, match=r"player_2.*move 4.*legal: \[0, 1, 2, 3, 5"):
        env.step(one_hot(9, 4))
    assert env.env.unwrapped.board.squares == board  # the env never saw it
    step = env.step(one_hot(9, 0))  # the game goes on with a legal move
    assert not step.done and step.alive.tolist() == [True, False]


def first_legal(obs: np.ndarray, masks: np.ndarray | None) -> list[np.ndarray]:
    """Each seat's lowest legal square."""
    assert masks is not None
    move = masks.argmax(-1)  # [P, A]
    return [move[:, 0], move[:, 1]]


def last_legal(obs: np.ndarray, masks: np.ndarray | None) -> list[np.ndarray]:
    """Each seat's highest legal square."""
    assert masks is not None
    move = masks.shape[-1] - 1 - masks[..., ::-1].argmax(-1)
    return [move[:, 0], move[:, 1]]


def test_each_seat_is_played_by_the_evaluated_policy_against_the_opponent() -> None:
    """Two different fixed policies: the game evaluation's outcome at each seat is the game
    played with the evaluated policy at that seat and the opponent at the other."""
    cfg = compose_cfg(["env=tictactoe"])
    ev = GameEvaluator(cfg.env, 2)
    try:
        out = matches(ev, first_legal, last_legal, 4, 0)
        for seat, agent in enumerate(ev.agents):
            def both(obs: np.ndarray, masks: np.ndarray | None, seat: int = seat
                     ) -> list[np.ndarray]:
                mine, theirs = first_legal(obs, masks), last_legal(obs, masks)
                return [mine[i] if i == seat else theirs[i] for i in range(2)]

            direct = np.asarray(evaluate(both, ev.copies, 4, 0).agent_returns)[:, seat]
            assert out[agent]["return_mean"] == direct.mean()
        # lowest-first as first: 0, 1, 2 while the other fills 8, 7 (a line at move 5)
        assert out["player_1"]["won"] == 1.0
        # as second against highest-first: 8, 7, 6 (a line) before the lowest squares do
        assert out["player_2"]["lost"] == 1.0
        assert ev(first_legal, 4, 0, opponent=last_legal).length == [5, 5, 5, 5]
        # the board each seat's game ends on (1: the first player's marks, 2: the second's):
        # the evaluated policy takes the highest squares, at its seat only
        boards = []
        for seat in (0, 1):
            ev.seat_games(last_legal, first_legal, seat, 1, 0)
            boards.append(list(ev.copies[0].env.unwrapped.board.squares))
        assert boards == [[2, 2, 0, 0, 0, 0, 1, 1, 1], [1, 1, 1, 0, 0, 0, 0, 2, 2]]
    finally:
        ev.close()


def test_a_seat_is_named_first_only_where_it_moved_first_in_every_game() -> None:
    """Tictactoe's first player moves first in every game: its seats are "first" and
    "second". Leduc's first mover is drawn each hand: its seats go by the agents' names, with
    the share of hands each moved first in, and the line says it."""
    from ppo_cli.games import matches_line

    for preset, labels in (("tictactoe", ["first", "second"]),
                           ("leduc_holdem", ["player_0", "player_1"])):
        ev = GameEvaluator(compose_cfg([f"env={preset}"]).env, 2)
        try:
            rand = random_policy([ev.action_spaces[a] for a in ev.agents], 0)
            out = matches(ev, rand, None, 40, 0)
        finally:
            ev.close()
        assert [r["as"] for r in out.values()] == labels
        shares = [r["moved_first"] for r in out.values()]
        assert sum(shares) == 1.0
        line = matches_line(out, "random")
        if preset == "tictactoe":
            assert shares == [1.0, 0.0] and line.startswith("against random: as first won")
        else:
            assert 0.2 < shares[0] < 0.8, shares
            assert f"as player_0 (first in {100 * shares[0]:.1f}%) won" in line


@pytest.mark.slow
def test_the_evaluated_policy_plays_its_seat_and_the_opponent_the_other() -> None:
    """The same deterministic line both ways: the policy that always takes the lowest legal
    square wins as first (0, 2, 4, 6 against 1, 3, 5: the diagonal 2-4-6 at the 7th move) and
    so loses as second."""
    cfg = compose_cfg(["env=tictactoe"])
    ev = GameEvaluator(cfg.env, 4)
    try:
        out = matches(ev, first_legal, first_legal, 10, 0)
        assert out["player_1"]["as"] == "first" and out["player_1"]["won"] == 1.0
        assert out["player_2"]["as"] == "second" and out["player_2"]["lost"] == 1.0
        # the headline evaluation: episode j at seat j % 2, its return the seat's
        result = ev(first_legal, 6, 0, opponent=first_legal)
        assert result.return_sum == [1.0] * 3 + [-1.0] * 3
        assert result.length == [7] * 6
        # against the random legal policy: seat 1 wins more than seat 2 with the same policy
        rand = random_policy([ev.action_spaces[a] for a in ev.agents], 0)
        direct = evaluate(seated(rand, rand, 0), ev.copies, 200, 0)
        both = np.asarray(direct.agent_returns)
        assert both.sum(1).tolist() == [0.0] * 200  # zero-sum
        first = outcome_rates(both[:, 0])
        # random play: the first player wins about 58%, the second about 29%
        assert 0.45 < first["won"] < 0.7 and 0.18 < first["lost"] < 0.4
    finally:
        ev.close()


def test_outcome_rates_count_wins_draws_and_losses() -> None:
    r = outcome_rates(np.array([1.0, 0.0, -1.0, 1.0]))
    assert r == {"games": 4, "won": 0.5, "drawn": 0.25, "lost": 0.25, "return_mean": 0.25}


def tiny_game(**over) -> TrainConfig:
    cfg = compose_cfg(["env=tictactoe", "progress=false", "total_timesteps=4096",
                       "eval.every=0", "eval.final_episodes=10", *[
                           f"{k}={v}" for k, v in over.items()]])
    return cfg


@pytest.mark.slow
def test_selfplay_seats_a_snapshot_and_leaves_its_moves_out_of_training(
        tmp_path: Path) -> None:
    from ppo_cli.rollout import Rollout
    from ppo_cli.selfplay import NONE, RANDOM
    from ppo_cli.session import Run

    cfg = tiny_game(**{"selfplay.opponent_prob": 0.5, "selfplay.random_prob": 0.5,
                       "selfplay.snapshot_every": 1, "selfplay.random_opening": 0,
                       "env.num_envs": 8, "algo.num_steps": 16})
    with Run(cfg, tmp_path / "run") as run:
        sp = run.selfplay
        sp.iteration_end(1)  # one snapshot in the pool
        assert sp.pool == [0] and 1 in [it for it, _ in sp.snapshots.values()]
        rollout = Rollout(run)
        rollout.reset()
        assert set(sp.opponent.tolist()) <= {NONE, RANDOM, 0}
        sp.opponent[:] = [0, 0, RANDOM, RANDOM, NONE, NONE, 0, RANDOM]
        sp.seat[:] = [0, 1, 0, 1, 0, 1, 1, 0]
        before = rollout.alive.copy()
        learner = run.learners[0]
        learner.act(0)
        actions = [torch.zeros(8, dtype=torch.long), torch.zeros(8, dtype=torch.long)]
        sp.play(0, actions, rollout.obs, run.envs.action_mask)
        alive = learner.alive[0].numpy()
        for e in range(8):
            mover = int(before[e].argmax())
            if sp.opponent[e] == NONE:
                assert alive[e].tolist() == before[e].tolist()
            else:  # the opponent's seat is not trained on, whoever moves there
                assert alive[e, sp.seat[e]] == 0
                assert alive[e, 1 - sp.seat[e]] == before[e, 1 - sp.seat[e]]
            if sp.opponent[e] != NONE and mover == sp.seat[e]:
                legal = run.envs.action_mask[e, mover]
                assert legal[int(actions[mover][e])]  # the opponent's move, a legal one
        # the pool and the draws go into checkpoints and come back
        state = copy.deepcopy(sp.state_dict())
        sp.draw(range(8))
        sp.load_state_dict(state)
        assert sp.opponent.tolist() == [0, 0, RANDOM, RANDOM, NONE, NONE, 0, RANDOM]
        a = run.learners[0].policy.agent.state_dict()
        b = sp.snapshots[0][1][0].agent.state_dict()
        assert all(torch.equal(a[k], b[k]) for k in a)


def test_before_the_first_snapshot_the_snapshots_share_is_self_play_not_random(
        tmp_path: Path) -> None:
    """selfplay.random_prob is the share of episodes against the random policy from the
    first iteration on: while the pool is empty, the episodes a snapshot would play are the
    learner's against itself."""
    import numpy as np

    from ppo_cli.selfplay import NONE, RANDOM
    from ppo_cli.session import Run

    cfg = tiny_game(**{"selfplay.opponent_prob": 0.5, "selfplay.random_prob": 0.2,
                       "env.num_envs": 8})
    with Run(cfg, tmp_path / "run") as run:
        sp = run.selfplay
        assert sp.pool == []
        drawn = []
        for _ in range(250):
            sp.draw(range(8))
            drawn += sp.opponent.tolist()
    share = np.mean(np.array(drawn) == RANDOM)
    assert set(drawn) <= {NONE, RANDOM}
    assert abs(share - 0.2) < 0.04, share  # 2,000 draws: std about 0.009


@pytest.mark.slow
def test_random_openings_are_random_moves_at_every_seat_left_out_of_training(
        tmp_path: Path) -> None:
    from ppo_cli.rollout import Rollout
    from ppo_cli.session import Run

    cfg = tiny_game(**{"selfplay.opponent_prob": 0.0, "selfplay.random_prob": 0.0,
                       "selfplay.random_opening": 3, "env.num_envs": 8})
    with Run(cfg, tmp_path / "run") as run:
        sp, learner = run.selfplay, run.learners[0]
        rollout = Rollout(run)
        rollout.reset()  # each copy's opening drawn from 0..3
        assert set(sp.opening.tolist()) <= {0, 1, 2, 3} and not sp.moves.any()
        sp.opening[:] = [0, 1, 2, 3, 0, 1, 2, 3]
        for t in range(4):
            before = rollout.alive.copy()
            learner.act(t)
            actions = [torch.full((8,), -1, dtype=torch.long) for _ in range(2)]
            sp.play(t, actions, rollout.obs, run.envs.action_mask)
            alive = learner.alive[t].numpy()
            for e in range(8):
                mover = int(before[e].argmax())
                if t < sp.opening[e]:  # a random legal move, neither seat trained on
                    move = int(actions[mover][e])
                    assert move >= 0 and run.envs.action_mask[e, mover, move]
                    assert not alive[e].any()
                else:  # the learner's own move, trained on as before
                    assert int(actions[mover][e]) == -1
                    assert alive[e].tolist() == before[e].tolist()
            for e in range(8):  # the learner's moves: the lowest legal square
                mover = int(before[e].argmax())
                if int(actions[mover][e]) == -1:
                    actions[mover][e] = int(run.envs.action_mask[e, mover].argmax())
            rollout._store(t, run.envs.step(actions))
        assert sp.moves.tolist() == [4] * 8  # no game of tictactoe ends within 4 moves
        state = copy.deepcopy(sp.state_dict())
        sp.draw(range(8))  # new episodes: the move count starts again
        assert not sp.moves.any()
        sp.load_state_dict(state)
        assert sp.opening.tolist() == [0, 1, 2, 3, 0, 1, 2, 3]
        assert sp.moves.tolist() == [4] * 8


@pytest.mark.slow
def test_a_short_tictactoe_run_reports_games_and_keeps_a_reference(tmp_path: Path) -> None:
    out = run_cli(["env=tictactoe", "total_timesteps=4096", "progress=false",
                   "eval.final_episodes=20", "eval.every=0", "selfplay.snapshot_every=1",
                   f"hydra.run.dir={tmp_path / 'run'}"], tmp_path)
    assert out.returncode == 0, out.stderr
    last = out.stdout.strip().splitlines()[-1]
    assert "against random: as first won" in last and "; as second won" in last
    assert "against the snapshot" in last
    import json

    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    games = summary["games"]
    assert set(games["vs_random"]) == {"player_1", "player_2"}
    for seat in games["vs_random"].values():
        assert seat["games"] == 20
        assert seat["won"] + seat["drawn"] + seat["lost"] == pytest.approx(1.0)
    assert games["vs_snapshot"]["step"] == 2048  # half of the 2 iterations
    assert (tmp_path / "run" / "checkpoints" / "reference.pt").is_file()
    # ppo-eval plays the same games, and against the reference snapshot
    ev = run_tool("ppo-eval", [str(tmp_path / "run"), "episodes=6", "opponent=reference"],
                  tmp_path)
    assert ev.returncode == 0, ev.stderr
    assert "6 games at each seat against the random legal policy: as first won" in ev.stdout
    assert "6 games at each seat against the snapshot: as first won" in ev.stdout
    report = json.loads(Path(ev.stdout.strip().splitlines()[-1].split(": ", 1)[1]).read_text())
    assert report["games"]["vs_snapshot"]["step"] == 2048
    assert report["games"]["vs_random"]["player_2"]["games"] == 6


def test_ppo_eval_refuses_an_opponent_outside_games(tmp_path: Path) -> None:
    out = run_tool("ppo-eval", ["policy=random", "env=cartpole", "episodes=2",
                                "opponent=reference", f"out={tmp_path / 'o'}"], tmp_path)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "ppo-eval: error: opponent=reference: for turn-based games (env.family=aec) only, "
        "not env.family=gymnasium"]


@pytest.mark.parametrize(("overrides", "message"), [
    pytest.param(["env=aec", "env.id=mpe2.simple_v3"],
                 "its agents move simultaneously (metadata is_parallelizable); env.family=aec "
                 "is for turn-based games: use env=pettingzoo", marks=pytest.mark.slow),
    pytest.param(["env=pettingzoo", f"env.id={TICTACTOE}"],
                 "a turn-based AEC env (agents move one at a time; metadata is_parallelizable "
                 "is not set): use env=aec (env.family=aec)", marks=pytest.mark.slow),
    (["env=tictactoe", "model=gru"], "model.recurrent=gru: not with env.family=aec"),
    (["env=tictactoe", "env.state=env"], "env.state='env': a turn-based PettingZoo env has no "
     "state() here"),
    (["env=tictactoe", "selfplay.opponent_prob=0.7", "selfplay.random_prob=0.5"],
     "selfplay.opponent_prob=0.7 + selfplay.random_prob=0.5: the chances of an opponent add "
     "up to more than 1"),
    (["env=tictactoe", "selfplay.random_opening=-1"],
     "selfplay.random_opening=-1: must be non-negative"),
    (["env=tictactoe", "selfplay.reference_at=2"], "selfplay.reference_at=2.0: must be in "
     "[0, 1]"),
    (["env=aec"], "env.id: required with env=aec; give a PettingZoo turn-based env module"),
    (["env=simple_spread", "selfplay.opponent_prob=0.3"], "selfplay.opponent_prob=0.3: "
     "self-play is for turn-based games (env.family=aec), not env.family=pettingzoo"),
])
def test_bad_game_input_is_one_line_before_training(tmp_path: Path, overrides: list[str],
                                                    message: str) -> None:
    out = run_cli([*overrides, "total_timesteps=4096", "progress=false",
                   f"hydra.run.dir={tmp_path / 'run'}"], tmp_path)
    assert out.returncode == 2, out.stdout + out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], out.stderr
    assert not (tmp_path / "run").exists()


def test_make_env_builds_the_turn_based_family() -> None:
    env = make_env(compose_cfg(["env=connect_four"]).env)
    try:
        obs, _, alive = env.reset(seed=0)
        assert isinstance(env, TurnBasedEnv) and obs.shape == (2, 84)
        assert alive.tolist() == [True, False]
    finally:
        env.close()


def test_a_game_env_id_that_is_not_a_module_is_one_line() -> None:
    cfg = compose_cfg(["env=aec", "env.id=pettingzoo.classic.no_such_game_v1"]).env
    with pytest.raises(ConfigError, match="env.id='pettingzoo.classic.no_such_game_v1'"):
        make_env(cfg)


def test_a_games_figures_are_the_seat_the_policy_played() -> None:
    """In a game's evaluation the policy plays one seat per episode; the other seat's return
    there is not its own. The mean per agent and a seat's group figures (a network per seat)
    count the policy's seat alone, not zeros from the episodes it played elsewhere."""
    import numpy as np

    from ppo_cli.evaluate import EvalResult
    from ppo_cli.groups import Group

    returns = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])
    result = EvalResult.of(returns, np.full(4, 9), np.ones(4, dtype=bool),
                           seats=np.array([0, 0, 1, 1]))
    first, second = Group("player_1", ("player_1",), (0,)), Group("player_2", ("player_2",), (1,))
    both = Group("all", ("player_1", "player_2"), (0, 1))
    summary = result.summary([first, second, both])
    assert result.return_mean == result.return_sum == [1.0, 1.0, -1.0, 1.0]
    assert summary["episode_return_mean"]["mean"] == summary["return_mean"] == 0.5
    assert summary["groups"]["player_1"]["return_sum"] == 1.0  # not 0.5
    assert summary["groups"]["player_2"]["return_mean"] == 0.0
    assert summary["groups"]["all"]["return_sum"] == 0.5
    assert summary["groups"]["player_1"]["episode_return_sum"]["min"] == 1.0
    # episodes of one seat alone: the other's figures are not numbers, not zeros
    alone = EvalResult.of(returns[:2], np.full(2, 9), np.ones(2, dtype=bool),
                          seats=np.array([0, 0]))
    assert np.isnan(alone.summary([second])["groups"]["player_2"]["return_sum"])
    assert (result + alone).seats == [0, 0, 1, 1, 0, 0]


def test_a_move_is_checked_against_the_mask_before_the_spaces_start_is_added() -> None:
    """``Discrete(3, start=1)`` with moves 1 and 2 legal (mask ``[1, 1, 0]``): the trainer's
    actions 0 and 1 are those moves and reach the env; its action 2 (move 3) is refused."""
    import gymnasium as gym

    sent = []

    class Raw:
        agents, agent_selection = ["p_0"], "p_0"
        rewards, terminations, truncations, infos = ({"p_0": 0.0}, {"p_0": False},
                                                     {"p_0": False}, {"p_0": {}})

        def step(self, move: int) -> None:
            sent.append(int(move))

        def observe(self, agent: str) -> dict:
            return {"observation": np.zeros(1, np.float32),
                    "action_mask": np.array([1, 1, 0], np.int8)}

    env = TurnBasedEnv.__new__(TurnBasedEnv)  # the adapter around a stub game
    env.env = env._raw = Raw()
    env.agents, env._index, env.num_agents = ["p_0"], {"p_0": 0}, 1
    env.action_spaces = {"p_0": gym.spaces.Discrete(3, start=1)}
    env._inner = {"p_0": gym.spaces.Box(-1, 1, (1,))}
    env._mask_in_obs = {"p_0": True}
    env.obs_dims, env.obs_dim, env.has_action_mask, env._n_actions = [1], 1, True, 3
    for action in (0, 1):
        env._arrays()
        env.step([np.array(action)])
    assert sent == [1, 2]
    env._arrays()
    with pytest.raises(IllegalAction, match=r"move 3, not a legal move here \(legal: \[1, 2\]"):
        env.step([np.array(2)])
