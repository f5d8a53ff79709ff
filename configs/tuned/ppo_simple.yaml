# @package _global_
# PPO on MPE Simple within the paper's budget (100 iterations x 10 episodes = 25k env steps):
# short rollouts and many small minibatches, so that 25k steps give enough updates.
env:
  num_envs: 8
algo:
  lr: 1e-3
  num_steps: 25
  num_minibatches: 4
  update_epochs: 10
model:
  activation: relu
total_timesteps: 25000
