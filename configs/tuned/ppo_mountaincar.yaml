# @package _global_
# PPO on MountainCar-v0, from rl-baselines3-zoo's hyperparams/ppo.yml: 16 envs x 16 steps,
# gamma 0.99, lambda 0.98, 4 epochs of 64-row minibatches, no entropy bonus, observation
# normalization without reward scaling, as the zoo's trained MountainCar-v0 agent on the
# Hugging Face hub (sb3/ppo-MountainCar-v0) was normalized. Over seeds 0-4 the mean is the
# same either way (-113.06 without, -113.83 with reward scaling: the seeds trade places);
# docs/benchmarks.md. Unlike the zoo, the advantages are not normalized (every reward is -1
# until the flag, so a minibatch's advantages are mostly the critic's noise, which
# normalizing scales up to full-size steps): -110.18 over seeds 0-4, against -113.06 with
# them normalized (docs/seeds/mountaincar_norm_adv.md).
env:
  num_envs: 16
algo:
  lr: 3e-4
  anneal_lr: false
  num_steps: 16
  num_minibatches: 4
  update_epochs: 4
  gamma: 0.99
  gae_lambda: 0.98
  norm_obs: true
  norm_reward: false
  norm_adv: false
total_timesteps: 1000000
eval:
  # every 100 iterations of 256 env steps (every 10 would spend about half the run's env
  # steps on evaluation episodes)
  every: 100
  target_return: -110.4
