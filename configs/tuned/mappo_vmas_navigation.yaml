# @package _global_
# MAPPO on vmas_navigation: the batched VMAS settings of _vmas.yaml.
defaults:
  - _vmas
  - _self_
