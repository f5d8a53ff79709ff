# @package _global_
# Recurrent PPO on CartPole without velocities, from rl-baselines3-zoo's RecurrentPPO values
# for CartPoleNoVel-v1 (8 env copies x 32 steps, one minibatch, 20 epochs, linear lr 1e-3 and
# clip 0.2 schedules, gamma 0.98, lambda 0.8, observation and reward normalization, ReLU, an
# LSTM of 64 in actor and critic); whole 32-step rollouts as the sequences.
env:
  num_envs: 8
algo:
  lr: 1e-3
  anneal_lr: true
  anneal_clip: true
  num_steps: 32
  num_minibatches: 1
  update_epochs: 20
  gamma: 0.98
  gae_lambda: 0.8
  ent_coef: 0.0
  norm_obs: true
  norm_reward: true
model:
  recurrent: lstm
  recurrent_hidden: 64
  activation: relu
  actor_hidden: [64]
  critic_hidden: [64]
total_timesteps: 100000
eval:
  target_return: 475
