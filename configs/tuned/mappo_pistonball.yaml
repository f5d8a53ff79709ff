# @package _global_
# MAPPO on pistonball: 4 env copies in 2 worker processes x one 125-step episode per iteration,
# 5 minibatches of whole steps (the critic's CNN runs once per step on the 20 views, not once
# per agent), 4 epochs, lr 1e-3, no entropy bonus; evaluations short (an episode is 125
# env steps of 20 rendered views each). Not tuned to a result: seed 0 at 30,000 env steps
# (25 env steps/s here) ended no better than random, its critic's explained variance near 0
# (docs/benchmarks.md); lr 3e-4 with an entropy bonus of 0.01 moved the policy less.
env:
  num_envs: 4
  vectorization: subprocess
  num_workers: 2
algo:
  lr: 1e-3
  num_steps: 125
  num_minibatches: 5
  minibatch_by_step: true
  update_epochs: 4
  ent_coef: 0.0
eval:
  every: 10
  episodes: 4
  num_envs: 4
  final_episodes: 20
  best_episodes: 8
checkpoint:
  envs: false
total_timesteps: 30000
