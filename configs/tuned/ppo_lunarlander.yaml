# @package _global_
# PPO on LunarLander-v3, from rl-baselines3-zoo's hyperparams/ppo.yml (LunarLander-v2):
# 16 envs x 1024 steps, gamma 0.999, lambda 0.98, 4 epochs of 64-row minibatches, entropy
# bonus 0.01.
env:
  num_envs: 16
algo:
  lr: 3e-4
  anneal_lr: false
  num_steps: 1024
  num_minibatches: 256
  update_epochs: 4
  gamma: 0.999
  gae_lambda: 0.98
  ent_coef: 0.01
total_timesteps: 1000000
# Box2D's bodies do not pickle: checkpoints hold no env state, and a resumed run starts new
# episodes
checkpoint:
  envs: false
eval:
  target_return: 242
