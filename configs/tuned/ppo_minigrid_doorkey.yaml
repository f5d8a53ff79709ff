# @package _global_
# PPO on MiniGrid-DoorKey-5x5-v0 through the small CNN, from rl-baselines3-zoo's PPO values
# for it (8 env copies x 128 steps, minibatches of 64, 10 epochs, lr 2.5e-4, gamma 0.99,
# lambda 0.95, 100k env steps) with an entropy bonus of 0.01 for the sparse reward.
env:
  num_envs: 8
algo:
  lr: 2.5e-4
  num_steps: 128
  num_minibatches: 16
  update_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.01
total_timesteps: 100000
eval:
  target_return: 0.93
