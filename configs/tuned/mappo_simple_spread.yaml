# @package _global_
# MAPPO on MPE Simple Spread within the paper's budget (150 iterations x 40 episodes = 150k
# env steps): 8 env copies x 50 steps (16 episodes) per iteration, 2 minibatches of whole env
# steps (the global critic runs once per step, not once per agent), 10 epochs, ReLU MLPs, an
# entropy bonus of 0.01 and the team's summed reward as in the official MAPPO code for MPE; the
# 25-step horizon is the task's end (no bootstrap from the critic at the time limit, as the
# official code), and the share of it used so far is in the observations and the state
# (env.time_feature), so that the critic can tell how many steps are left and lambda 0.95 is
# unbiased. With env=simple_spread's nearest-first observations: -46.20 +- 1.15 over seeds
# 0-9 (docs/seeds/spread_mappo.md); in mpe2's world order -58.65 +- 0.69
# (docs/seeds/spread_mappo_world_order.md; with minibatches of agent rows and each agent's
# own reward, -58.77 +- 0.57, docs/seeds/spread_mappo_agent_rows.md, at a lower env steps/s
# on the same seeds). In world order, without the time column lambda 1 was needed
# (-62.44 +- 1.14, docs/seeds/spread_mappo_no_time.md); with the truncation bootstrapped and
# lambda 0.95, seed 2 learned to drive the agents off the landmarks (-108.94 at 150k, worse
# than random). Measured: docs/benchmarks.md, "Every seed", and docs/seeds/spread_mappo.md.
env:
  num_envs: 8
  time_feature: true
algo:
  lr: 1e-3
  num_steps: 50
  num_minibatches: 2
  minibatch_by_step: null  # whole env steps; a recurrent policy's sequences
  reward: sum
  update_epochs: 10
  ent_coef: 0.01
  bootstrap_truncated: false
  gae_lambda: 0.95
model:
  activation: relu
total_timesteps: 150000
