# @package _global_
# MAPPO on MPE simple_speaker_listener: the MPE settings of _mpe_150k.yaml (8 env copies x 50
# steps, 2 minibatches, 10 epochs, lr 1e-3, entropy 0.01, ReLU) and budget (150k env steps), one
# network per group.
defaults:
  - _mpe_150k
  - _self_
