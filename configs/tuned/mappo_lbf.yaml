# @package _global_
# MAPPO on Level-Based Foraging, from EPyMARL's MAPPO values (lr 3e-4, hidden size 128, agent
# ids in the input, 10 env copies) on the team reward (LBF's rewards summed over agents);
# one 50-step episode per env copy per rollout; MAPPO's own 10 epochs on one minibatch
# (configs/algo/mappo.yaml). Measured: docs/benchmarks.md, "Level-Based Foraging".
env:
  num_envs: 10
algo:
  lr: 3.0e-4
  num_steps: 50
  reward: sum
  agent_id: true
model:
  actor_hidden: [128, 128]
  critic_hidden: [128, 128]
total_timesteps: 600000
