# @package _global_
# The seed paper's Figure 8: MAPPO on Simple Spread started from the PPO weights of MPE
# Simple (run paper_simple_ppo first: seed k starts from outputs/paper/simple_ppo/s<k>).
# Simple's agent sees its velocity and the landmark's offset (4 features); Simple Spread's
# agents see 18 (velocity, position, 3 landmarks, 2 other agents, communication), and the
# MAPPO critic reads the 54-feature global state. The actor's first layer gets Simple's
# columns for the own velocity and the first landmark, the critic's for agent 0's velocity
# and first landmark in the state; every other input column, the optimizer and the
# normalizers start fresh; the later layers (same sizes: 64-64 ReLU, 5 actions) are copied.
#   ppo-train -m experiment=paper_simple_ppo && ppo-train -m experiment=paper_spread_transfer
defaults:
  - override /env: simple_spread
  - override /algo: mappo
total_timesteps: 150000
init_from: outputs/paper/simple_ppo/s${seed}
transfer:
  checkpoint: last
  obs_map:
    self_vel: self_vel
    nearest_landmark: landmark
  critic: copy
  state_map:
    agent_0_self_vel: self_vel
    agent_0_nearest_landmark: landmark
eval:
  every: 5
hydra:
  sweep:
    dir: outputs/paper/spread_transfer
    subdir: s${seed}
  sweeper:
    params:
      seed: 0,1,2,3,4
