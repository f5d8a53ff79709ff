# @package _global_
# PPO on CartPole-v1, tuned for wall-clock on a small CPU: many cheap numpy env copies
# (gymnasium's CartPoleVectorEnv), short rollouts, rl-baselines3-zoo's gamma / lambda and
# linear lr and clip schedules. Reaches 500 in about 20k-40k env steps.
env:
  vectorization: native
  num_envs: 64
algo:
  lr: 1e-3
  anneal_lr: true
  anneal_clip: true
  num_steps: 16
  num_minibatches: 4
  update_epochs: 8
  gamma: 0.98
  gae_lambda: 0.8
total_timesteps: 100000
eval:
  target_return: 475
