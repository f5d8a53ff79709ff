# VMAS navigation: 4 agents with LIDAR each reach their own goal without colliding; shaped
# reward (distance to goal), a penalty per collision; an episode is done (the task's success)
# when every agent is on its goal. 18 observations per agent, 9 discrete actions.
# Batched: env.num_envs copies in one set of tensors on the run's device (pip install
# 'ppo_cli[vmas]'). Discrete actions; env.kwargs.continuous_actions=true for VMAS's
# continuous ones.
defaults:
  - vmas
  - _self_
name: vmas_navigation
id: navigation
