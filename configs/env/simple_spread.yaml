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
# what each observation feature is (mpe2's simple_spread scenario with N=3; other N shift
# them), for transfer maps: own velocity and position, the landmarks' and the other agents'
# positions relative to the agent, the other agents' communication
obs_features:
  self_vel: "0:2"
  self_pos: "2:4"
  landmarks: "4:10"
  landmark_0: "4:6"
  landmark_1: "6:8"
  landmark_2: "8:10"
  other_agents: "10:14"
  comm: "14:18"
# env.state(): the three agents' observations one after another (18 features each)
state_features:
  agent_0: "0:18"
  agent_0_self_vel: "0:2"
  agent_0_landmark_0: "4:6"
  agent_1: "18:36"
  agent_1_self_vel: "18:20"
  agent_1_landmark_0: "22:24"
  agent_2: "36:54"
  agent_2_self_vel: "36:38"
  agent_2_landmark_0: "40:42"
