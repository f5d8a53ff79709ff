# @package _global_
# MAPPO on continuous MPE Simple Spread: the discrete preset's rollout shape, learning rate and
# budget, no entropy bonus, observation normalization, and evaluation by sampled actions: the
# Gaussian means of unused force components drift outside the [0, 1] bounds, where clipping
# makes them irrelevant to training but not to a greedy (mean) evaluation.
defaults:
  - mappo_simple_spread
  - _self_
algo:
  ent_coef: 0.0
  norm_obs: true
eval:
  deterministic: false
