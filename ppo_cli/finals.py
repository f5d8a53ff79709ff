"""The end of a run: the final evaluations and the summary (``summary.json``).

The last policy is evaluated greedy and sampled over ``eval.final_episodes`` (the headline is
the mode ``eval.deterministic`` names, run first); with several groups, each group's policy
with the other agents acting at random; then best.pt's policy over the same episodes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ppo_cli import checkpoint
from ppo_cli.config import is_turn_based
from ppo_cli.evaluate import random_policy
from ppo_cli.games import GameEvaluator, matches
from ppo_cli.policy import joint_policy
from ppo_cli.session import Run


@dataclass
class Finals:
    modes: dict[str, dict[str, Any]]  # greedy / sampled: the last policy's evaluation
    headline: str  # the mode eval.deterministic names
    vs_random: dict[str, dict[str, float]]  # per group, the others acting at random
    best: dict[str, Any] | None  # best.pt's policy; None without periodic evaluations
    # a turn-based game's win / draw / loss rates per seat, greedy: {"vs_random": {agent:
    # {...}}, "vs_snapshot": ...} (ppo_cli.games.matches); None for other envs
    games: dict[str, Any] | None = None


def final_evaluations(run: Run) -> Finals:
    """Evaluate the last policy (both modes), each group against random others, and best.pt's
    policy; their ``eval/final_*`` scalars go to the run's loggers."""
    ev, step = run.cfg.eval, run.global_step
    mode = "greedy" if ev.deterministic else "sampled"
    modes: dict[str, dict[str, Any]] = {}
    for m in sorted(("greedy", "sampled"), key=lambda m: m != mode):
        result = run.evaluate(ev.final_episodes, deterministic=m == "greedy")
        modes[m] = {**result.summary(run.groups), "mode": m}
        run.logger.log({f"eval/final_{m}_episode_return_sum": result.mean}, step)
    run.logger.log({"eval/final_episode_return_sum": modes[mode]["return_mean"]}, step)
    vs_random: dict[str, dict[str, float]] = {}
    if run.grouped:  # each group's own policy, the other agents acting at random
        for g, learner in zip(run.groups, run.learners, strict=True):
            others = random_policy(run.agent_spaces, run.cfg.seed)  # one stream per group
            mixed = joint_policy([learner.policy], run.envs.num_agents, ev.deterministic,
                                 others)
            vs_random[g.name] = run.evaluate(ev.final_episodes, mixed).group_returns(g)
    games = game_matches(run) if is_turn_based(run.cfg.env) else None
    return Finals(modes, mode, vs_random, best_policy_evaluation(run, mode), games)


def game_matches(run: Run) -> dict[str, Any]:
    """The last policy (greedy) at each seat of ``eval.final_episodes`` games against the
    random legal policy, and against the run's reference snapshot where it keeps one."""
    ev = run.cfg.eval
    assert isinstance(run.evaluator, GameEvaluator)
    for learner in run.learners:
        learner.train(False)
    policy = joint_policy([g.policy for g in run.learners], run.envs.num_agents, True)
    out = {"vs_random": matches(run.evaluator, policy, None, ev.final_episodes, ev.seed)}
    reference = run.selfplay.reference_policy() if run.selfplay is not None else None
    if reference is not None:
        out["vs_snapshot"] = {**matches(run.evaluator, policy, reference, ev.final_episodes,
                                        ev.seed), "step": run.selfplay.reference_step}
    for learner in run.learners:
        learner.train(True)
    return out


def best_policy_evaluation(run: Run, mode: str) -> dict[str, Any] | None:
    """best.pt's policy over the final evaluation's episodes (headline mode); it replaces the
    learners' weights, so it comes last."""
    path = run.ckpt_dir / "best.pt"
    if run.progress.best is None or not path.is_file():
        return None
    saved = checkpoint.load(path)["groups"]
    for learner in run.learners:
        learner.load_state_dict(saved[learner.group.name])
    best = run.evaluate(run.cfg.eval.final_episodes)
    run.logger.log({"eval/best_final_episode_return_sum": best.mean}, run.global_step)
    return {**best.summary(run.groups), "mode": mode, "step": run.progress.best["step"]}


