# @package _global_
# The seed paper's Figure 3: PPO on CartPole-v0. Its budget: 100 iterations of 10 episodes of
# at most 200 steps, i.e. up to 200k env steps. Five seeds with one command:
#   ppo-train -m experiment=paper_cartpole_ppo
# Runs land in outputs/paper/cartpole_ppo/s<seed>; ppo-plot outputs/paper/cartpole_ppo.
defaults:
  - override /env: cartpole_v0
  - override /algo: ppo
total_timesteps: 200000
eval:
  every: 4   # 48 points along the curve, 10 episodes each (the paper's curve)
hydra:
  sweep:
    dir: outputs/paper/cartpole_ppo
    subdir: s${seed}
  sweeper:
    params:
      seed: 0,1,2,3,4
