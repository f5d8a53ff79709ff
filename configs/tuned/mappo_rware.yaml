# @package _global_
# MAPPO on the Multi-Robot Warehouse: EPyMARL's values (_epymarl.yaml); the budget is the
# config's default (EPyMARL's on-policy runs: 40M env steps). Measured at 200k env steps:
# docs/seeds/epymarl_tasks.md.
defaults:
  - _epymarl
  - _self_
