# MPE Simple (mpe2): one agent moves to a landmark; 25 steps, discrete actions
name: simple
family: pettingzoo
id: mpe2.simple_v3
kwargs:
  max_cycles: 25
  continuous_actions: false
# what each observation feature is (mpe2's simple scenario), for transfer maps
obs_features:
  self_vel: "0:2"
  landmark: "2:4"     # the landmark's position relative to the agent
