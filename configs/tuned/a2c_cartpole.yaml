# @package _global_
# A2C on CartPole-v1 (rl-baselines3-zoo: 8 envs, 5-step rollouts, lr 7e-4)
env:
  vectorization: native
  num_envs: 8
total_timesteps: 200000
eval:
  target_return: 475
