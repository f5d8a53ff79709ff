# MPE Simple Adversary (mpe2): one adversary (obs 8) and two good agents (obs 10) that compete
# over which of two landmarks is the target; 25 steps, discrete actions. Groups by default:
# adversary = [adversary_0], agent = [agent_0, agent_1].
name: simple_adversary
family: pettingzoo
id: mpe2.simple_adversary_v3
kwargs:
  N: 2
  max_cycles: 25
  continuous_actions: false
