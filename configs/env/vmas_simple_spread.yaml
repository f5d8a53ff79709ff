# VMAS's own simple_spread (MPE's, batched in torch): 3 agents cover 3 landmarks without
# colliding; a shared reward, no done state (episodes are cut off at the horizon).
# Batched: env.num_envs copies in one set of tensors on the run's device (pip install
# 'ppo_cli[vmas]'). Discrete actions; env.kwargs.continuous_actions=true for VMAS's
# continuous ones.
defaults:
  - vmas
  - _self_
name: vmas_simple_spread
id: simple_spread
