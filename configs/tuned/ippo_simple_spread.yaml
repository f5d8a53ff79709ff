# @package _global_
# IPPO on MPE Simple Spread within the paper's budget (150 iterations x 40 episodes = 150k
# env steps): the MPE settings of _mpe_150k.yaml (8 env copies x 50 steps, 2 minibatches,
# 10 epochs, lr 1e-3, entropy 0.01, ReLU) with their squared value loss, no value clipping and
# one gradient norm of 0.5. IPPO's policy collapses to one constant action on some seeds at
# this budget with these values (seeds 5 and 8 of 0-9, docs/seeds/spread_ippo.md) and with
# algo=mappo's own (clipped Huber loss, each network clipped at 10: seed 3 of 0-3), also with
# observation normalization or target_kl=0.01 (docs/seeds/spread_ippo_*.md); MAPPO's
# centralised critic does not (docs/seeds/spread_mappo.md).
defaults:
  - _mpe_150k
  - _self_
