# MAPPO (Yu et al. 2022): PPO with a shared actor on each agent's observation and a
# centralised critic on the global state, value normalization on, as in the official code.
defaults:
  - ppo
  - _self_
name: mappo
critic: global
value_norm: true
