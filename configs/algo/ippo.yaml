# IPPO (de Witt et al. 2020): MAPPO's comparison; the critic reads each agent's own
# observation. Otherwise identical to mappo.
defaults:
  - mappo
  - _self_
name: ippo
critic: local
