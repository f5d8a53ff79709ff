# @package _global_
# MAPPO on continuous MPE Simple Spread: the discrete preset's rollout shape and budget, a
# lower learning rate for the Gaussian head and no entropy bonus.
defaults:
  - mappo_simple_spread
  - _self_
algo:
  lr: 3e-4
  ent_coef: 0.0
