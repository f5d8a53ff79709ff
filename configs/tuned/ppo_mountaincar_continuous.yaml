# @package _global_
# PPO on MountainCarContinuous-v0, from rl-baselines3-zoo's hyperparams/ppo.yml: one env,
# 8-step rollouts, 10 epochs, gamma 0.9999, lambda 0.9, lr 7.77e-5, clip 0.1, entropy bonus
# 0.00429, value coefficient 0.19, gradient norm 5, observation normalization and reward
# scaling; gSDE exploration with log_std_init -3.29; PyTorch's own initialisation (the zoo's
# ortho_init=False; the orthogonal one starts the mean force near zero, and with it 3 of 5
# seeds ended at 88 or more, against 4 of 5; docs/benchmarks.md). Unlike the zoo, the
# advantages are not normalized: over a rollout's 8 rows, normalizing them makes every update
# as large when they hold only noise as when they hold the goal, and with it one seed of 5
# lost the goal for good (72.00 mean over seeds 0-4, against 85.22 without; docs/benchmarks.md).
# Unlike the zoo, the critic learns at ten times the actor's rate (algo.critic_lr): at the
# actor's, the critic's values did not tell an 8-step rollout's rows apart, the advantages
# were its errors, and 2 of 10 seeds lost the goal they had found (90.05 over seeds 0-9, the
# worst 71.75); with it, 96.75 over seeds 0-9, every seed at 94 or more (docs/benchmarks.md).
env:
  num_envs: 1
algo:
  lr: 7.77e-5
  critic_lr: 7.77e-4
  anneal_lr: false
  num_steps: 8
  num_minibatches: 1
  update_epochs: 10
  gamma: 0.9999
  gae_lambda: 0.9
  clip_coef: 0.1
  ent_coef: 0.00429
  vf_coef: 0.19
  max_grad_norm: 5.0
  norm_adv: false
  norm_obs: true
  norm_reward: true
model:
  sde: true
  ortho_init: false
  log_std_init: -3.29
total_timesteps: 50000
eval:
  every: 500
  target_return: 88
