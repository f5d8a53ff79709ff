# @package _global_
# The seed paper's Figure 6: PPO on MPE Simple. Its budget: 100 iterations of 10 episodes of
# 25 steps = 25k env steps. These runs are also the source of paper_spread_transfer.
#   ppo-train -m experiment=paper_simple_ppo
defaults:
  - override /env: simple
  - override /algo: ppo
total_timesteps: 25000
eval:
  every: 2   # 62 points along the curve
hydra:
  sweep:
    dir: outputs/paper/simple_ppo
    subdir: s${seed}
  sweeper:
    params:
      seed: 0,1,2,3,4
