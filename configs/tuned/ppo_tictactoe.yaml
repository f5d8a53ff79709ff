# @package _global_
# PPO self-play on tictactoe: both seats on one MLP with the seat in its input (the 3x3 board
# is too small to gain from the CNN: 1.7x the env steps/s for the same result); a quarter of
# the episodes against past snapshots, half against the random legal policy
# (ppo_cli.selfplay), each opening with 0 to 4 random moves that are not trained on; lr 3e-3
# and 10 epochs over 8 minibatches (with ppo_aec.yaml's lr 1e-3 and 4 epochs over 4 the
# policy stayed near one fixed order of squares, missing blocks and even wins, and lost 4-9%
# as second); 500k env steps (benchmarks/games.py; docs/seeds/tictactoe.md).
algo:
  agent_id: true
  lr: 3.0e-3
  update_epochs: 10
  num_minibatches: 8
  ent_coef: 0.01
model:
  encoder: mlp
env:
  num_envs: 16
selfplay:
  opponent_prob: 0.25
  random_prob: 0.5
  random_opening: 4
total_timesteps: 500000
