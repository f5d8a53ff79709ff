"""Turn-based GAE (:func:`ppo_cli.advantages.compute_gae_turns`): each agent's own turns,
compared with plain GAE on the transitions a game's player sees."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from ppo_cli.advantages import compute_gae, compute_gae_turns
from tests.conftest import examples
from tests.test_properties import gae_reference, rollouts


def turns_reference(rewards, values, next_values, acting, terminated, episode_end, gamma, lam):
    """Each agent's turns written out as its own trajectory (one transition from each move
    to its next, the rewards in between summed into it, ending where the agent's episode
    ends), then the plain GAE reference loop over that trajectory."""
    T = rewards.shape[0]
    adv = np.zeros_like(values, dtype=np.float64)
    for idx in np.ndindex(*rewards.shape[1:]):
        at = lambda x, t, idx=idx: x[(t, *idx)]  # noqa: E731
        moves, r, v, nv, term, end = [], [], [], [], [], []
        for t in range(T):
            if at(acting, t):
                moves.append(t)
                r.append(0.0)
                v.append(float(at(values, t)))
                nv.append(0.0)
                term.append(False)
                end.append(False)
            if moves and not end[-1]:  # the open turn collects this step's reward
                r[-1] += float(at(rewards, t))
                if at(episode_end, t):
                    end[-1], term[-1] = True, bool(at(terminated, t))
                    nv[-1] = float(at(next_values, t))
                elif t + 1 < T and at(acting, t + 1):
                    nv[-1] = float(at(values, t + 1))
                elif t == T - 1:  # the rollout ends inside the turn: bootstrap from after it
                    nv[-1] = float(at(next_values, t))
        if not moves:
            continue
        # the steps between a move and the next, with no end between, bootstrap from the
        # value at the next move (set where the next move is found)
        for k in range(len(moves) - 1):
            if not end[k]:
                nv[k] = v[k + 1]
        a, _ = gae_reference(np.array(r), np.array(v), np.array(nv), np.array(term),
                             np.array(end), gamma, lam)
        for k, t in enumerate(moves):
            adv[(t, *idx)] = a[k]
    return adv, adv + values


@st.composite
def games(draw: st.DrawFn):
    """A rollout of plain GAE's reference test, and which agents act at each step."""
    rewards, values, next_values, terminated, episode_end, gamma, lam = draw(rollouts())
    acting = draw(arrays(np.bool_, rewards.shape))
    return rewards, values, next_values, acting, terminated, episode_end, gamma, lam


@pytest.mark.slow
@settings(max_examples=examples(300), deadline=None)
@given(games())
def test_turn_gae_equals_gae_over_each_players_own_turns(game) -> None:
    adv, ret = compute_gae_turns(*(torch.as_tensor(x) for x in game[:6]), *game[6:])
    ref_adv, ref_ret = turns_reference(*game)
    acting = game[3]
    np.testing.assert_allclose(adv.numpy(), ref_adv, rtol=1e-4, atol=1e-3)
    np.testing.assert_allclose(ret.numpy()[acting], ref_ret[acting], rtol=1e-4, atol=1e-3)
    assert not adv.numpy()[~acting].any()


@settings(max_examples=examples(100), deadline=None)
@given(games())
def test_turn_gae_with_every_agent_acting_is_plain_gae(game) -> None:
    rewards, values, next_values, acting, terminated, episode_end, gamma, lam = game
    everyone = np.ones_like(acting)
    # as the learner builds them: the next row's value wherever the trajectory goes on
    next_values = np.where(episode_end, next_values,
                           np.concatenate([values[1:], next_values[-1:]]))
    tensors = [torch.as_tensor(x) for x in (rewards, values, next_values)]
    turns = compute_gae_turns(*tensors, torch.as_tensor(everyone), torch.as_tensor(terminated),
                              torch.as_tensor(episode_end), gamma, lam)
    plain = compute_gae(*tensors, torch.as_tensor(terminated), torch.as_tensor(episode_end),
                        gamma, lam)
    for a, b in zip(turns, plain, strict=True):
        np.testing.assert_allclose(a.numpy(), b.numpy(), rtol=1e-5, atol=1e-4)


def test_the_losers_reward_arrives_on_its_last_move() -> None:
    """Two players alternate; player 0 moves at steps 0, 2; player 1 at 1, 3, and wins at 3:
    player 0's -1 arrives at step 3 (an opponent's move) and is its move 2's reward."""
    T = 4
    acting = torch.tensor([[1, 0], [0, 1], [1, 0], [0, 1]], dtype=torch.bool)
    rewards = torch.zeros(T, 2)
    rewards[3] = torch.tensor([-1.0, 1.0])
    terminated = torch.zeros(T, 2, dtype=torch.bool)
    terminated[3] = True
    values = torch.zeros(T, 2)
    adv, _ = compute_gae_turns(rewards, values, torch.zeros(T, 2), acting, terminated,
                               terminated, 1.0, 1.0)
    assert adv[:, 0].tolist() == [-1.0, 0.0, -1.0, 0.0]
    assert adv[:, 1].tolist() == [0.0, 1.0, 0.0, 1.0]
