# @package _global_
# PPO on MiniGrid-DoorKey-5x5-v0, rl-baselines3-zoo's way: an MLP on the flattened 7x7x3 view
# with observation and reward normalization (the zoo's FlatObsWrapper and normalize: true),
# and its PPO values (8 env copies x 128 steps, minibatches of 64, 10 epochs, lr 2.5e-4,
# gamma 0.99, lambda 0.95, 100k env steps) with an entropy bonus of 0.01 for the sparse
# reward. The small CNN on the same view (model.encoder=cnn, no normalization) reached the
# goal by sampling on seeds 1 and 2 but its argmax turned in place (greedy 0.00 and 0.08);
# the zoo's entropy bonus of 0 lost seed 1 (docs/benchmarks.md#image-observations-minigrid).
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
  norm_obs: true
  norm_reward: true
model:
  encoder: mlp
total_timesteps: 100000
eval:
  target_return: 0.93
