"""What a recurrent policy costs: the update's and the rollout's time per env step, recurrent
against the MLP, on one thread, with the same preset values.

    python benchmarks/recurrent_cost.py                         # env=cartpole_novel
    python benchmarks/recurrent_cost.py --preset algo=rmappo env=simple_spread

For each model (``model.recurrent`` = the preset's, and null), builds the trainer's learner
for the composed config, collects ``--rollouts`` rollouts on the preset's envs as the
trainer does (actions, env steps, bootstrap, episode ends), runs ``update()`` after each, and
prints milliseconds per env step of the rollout's acting and of the update, and the ratio of
the recurrent update's time to the MLP's.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import torch

from ppo_cli.api import compose
from ppo_cli.config import TrainConfig
from ppo_cli.envs import make_vector_env
from ppo_cli.groups import make_groups
from ppo_cli.learner import make_learners


def measure(cfg: TrainConfig, rollouts: int) -> tuple[float, float]:
    """(acting, update) seconds per env step, over ``rollouts`` rollouts after one warm-up."""
    torch.manual_seed(cfg.seed)
    envs = make_vector_env(cfg.env)
    groups = make_groups(envs.agents, envs.observation_spaces, envs.action_spaces,
                         cfg.algo.parameter_sharing, cfg.algo.groups)
    learners = make_learners(envs, groups, cfg, torch.device("cpu"))
    T, E, A = cfg.algo.num_steps, cfg.env.num_envs, envs.num_agents
    obs, state, alive = envs.reset([cfg.seed + i for i in range(E)])
    for g in learners:
        g.receive(obs, state, alive, envs.action_mask)
    generator = torch.Generator().manual_seed(cfg.seed)
    acting = updating = 0.0
    for it in range(rollouts + 1):
        rew = torch.zeros(T, E, A)
        term, trunc = torch.zeros(T, E, A, dtype=torch.bool), torch.zeros(T, E, A, dtype=torch.bool)
        done = torch.zeros(T, E, dtype=torch.bool)
        act_s = 0.0
        for t in range(T):
            start = time.perf_counter()
            actions: list = [None] * A
            for g in learners:
                a = g.act(t).numpy()
                for j, i in enumerate(g.group.indices):
                    actions[i] = a[:, j]
            act_s += time.perf_counter() - start
            step = envs.step(actions)
            rew[t], term[t] = torch.as_tensor(step.reward), torch.as_tensor(step.terminated)
            trunc[t], done[t] = torch.as_tensor(step.truncated), torch.as_tensor(step.done)
            ended = term[t] | trunc[t] | done[t][:, None]
            for g in learners:
                if trunc[t][:, g.sel].any():
                    g.bootstrap(t, step.final_obs, step.final_state)
                g.receive(step.obs, step.state, step.alive, envs.action_mask, ended)
        start = time.perf_counter()
        for g in learners:
            g.update(rew, term, trunc, done, cfg.algo.lr, cfg.algo.clip_coef, generator)
        if it:  # the first is a warm-up
            updating += time.perf_counter() - start
            acting += act_s
    envs.close()
    steps = rollouts * T * E
    return acting / steps, updating / steps


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--preset", nargs="*", default=["env=cartpole_novel"],
                   help="ppo-train overrides (default: env=cartpole_novel)")
    p.add_argument("--rollouts", type=int, default=40)
    args = p.parse_args()
    torch.set_num_threads(1)
    cfg = compose(args.preset)
    if cfg.model.recurrent is None:
        raise SystemExit(f"{' '.join(args.preset)}: not a recurrent preset")
    rows = {}
    for name, model in ((cfg.model.recurrent, cfg.model),
                        ("mlp", dataclasses.replace(cfg.model, recurrent=None))):
        rows[name] = measure(dataclasses.replace(cfg, model=model), args.rollouts)
    print(f"{' '.join(args.preset)}: {args.rollouts} rollouts of {cfg.algo.num_steps} x "
          f"{cfg.env.num_envs} env steps, {cfg.algo.update_epochs} epochs x "
          f"{cfg.algo.num_minibatches} minibatches, chunk_length={cfg.algo.chunk_length}")
    print("| model | acting (us / env step) | update (us / env step) |")
    print("|---|---|---|")
    for name, (act, upd) in rows.items():
        print(f"| {name} | {act * 1e6:.1f} | {upd * 1e6:.1f} |")
    rec, mlp = rows[cfg.model.recurrent], rows["mlp"]
    print(f"recurrent / MLP: update {rec[1] / mlp[1]:.2f}x, acting {rec[0] / mlp[0]:.2f}x")


if __name__ == "__main__":
    main()
