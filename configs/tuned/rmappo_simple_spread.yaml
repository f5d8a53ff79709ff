# @package _global_
# rMAPPO on MPE Simple Spread: MAPPO's tuned values (configs/tuned/mappo_simple_spread.yaml:
# 8 env copies x 50 steps, 2 minibatches, 10 epochs, lr 1e-3, entropy 0.01, ReLU, 150k env
# steps) with the GRU on chunks of 10 steps (algo=rmappo)
defaults:
  - mappo_simple_spread
  - _self_
