# MPE Simple Spread (mpe2): N cooperating agents cover N landmarks without colliding;
# 25 steps per episode, discrete actions. Global state: env.state() (all agents' observations).
# Each agent sees every landmark and every other agent, nearest first (mpe2's neighbour caps
# set to all of them, so nothing is hidden; they follow env.kwargs.N): slot 0 is whichever
# landmark is nearest to it. MAPPO's preset ends at -46.20 over seeds 0-9 this way, -58.65
# in mpe2's default world order (docs/benchmarks.md, "Every seed"); give
# env.kwargs.num_landmark_neighbors=null env.kwargs.num_agent_neighbors=null for that order.
name: simple_spread
family: pettingzoo
id: mpe2.simple_spread_v4
kwargs:
  N: 3
  local_ratio: 0.5
  max_cycles: 25
  continuous_actions: false
  num_landmark_neighbors: ${.N}
  num_agent_neighbors: ${ppo_cli.others:${.N}}
# what each observation feature is (mpe2's simple_spread with env.kwargs.N agents, each
# seeing all of them: 6 N features), for transfer maps: own velocity (self_vel) and position
# (self_pos), the landmarks' (landmarks; nearest_landmark the first of them) and the other
# agents' (other_agents) positions relative to the agent, nearest first, the other agents'
# communication (comm). N=3: self_vel 0:2, self_pos 2:4, landmarks 4:10, nearest_landmark
# 4:6, other_agents 10:14, comm 14:18
obs_features:
  self_vel: ${ppo_cli.spread:self_vel,${..kwargs.N}}
  self_pos: ${ppo_cli.spread:self_pos,${..kwargs.N}}
  landmarks: ${ppo_cli.spread:landmarks,${..kwargs.N}}
  nearest_landmark: ${ppo_cli.spread:nearest_landmark,${..kwargs.N}}
  other_agents: ${ppo_cli.spread:other_agents,${..kwargs.N}}
  comm: ${ppo_cli.spread:comm,${..kwargs.N}}
# env.state(): the N agents' observations one after another (6 N features each): agent_<i>,
# agent_<i>_self_vel, agent_<i>_nearest_landmark, for N up to 4 (N=3: agent_1 18:36,
# agent_1_self_vel 18:20; an agent past N is outside the state, which a map naming it says)
state_features:
  agent_0: ${ppo_cli.spread:agent_0,${..kwargs.N}}
  agent_0_self_vel: ${ppo_cli.spread:agent_0_self_vel,${..kwargs.N}}
  agent_0_nearest_landmark: ${ppo_cli.spread:agent_0_nearest_landmark,${..kwargs.N}}
  agent_1: ${ppo_cli.spread:agent_1,${..kwargs.N}}
  agent_1_self_vel: ${ppo_cli.spread:agent_1_self_vel,${..kwargs.N}}
  agent_1_nearest_landmark: ${ppo_cli.spread:agent_1_nearest_landmark,${..kwargs.N}}
  agent_2: ${ppo_cli.spread:agent_2,${..kwargs.N}}
  agent_2_self_vel: ${ppo_cli.spread:agent_2_self_vel,${..kwargs.N}}
  agent_2_nearest_landmark: ${ppo_cli.spread:agent_2_nearest_landmark,${..kwargs.N}}
  agent_3: ${ppo_cli.spread:agent_3,${..kwargs.N}}
  agent_3_self_vel: ${ppo_cli.spread:agent_3_self_vel,${..kwargs.N}}
  agent_3_nearest_landmark: ${ppo_cli.spread:agent_3_nearest_landmark,${..kwargs.N}}
