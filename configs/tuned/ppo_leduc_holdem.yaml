# @package _global_
# PPO self-play on Leduc hold'em: both seats on one MLP with the seat in its input; a quarter
# of the hands against past snapshots, half against the random legal policy
# (ppo_cli.selfplay) (benchmarks/games.py; docs/seeds/leduc_holdem.md).
algo:
  agent_id: true
  lr: 1.0e-3
  ent_coef: 0.01
env:
  num_envs: 16
selfplay:
  opponent_prob: 0.25
  random_prob: 0.5
total_timesteps: 200000
