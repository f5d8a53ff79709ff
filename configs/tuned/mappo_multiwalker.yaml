# @package _global_
# MAPPO on SISL multiwalker (500-step episodes, continuous torques): 8 env copies x 125 steps
# per iteration, 4 minibatches, 5 epochs, observation normalization, 300k env steps.
env:
  num_envs: 8
algo:
  lr: 3e-4
  num_steps: 125
  num_minibatches: 4
  update_epochs: 5
  norm_obs: true
eval:
  every: 20
  num_envs: 10
total_timesteps: 300000
