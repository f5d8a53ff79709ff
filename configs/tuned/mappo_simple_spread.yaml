# @package _global_
# MAPPO on MPE Simple Spread within the paper's budget (150 iterations x 40 episodes = 150k
# env steps): 8 env copies x 50 steps (16 episodes) per iteration, 2 minibatches, 10 epochs,
# ReLU MLPs and an entropy bonus of 0.01 as in the official MAPPO code for MPE; the 25-step
# horizon is the task's end (no bootstrap from the critic at the time limit, as the official
# code) with Monte Carlo advantages (lambda 1), as the IPPO preset. With the truncation
# bootstrapped and lambda 0.95, seed 2 learned to drive the agents off the landmarks
# (-108.94 at 150k, worse than random) while seed 0 ended 4 higher than now (-58.52 against
# -62.61). With the share of the 25 steps used so far in the observations and the state
# (env.time_feature: the critic can tell how many steps are left), lambda 0.95 is unbiased
# again: -59.17 and -59.35 on seeds 0 and 2 against -62.61 and -62.11 with lambda 1 and no
# time (docs/seeds/spread_mappo_no_time.md: -62.44 over seeds 0-9). Measured:
# docs/benchmarks.md, "Every seed", and docs/seeds/spread_mappo.md.
env:
  num_envs: 8
  time_feature: true
algo:
  lr: 1e-3
  num_steps: 50
  num_minibatches: 2
  update_epochs: 10
  ent_coef: 0.01
  bootstrap_truncated: false
  gae_lambda: 0.95
model:
  activation: relu
total_timesteps: 150000
