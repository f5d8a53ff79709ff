# @package _global_
# The seed paper's Figure 4: the vanilla actor-critic baseline (A2C: no clipping, one
# gradient step per rollout) on CartPole-v0, at the same 200k env steps as PPO.
#   ppo-train -m experiment=paper_cartpole_a2c
defaults:
  - override /env: cartpole_v0
  - override /algo: a2c
total_timesteps: 200000
eval:
  every: 100   # 50 points along the curve
hydra:
  sweep:
    dir: outputs/paper/cartpole_a2c
    subdir: s${seed}
  sweeper:
    params:
      seed: 0,1,2,3,4
