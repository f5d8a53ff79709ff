# @package _global_
# PPO self-play on connect four: both seats on one network (the small CNN on the 6x7 board)
# with the seat in its input; a quarter of the episodes against past snapshots, half against
# the random legal policy (ppo_cli.selfplay) (benchmarks/games.py;
# docs/seeds/connect_four.md).
algo:
  agent_id: true
  lr: 1.0e-3
  ent_coef: 0.01
env:
  num_envs: 16
selfplay:
  opponent_prob: 0.25
  random_prob: 0.5
total_timesteps: 300000