def group_entries(run: Run, finals: Finals) -> dict[str, Any]:
    """Per group of agents sharing a network: its agents, final-evaluation returns
    (return_sum: summed over the group's agents; return_mean: averaged over them), the random
    policy's and, with several groups, its returns against random others."""
    headline, rand = finals.modes[finals.headline], run.progress.random_policy or {}
    out = {}
    for g in run.groups:
        mine = headline["groups"][g.name]
        out[g.name] = {"agents": list(g.agents), "return_sum": mine["return_sum"],
                       "return_mean": mine["return_mean"],
                       "random_return_sum": rand["groups"][g.name]["return_sum"],
                       "random_return_mean": rand["groups"][g.name]["return_mean"],
                       **{f"vs_random_{k}": v
                          for k, v in finals.vs_random.get(g.name, {}).items()}}
    return out


def what_ran(run: Run) -> dict[str, Any]:
    """The keys every summary.json starts with: env, presets, algo, seed and agents."""
    cfg = run.cfg
    return {"env": cfg.env.id, "env_preset": cfg.env.name, "algo": cfg.algo.name,
            "seed": cfg.seed, "agents": list(run.envs.agents)}


def interrupted_summary(run: Run, signal: str, last: Any) -> dict[str, Any]:
    """summary.json of a run stopped on a signal: what it has (env steps done as its last.pt
    holds them, the evaluations and the best so far), without final evaluations."""
    cfg = run.cfg
    iteration, data = run.boundary if run.boundary is not None else (run.start_iteration, None)
    progress = data["progress"] if data is not None else run.progress.__dict__
    return {
        "status": "interrupted", "signal": signal, **what_ran(run),
        # env steps and iterations in last.pt (the end of the last whole iteration)
        "total_timesteps": data["global_step"] if data is not None else run.global_step,
        "iteration": iteration,
        "num_iterations": cfg.num_iterations,
        "wall_time_s": run.clock.now(),
        "sps": run.sps(),
        "eval_time_s": progress["eval_time_s"],
        "random_policy": progress["random_policy"],
        "best_eval": progress["best"],
        "reached": progress["reached"],
        "evals": progress["evals"],
        "init_from": progress["init_from"],
        "checkpoints": {"last": "checkpoints/last.pt" if last is not None else None,
                        "best": "checkpoints/best.pt" if progress["best"] else None},
    }


def summary(run: Run, finals: Finals, status: str = "completed") -> dict[str, Any]:
    """summary.json: what ran, the final evaluations, the evaluation history and where the
    checkpoints are. ``status``: completed, or stopped (a callback asked)."""
    cfg, progress = run.cfg, run.progress
    return {
        "status": status, **what_ran(run),
        "parameter_sharing": cfg.algo.parameter_sharing,
        "groups": group_entries(run, finals),
        "total_timesteps": run.global_step,
        "num_iterations": cfg.num_iterations,
        "wall_time_s": run.clock.now(),
        # training throughput: env steps per second of the loop, periodic evaluations excluded
        "sps": run.sps(),
        "eval_time_s": progress.eval_time_s,
        # the last policy over eval.final_episodes: the headline (eval.deterministic's mode),
        # and greedy and sampled
        "final_eval": finals.modes[finals.headline],
        "final_eval_greedy": finals.modes["greedy"],
        "final_eval_sampled": finals.modes["sampled"],
        # best.pt's policy (the best periodic evaluation, scored on eval.best_episodes) over
        # the final evaluation's episodes, headline mode; null without periodic evaluations
        "best_final_eval": finals.best,
        # a turn-based game: the last policy's win / draw / loss rates at each seat (greedy)
        "games": finals.games,
        "random_policy": progress.random_policy,
        "best_eval": progress.best,
        "target_return": cfg.eval.target_return,
        "reached": progress.reached,
        "reached_time_s": progress.reached_time_s,
        "evals": progress.evals,
        "init_from": progress.init_from,
        "checkpoints": {"last": "checkpoints/last.pt",
                        "best": "checkpoints/best.pt" if progress.best else None},
    }

