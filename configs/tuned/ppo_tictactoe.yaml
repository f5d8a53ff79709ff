# @package _global_
# PPO self-play on tictactoe: both seats on one MLP with the seat in its input (the 3x3 board
# is too small to gain from the CNN: 1.7x the env steps/s for the same result); a quarter of
# the episodes against past snapshots, half against the random legal policy
# (ppo_cli.selfplay); 500k env steps (benchmarks/games.py; docs/seeds/tictactoe.md).
algo:
  agent_id: true
  lr: 1.0e-3
  ent_coef: 0.01
model:
  encoder: mlp
env:
  num_envs: 16
selfplay:
  opponent_prob: 0.25
  random_prob: 0.5
total_timesteps: 500000
