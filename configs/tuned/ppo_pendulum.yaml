# @package _global_
# PPO on Pendulum-v1 (after rl-baselines3-zoo: 4 envs x 1024 steps, gamma 0.9, lambda 0.95,
# 10 epochs, lr 1e-3), with observation normalization and reward scaling.
env:
  num_envs: 4
algo:
  lr: 1e-3
  num_steps: 1024
  gamma: 0.9
  gae_lambda: 0.95
  num_minibatches: 32
  update_epochs: 10
  norm_obs: true
  norm_reward: true
total_timesteps: 200000
eval:
  target_return: -200
