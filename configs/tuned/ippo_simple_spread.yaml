# @package _global_
# IPPO on MPE Simple Spread within the paper's budget (150 iterations x 40 episodes = 150k
# env steps): the MPE settings of _mpe_150k.yaml (8 env copies x 50 steps, 2 minibatches,
# 10 epochs, lr 1e-3, entropy 0.01, ReLU) with their squared value loss, no value clipping and
# one gradient norm of 0.5. With algo=mappo's own loss and clipping values (clipped Huber loss,
# each network clipped at 10), IPPO's policy collapsed to one constant action on 1 to 2 of
# seeds 0-4, also with observation normalization or target_kl=0.01 (docs/seeds/).
defaults:
  - _mpe_150k
  - _self_
