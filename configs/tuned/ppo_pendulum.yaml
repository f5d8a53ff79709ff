# @package _global_
# PPO on Pendulum-v1, from rl-baselines3-zoo's hyperparams/ppo.yml: 4 envs x 1024 steps,
# gamma 0.9, lambda 0.95, 10 epochs of 64-row minibatches, lr 1e-3, clip 0.2, no entropy
# bonus, gSDE exploration with a new noise matrix every 4 steps; 100k env steps.
env:
  num_envs: 4
algo:
  lr: 1e-3
  anneal_lr: false
  num_steps: 1024
  gamma: 0.9
  gae_lambda: 0.95
  num_minibatches: 64
  update_epochs: 10
model:
  sde: true
  sde_sample_freq: 4
total_timesteps: 100000
eval:
  target_return: -172
