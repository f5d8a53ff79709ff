# @package _global_
# The seed paper's Figures 5 and 7: MAPPO (shared actor, centralised critic on the global
# state) on MPE Simple Spread with 3 agents, from scratch. Its budget: 150 iterations of 40
# episodes of 25 steps = 150k env steps.
#   ppo-train -m experiment=paper_spread_mappo
defaults:
  - override /env: simple_spread
  - override /algo: mappo
total_timesteps: 150000
eval:
  every: 5   # 75 points along the curve
hydra:
  sweep:
    dir: outputs/paper/spread_mappo
    subdir: s${seed}
  sweeper:
    params:
      seed: 0,1,2,3,4
