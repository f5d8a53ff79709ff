# @package _global_
# PPO on BipedalWalker-v3: rl-baselines3-zoo's hyperparams/ppo.yml values as they are (32 envs
# x 2048 steps, gamma 0.999, lambda 0.95, 10 epochs of 64-row minibatches, lr 3e-4, clip
# 0.18, observation normalization and reward scaling, 5M env steps). Seeds 0-2: 288.82 /
# 269.22 / 281.91 greedy, a mean of 279.98 against the zoo's single run of 287.9
# (docs/seeds/bipedalwalker.md; about 22 minutes a seed on a 2-core CPU).
env:
  num_envs: 32
algo:
  lr: 3e-4
  anneal_lr: false
  num_steps: 2048
  num_minibatches: 1024
  update_epochs: 10
  gamma: 0.999
  gae_lambda: 0.95
  clip_coef: 0.18
  norm_obs: true
  norm_reward: true
total_timesteps: 5000000
eval:
  every: 5
  target_return: 280
# Box2D's bodies do not pickle: checkpoints hold no env state, and a resumed run starts new
# episodes
checkpoint:
  envs: false
