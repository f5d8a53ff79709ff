"""Short learning tests: the default presets learn within CI-sized budgets."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ppo_cli.config import TrainConfig
from ppo_cli.envs import make_env
from ppo_cli.evaluate import EvalResult, evaluate
from ppo_cli.train import train
from tests.conftest import compose_cfg

pytestmark = pytest.mark.slow  # learning tests: the dev loop (pytest -m "not slow") skips them


def test_default_cartpole_v1_reaches_475(tmp_path: Path) -> None:
    cfg = compose_cfg(["env=cartpole", "algo=ppo", "progress=false"])
    cfg.eval.final_episodes = 20
    summary = train(cfg, tmp_path / "run")
    assert summary["final_eval"]["episodes"] == 20
    assert summary["final_eval"]["return_mean"] >= 475, summary["final_eval"]
    assert summary["random_policy"]["return_mean"] < 50


def do_nothing_return(cfg: TrainConfig, action: object = 0) -> EvalResult:
    """Every agent takes ``action`` at every step (0: MPE's no-op, no move and the first
    message) on the final evaluation's seeded episodes."""
    envs = [make_env(cfg.env) for _ in range(cfg.eval.num_envs)]
    n = len(envs[0].agents)
    one = np.asarray(action)

    def act(obs: np.ndarray, masks: np.ndarray | None) -> list[np.ndarray]:
        return [np.broadcast_to(one, (len(obs), *one.shape)).copy() for _ in range(n)]

    return evaluate(act, envs, cfg.eval.final_episodes, cfg.eval.seed)


def test_mappo_simple_spread_improves_over_random(tmp_path: Path) -> None:
    # the truncation bootstrapped, lambda 0.95, no time column, minibatches of rows and each
    # agent's own reward: the values these bars were measured with (the tuned file's values
    # learn more slowly at first, too close to doing nothing at this budget; below)
    cfg = compose_cfg(["env=simple_spread", "algo=mappo", "total_timesteps=30000",
                       "progress=false", "eval.every=0", "algo.bootstrap_truncated=true",
                       "algo.gae_lambda=0.95", "env.time_feature=false",
                       "algo.minibatch_by_step=false", "algo.reward=individual"])
    summary = train(cfg, tmp_path / "run")
    final, rand = summary["final_eval"], summary["random_policy"]
    idle = do_nothing_return(cfg).mean
    assert final["episodes"] == rand["episodes"] == 100
    assert final["episode_length_mean"] == 25
    # measured on these 100 episodes: random -83.6 / -82.3 / -82.0 (seeds 1 / 2 / 3), agents
    # that never move (action 0) -74.7, the untrained greedy policy -123.5 (seed 1), trained
    # at this budget with the preset's nearest-first observations -64.0 / -56.2 / -61.9
    # (greedy; sampled -63.4 / -59.0 / -60.2; in world order -65.9 / -63.9 / -65.2); the bar
    # -70 is 4.7 above doing nothing and 6.0 below the worst trained run. The tuned file's
    # values as they are learn more slowly at first: -71.8 / -68.7 / -60.6 here
    assert idle == pytest.approx(-74.7, abs=0.1) and rand["return_mean"] < idle
    assert final["return_mean"] > -70.0, (final, rand, idle)
    assert final["return_mean"] > max(rand["return_mean"], idle) + 4.5, (final, rand, idle)


def test_acrobot_preset_swings_up(tmp_path: Path) -> None:
    """The discrete classic-control family: env=acrobot's tuned PPO, a short budget."""
    cfg = compose_cfg(["env=acrobot", "algo=ppo", "total_timesteps=49152", "progress=false",
                       "eval.every=0", "eval.final_episodes=20"])
    summary = train(cfg, tmp_path / "run")
    final, rand = summary["final_eval"], summary["random_policy"]
    idle = do_nothing_return(cfg, 1).mean  # action 1: no torque
    # measured on these 20 episodes: random -500.0, no torque -500.0 (the tip never reaches
    # the bar in 500 steps); trained at this budget -92.3 / -170.4 / -96.8 greedy (seeds
    # 1 / 2 / 3; sampled -112.8 / -133.6 / -122.4). Bar -250: 250 above both baselines,
    # 80 below the worst trained run
    assert idle == -500.0 and rand["return_mean"] < -490
    assert final["return_mean"] > -250, (final, rand)


