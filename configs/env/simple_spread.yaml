# MPE Simple Spread (mpe2): N cooperating agents cover N landmarks without colliding;
# 25 steps per episode, discrete actions. Global state: env.state() (all agents' observations).
name: simple_spread
family: pettingzoo
id: mpe2.simple_spread_v4
kwargs:
  N: 3
  local_ratio: 0.5
  max_cycles: 25
  continuous_actions: false
