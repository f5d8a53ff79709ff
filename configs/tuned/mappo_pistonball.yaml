# @package _global_
# MAPPO on pistonball: 4 env copies in 2 worker processes x one 125-step episode per iteration,
# 5 minibatches of whole steps (the critic's CNN runs once per step on the 20 views, not once
# per agent), 4 epochs, lr 1e-3, no entropy bonus, GAE lambda 0.8; evaluations short (an
# episode is 125 env steps of 20 rendered views each) and of the sampled policy.
# - lambda 0.8: every piston gets the team reward, so an advantage over a long horizon is
#   mostly the other 19 pistons' moves. With the default 0.95, seed 0 ended at 93.79 sampled
#   (random: -35.81) after 30,000 env steps; with 0.8, seeds 0-2 at 1,217.55 / 1,417.79 /
#   1,222.69 (random: -35.81 / 57.30 / 2.87).
# - eval.deterministic false: the policy PPO trains here is the stochastic one (pistons down,
#   the ball pushed by occasional moves up); its argmax lowers the pistons in 94-100% of
#   its moves (benchmarks/action_counts.py) and beats random on 1 of the 3 seeds
#   (95.78 / 47.28 / -30.02). Both are in summary.json; docs/benchmarks.md has the seed
#   table.
env:
  num_envs: 4
  vectorization: subprocess
  num_workers: 2
algo:
  lr: 1e-3
  num_steps: 125
  num_minibatches: 5
  minibatch_by_step: null  # whole env steps; a recurrent policy's sequences
  update_epochs: 4
  ent_coef: 0.0
  gae_lambda: 0.8
eval:
  every: 10
  episodes: 4
  num_envs: 4
  final_episodes: 20
  best_episodes: 8
  deterministic: false
checkpoint:
  envs: false
total_timesteps: 30000
