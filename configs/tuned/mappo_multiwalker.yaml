# @package _global_
# MAPPO on SISL multiwalker (500-step episodes, continuous torques): 8 env copies x 125 steps
# per iteration, 4 minibatches, 5 epochs, observation normalization, 300k env steps; with the
# PPO preset's loss and clipping details it was measured with (no entropy bonus, squared value
# loss, no value clipping, one gradient norm of 0.5), pinned against configs/algo/mappo.yaml.
env:
  num_envs: 8
algo:
  lr: 3e-4
  num_steps: 125
  num_minibatches: 4
  update_epochs: 5
  norm_obs: true
  ent_coef: 0.0
  clip_vloss: false
  value_loss: mse
  separate_grad_clip: false
  max_grad_norm: 0.5
eval:
  every: 20
  num_envs: 10
total_timesteps: 300000
