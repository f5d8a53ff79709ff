# @package _global_
# MAPPO on continuous MPE Simple Spread: the MPE settings of _mpe_150k.yaml (rollout shape,
# learning rate, budget), no entropy bonus, observation normalization, and evaluation by sampled
# actions: the Gaussian means of unused force components drift outside the [0, 1] bounds, where
# clipping makes them irrelevant to training but not to a greedy (mean) evaluation.
defaults:
  - _mpe_150k
  - _self_
algo:
  ent_coef: 0.0
  norm_obs: true
eval:
  deterministic: false
