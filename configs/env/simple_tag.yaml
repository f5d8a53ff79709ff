# MPE Simple Tag (mpe2): three slower adversaries (obs 16) chase one faster good agent (obs 14)
# among two obstacles; 25 steps, discrete actions. Groups by default: adversary (3 agents,
# one shared network) and agent.
name: simple_tag
family: pettingzoo
id: mpe2.simple_tag_v4
kwargs:
  num_good: 1
  num_adversaries: 3
  num_obstacles: 2
  max_cycles: 25
  continuous_actions: false
