# VMAS balance: 3 agents carry a line with a package on it to the package's goal; the
# episode is done when the package reaches the goal or falls on the ground. 9 discrete actions.
# Batched: env.num_envs copies in one set of tensors on the run's device (pip install
# 'ppo_cli[vmas]'). Discrete actions; env.kwargs.continuous_actions=true for VMAS's
# continuous ones.
defaults:
  - vmas
  - _self_
name: vmas_balance
id: balance
