# @package _global_
# MAPPO on MPE Simple Spread within the paper's budget (150 iterations x 40 episodes = 150k
# env steps): 8 env copies x 50 steps (16 episodes) per iteration, 2 minibatches, 10 epochs,
# ReLU MLPs and an entropy bonus of 0.01 as in the official MAPPO code for MPE.
env:
  num_envs: 8
algo:
  lr: 1e-3
  num_steps: 50
  num_minibatches: 2
  update_epochs: 10
  ent_coef: 0.01
model:
  activation: relu
total_timesteps: 150000
