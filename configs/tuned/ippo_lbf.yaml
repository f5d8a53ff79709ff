# @package _global_
# IPPO on Level-Based Foraging: EPyMARL's values (_epymarl.yaml) and the budget of
# mappo_lbf.yaml (600k env steps). Measured at 200k env steps beside MAPPO on three LBF
# tasks: docs/seeds/epymarl_tasks.md.
defaults:
  - _epymarl
  - _self_
total_timesteps: 600000
