# @package _global_
# PPO on Acrobot-v1, from rl-baselines3-zoo's hyperparams/ppo.yml: 16 envs x 256 steps,
# gamma 0.99, lambda 0.94, 4 epochs of 64-row minibatches, no entropy bonus, observation
# normalization and reward scaling (the zoo's normalize: true); the learning rate starts at
# 1e-3 and decays linearly to 0 (the zoo's constant 3e-4 plateaued near -80 on seed 0 at
# 300k, and the decay took seed 0 from -77 to -67 at 1M).
env:
  num_envs: 16
algo:
  lr: 1e-3
  anneal_lr: true
  num_steps: 256
  num_minibatches: 64
  update_epochs: 4
  gamma: 0.99
  gae_lambda: 0.94
  norm_obs: true
  norm_reward: true
total_timesteps: 1000000
eval:
  target_return: -73.5