def test_pendulum_improves_over_random(tmp_path: Path) -> None:
    """The continuous classic-control family: env=pendulum's tuned PPO with gSDE."""
    cfg = compose_cfg(["env=pendulum", "algo=ppo", "total_timesteps=20480", "progress=false",
                       "eval.every=0", "eval.final_episodes=20"])
    assert cfg.model.sde
    summary = train(cfg, tmp_path / "run")
    final, rand = summary["final_eval"], summary["random_policy"]
    idle = do_nothing_return(cfg, np.zeros(1, np.float32)).mean  # no torque
    # measured on these 20 episodes: no torque -1196.9, random -1203.4 / -1172.4 / -1236.5
    # (seeds 1 / 2 / 3); trained at this budget -210.2 / -183.6 / -320.8 greedy. Bar -600:
    # about 600 above both baselines, 280 below the worst trained run
    assert idle == pytest.approx(-1196.9, abs=0.1)
    assert final["return_mean"] > -600, (final, rand)
    assert final["return_mean"] > max(rand["return_mean"], idle) + 500


def test_lunarlander_preset_lands_better_than_random_and_falling(tmp_path: Path) -> None:
    """The Box2D family: env=lunarlander's tuned PPO, six of its 16 x 1024-step rollouts.
    At this budget the greedy policy is not yet a lander (on some seeds it hovers with the
    main engine on until the episode's end, near -900), so the sampled policy is checked."""
    cfg = compose_cfg(["env=lunarlander", "algo=ppo", "total_timesteps=98304",
                       "progress=false", "eval.every=0", "eval.final_episodes=20"])
    summary = train(cfg, tmp_path / "run")
    sampled, rand = summary["final_eval_sampled"], summary["random_policy"]
    idle = do_nothing_return(cfg, 0).mean  # no engine: a free fall
    # measured on these 20 episodes: no engine -137.4, random -197.6 / -205.2 / -192.0
    # (seeds 1 / 2 / 3); trained at this budget -61.5 / -72.5 / -41.5 sampled (greedy
    # -77.4 / -70.3 / -422.9; at 4 rollouts -97.4 / -119.4 / -90.7 sampled, too close to
    # falling). Bar -100: 37 above falling, 27 below the worst trained run
    assert idle == pytest.approx(-137.4, abs=0.1) and rand["return_mean"] < idle
    assert sampled["return_mean"] > -100, (sampled, rand)


def test_mappo_speaker_listener_groups_improve_over_random(tmp_path: Path) -> None:
    """Two agents with different spaces, one network each, a shared reward: the pair beats
    random and do-nothing, and each group's figure against random others tells them apart."""
    cfg = compose_cfg(["env=simple_speaker_listener", "algo=mappo", "total_timesteps=12000",
                       "progress=false", "eval.every=0", "eval.final_episodes=50"])
    summary = train(cfg, tmp_path / "run")
    groups, final, rand = summary["groups"], summary["final_eval"], summary["random_policy"]
    assert list(groups) == ["speaker", "listener"]
    idle = do_nothing_return(cfg)
    # measured on these 50 episodes, summed over both agents (each agent gets the same
    # shared reward, half of it): random -96.7 / -100.5 / -85.8 (seeds 1 / 2 / 3), do-nothing
    # -83.1, the untrained greedy policy -204.3 (seed 1), trained -37.7 / -36.0 / -40.4 at
    # this budget (-38.4 / -37.1 / -40.5 at 20k). Bar -60: 23 above do-nothing, 19 below the
    # worst trained run
    assert idle.mean == pytest.approx(-83.1, abs=0.1)
    assert final["return_mean"] > -60.0, (final, rand, idle.mean)
    assert final["return_mean"] > max(rand["return_mean"], idle.mean) + 15.0
    speaker, listener = groups["speaker"], groups["listener"]
    assert speaker["return_sum"] == pytest.approx(listener["return_sum"])  # shared reward
    # each group beside agents acting at random: the listener alone still goes near the
    # goal (measured -19.1 / -18.3 / -20.4 against random -48.3 / -50.2 / -42.9 and
    # do-nothing -41.5); the speaker's messages are lost on a random listener, so its figure
    # is exactly that of the all-random policy (the same random listener stream)
    assert listener["vs_random_return_sum"] > -30.0, groups
    assert listener["vs_random_return_sum"] > max(listener["random_return_sum"],
                                                  idle.mean / 2) + 10.0, groups
    assert speaker["vs_random_return_sum"] == pytest.approx(speaker["random_return_sum"])


