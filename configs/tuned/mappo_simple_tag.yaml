# @package _global_
# MAPPO on MPE simple_tag: the MPE settings and budget of _mpe_150k.yaml (8 env copies x 50 steps,
# 2 minibatches, 10 epochs, lr 1e-3, ReLU, 150k env steps), one network per group, with
# gamma 0.95 and no entropy bonus: with gamma 0.99 and entropy 0.01 the runner learned, on two
# seeds of three, to flee out of the arena and pay the boundary penalty for good.
defaults:
  - _mpe_150k
  - _self_
algo:
  gamma: 0.95
  ent_coef: 0.0
