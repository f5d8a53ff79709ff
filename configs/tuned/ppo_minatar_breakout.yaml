# @package _global_
# PPO on MinAtar Breakout through the small CNN, from the usual MinAtar PPO values (CleanRL's
# and purejaxrl's for these grids): 8 env copies x 128 steps, 4 minibatches, 4 epochs,
# lr 5e-4 annealed, gamma 0.99, lambda 0.95, entropy bonus 0.01; 300k env steps: 5.34-6.35
# on seeds 0-2 (the same preset with model.encoder=mlp: 4.85-5.55; random 0.27-0.44;
# docs/benchmarks.md).
env:
  num_envs: 8
algo:
  lr: 5e-4
  anneal_lr: true
  num_steps: 128
  num_minibatches: 4
  update_epochs: 4
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.01
total_timesteps: 300000
eval:
  every: 20
