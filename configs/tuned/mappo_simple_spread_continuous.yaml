# @package _global_
# MAPPO on continuous MPE Simple Spread: the MPE settings of _mpe_150k.yaml (rollout shape,
# learning rate, budget), no entropy bonus, observation normalization, and the bounds loss
# (algo.bounds_coef=0.1): the Gaussian means of force components drift outside the [0, 1]
# bounds, where clipping hides them from training but not from a greedy (mean) evaluation.
# The loss pulls them back, so the preset is evaluated greedily, as every other: -40.51 /
# -45.68 / -43.12 on seeds 1 / 2 / 3 with env=simple_spread's nearest-first observations
# (in mpe2's world order -56.97 / -58.44 / -56.96, and the figures after these); without
# it, greedy -60.99 / -63.27 on seeds 1 / 2, and the preset before, evaluated by sampled
# actions, -60.19 / -61.20 / -61.15
# (docs/benchmarks.md, "Heterogeneous, competitive and continuous multi-agent envs").
defaults:
  - _mpe_150k
  - _self_
algo:
  ent_coef: 0.0
  norm_obs: true
  bounds_coef: 0.1
