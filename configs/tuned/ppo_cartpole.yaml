# @package _global_
# PPO on CartPole-v1, tuned for wall-clock on a small CPU: many cheap numpy env copies
# (gymnasium's CartPoleVectorEnv), short rollouts, rl-baselines3-zoo's gamma / lambda and
# linear lr and clip schedules. Reaches 500 in about 20k-40k env steps. The actor's and
# the critic's gradients are clipped each on its own: with one norm over both, the critic's
# (in return units, norm 3-4 against the actor's 0.1) sets the actor's step size, which then
# grows to full size once the critic fits at 500, and the policy drifted away from 500 on 3
# of seeds 0-9 (benchmarks/seeds.py: last policy >= 475 on 7 of 10 seeds, 9 of 10 with it;
# 10 of 10 when the evaluations ran on single env copies).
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
  separate_grad_clip: true
total_timesteps: 100000
eval:
  target_return: 475
