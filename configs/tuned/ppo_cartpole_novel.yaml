# @package _global_
# Recurrent PPO on CartPole without velocities, from rl-baselines3-zoo's RecurrentPPO values
# for CartPoleNoVel-v1 (8 env copies x 32 steps, one minibatch, linear lr 1e-3 and clip 0.2
# schedules, lambda 0.8, observation and reward normalization, ReLU, an LSTM of 64 in actor
# and critic, on the observation with the hidden layers after it: the zoo's layout,
# model.recurrent_first), with 10 epochs rather than the zoo's 20, the actor's and critic's
# gradients clipped each on its own, gamma 0.995 rather than the zoo's 0.98, and sequences
# of 8 steps (algo.chunk_length) from the states stored in the rollout.
# Chunks of 8 and the layer first: 500.00 on each of seeds 0-9, greedy and sampled, at 0.84x
# the update's time per env step of whole 32-step rollouts with the layer after the hidden
# layer (the preset before, also 500.00 greedy on seeds 0-9), and 2.83x the MLP's update
# (docs/benchmarks.md, "Recurrent policies"): padded pieces of 32 steps held 30% more rows
# than the rollout, and the layer on the 2-wide observation does less work than on 64
# features.
# gamma: with 0.98 (a horizon of about 50 steps) every seed balanced for 500 steps within
# 36k env steps, and then on most seeds the last policy fell back to episodes that end at
# 160-330 steps (the cart drifting off while the pole stays up; its cost lies beyond the
# horizon): 500.00 / 174.23 / 319.51 / 328.05 / 208.16 on seeds 0-4 on 2026-12-21's machine
# (500.00 on each on 2026-12-15's, the same code: the machines' rounding decided it). With
# 0.995: 500.00 on seeds 0-4 (docs/seeds/cartpole_novel.md). Also tried with 0.98: 5
# epochs, no advantage normalization, PyTorch's own initialisation with or without one
# gradient norm (the zoo's), an LSTM of 32: 3 or 4 of 5 seeds at 475.
# Epochs: with 20 (and gamma 0.98) the policy reached 500 and fell back on every seed tried
# (final greedy evaluation, 100 episodes): 489.25 / 482.42 / 294.98 on seeds 0 / 1 / 2 (on
# seed 2 with lr 5e-4 204.73, with target_kl 0.02 422.46, without observation and reward
# normalization 332.47; with a GRU 209.42 on seed 0 and 500.0 on seed 2). A GRU also trains
# at half the speed on the CPU; with gamma 0.995 it ends at 499.13-500.00 on seeds 0-4.
# Seed tables: docs/seeds/cartpole_novel.md, cartpole_novel_gru.md.
env:
  num_envs: 8
algo:
  lr: 1e-3
  anneal_lr: true
  anneal_clip: true
  num_steps: 32
  chunk_length: 8
  num_minibatches: 1
  update_epochs: 10
  gamma: 0.995
  gae_lambda: 0.8
  ent_coef: 0.0
  norm_obs: true
  norm_reward: true
  separate_grad_clip: true
model:
  recurrent: lstm
  recurrent_hidden: 64
  recurrent_first: true
  activation: relu
  actor_hidden: [64]
  critic_hidden: [64]
total_timesteps: 100000
eval:
  target_return: 475