def test_mappo_without_a_tuned_preset_beats_random_greedy_and_sampled(tmp_path: Path) -> None:
    """algo=mappo's own values (env=pettingzoo: no configs/tuned/ file applies) learn a small
    PettingZoo env in 12k env steps, by greedy and by sampled evaluation; the run reports both,
    and best.pt evaluated again over the final episodes."""
    cfg = compose_cfg(["algo=mappo", "env=pettingzoo", "env.id=mpe2.simple_speaker_listener_v4",
                       "env.kwargs.max_cycles=25", "total_timesteps=12000", "progress=false"])
    assert cfg.algo.lr == 7e-4 and cfg.algo.num_minibatches == 1  # configs/algo/mappo.yaml
    summary = train(cfg, tmp_path / "run")
    greedy, sampled = summary["final_eval_greedy"], summary["final_eval_sampled"]
    rand, best = summary["random_policy"], summary["best_final_eval"]
    assert summary["final_eval"] == greedy and greedy["mode"] == "greedy"
    assert sampled["mode"] == "sampled" and greedy["episodes"] == sampled["episodes"] == 100
    idle = do_nothing_return(cfg).mean
    # measured on these 100 episodes, summed over both agents: random -85.8 / -84.5 / -84.0
    # (seeds 1 / 2 / 3), do-nothing -71.5; trained greedy -35.9 / -37.0 / -37.8, sampled
    # -47.8 / -50.4 / -46.7 (at 20k env steps: greedy -35.6 / -35.3 / -38.1, sampled -45.6 /
    # -44.3 / -43.0; with the PPO preset's values in place of mappo.yaml's, seed 1: greedy
    # -41.2, sampled -60.1). Bar -60 for both: 11.5 above do-nothing, 9.6 below the worst
    # trained sampled figure
    assert idle == pytest.approx(-71.5, abs=0.1) and rand["return_mean"] < idle
    for part in (greedy, sampled):
        assert part["return_mean"] > -60.0, (greedy, sampled, rand, idle)
    # best.pt, scored on eval.best_episodes and evaluated again over the same 100 episodes
    assert summary["best_eval"]["episodes"] == cfg.eval.best_episodes == 50
    assert best["episodes"] == 100 and best["mode"] == "greedy"
    assert best["step"] == summary["best_eval"]["step"]
    assert best["return_mean"] > -60.0, best


def test_tictactoe_self_play_beats_the_random_policy(tmp_path: Path) -> None:
    """env=tictactoe's preset at 12k moves: the greedy policy against the random legal policy
    at each seat, above random play's own figures."""
    cfg = compose_cfg(["env=tictactoe", "total_timesteps=12288", "progress=false",
                       "eval.every=0", "eval.final_episodes=200"])
    summary = train(cfg, tmp_path / "run")
    final, rand = summary["final_eval"], summary["random_policy"]
    first = summary["games"]["vs_random"]["player_1"]
    # measured on these 200 games per seat (seeds 1 / 2 / 3): random against random -0.05 /
    # 0.10 / 0.025 (its mean return over the seats; as first it wins about 58%); trained
    # 0.625 / 0.635 / 0.575, as first won 94% / 84.5% / 88.5% (when the episodes meant for
    # a snapshot went to the random policy until the first snapshot: 0.51 / 0.47 / 0.585 and
    # 85% / 87% / 86%). Bars: 0.3 (0.2 above random's best, 0.275 below the worst trained)
    # and 70% as first (14.5 below the worst trained)
    assert rand["return_mean"] < 0.2
    assert final["return_mean"] > 0.3, (final, rand)
    assert first["won"] > 0.7, first


def test_mappo_on_lbf_collects_more_food_than_random(tmp_path: Path) -> None:
    """Level-Based Foraging through the Tuple-space adapter (lbforaging's 8x8, two agents,
    one food), MAPPO with the LBF preset's values for 40k env steps, sampled evaluation."""
    cfg = compose_cfg(["env=lbf", "env.id=lbforaging:Foraging-8x8-2p-1f-v3", "algo=mappo",
                       "total_timesteps=40000", "progress=false", "eval.every=0"])
    summary = train(cfg, tmp_path / "run")
    sampled, rand = summary["final_eval_sampled"], summary["random_policy"]
    # measured on these 100 episodes (seeds 1 / 2 / 3): random 0.14 / 0.18 / 0.24, agents that
    # never move 0; trained, sampled 0.40 / 0.57 / 0.44 (greedy 0.05 / 0.09 / 0.05: two
    # argmax agents wait beside the food). Bars: 0.32 and random + 0.15
    assert rand["return_mean"] < 0.3
    assert sampled["return_mean"] > 0.32, (sampled, rand)
    assert sampled["return_mean"] > rand["return_mean"] + 0.15, (sampled, rand)
