# @package _global_
# MAPPO on Level-Based Foraging: EPyMARL's values (_epymarl.yaml), 600k env steps.
# Measured: docs/benchmarks.md, "Level-Based Foraging", and docs/seeds/lbf_mappo.md.
defaults:
  - _epymarl
  - _self_
total_timesteps: 600000
