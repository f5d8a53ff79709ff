# MPE Simple (mpe2): one agent moves to a landmark; 25 steps, discrete actions
name: simple
family: pettingzoo
id: mpe2.simple_v3
kwargs:
  max_cycles: 25
  continuous_actions: false
