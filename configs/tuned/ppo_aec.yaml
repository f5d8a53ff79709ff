# @package _global_
# PPO self-play on any turn-based game (env=aec): both seats on one network with the seat in
# its input; a quarter of the episodes against past snapshots, half against the random
# legal policy (ppo_cli.selfplay). The values of the connect_four preset (tictactoe's own
# learns faster with more epochs and random openings: ppo_tictactoe.yaml).
algo:
  agent_id: true
  lr: 1.0e-3
  ent_coef: 0.01
env:
  num_envs: 16
selfplay:
  opponent_prob: 0.25
  random_prob: 0.5
