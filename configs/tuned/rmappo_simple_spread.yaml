# @package _global_
# rMAPPO on MPE Simple Spread: MAPPO's tuned values (configs/tuned/mappo_simple_spread.yaml:
# 8 env copies x 50 steps, 2 minibatches, 10 epochs, lr 1e-3, entropy 0.01, ReLU, 150k env
# steps) with the GRU on chunks of 10 steps (algo=rmappo), and the truncation bootstrapped
# with lambda 0.95, as its seed table was measured (MAPPO's file ends the return at the time
# limit since; the GRU did not collapse with the bootstrap on seeds 0-4), and without the
# time column that MAPPO's file adds (env.time_feature), as its table was measured; and with
# each agent's own reward (MAPPO's file sums the reward since; its minibatches of whole env
# steps become the GRU's sequences of steps, as they were when the table was measured)
# With env=simple_spread's nearest-first observations: -49.11 +- 1.00 over seeds 0-4
# (docs/seeds/spread_rmappo.md; world order: -58.28, docs/seeds/spread_rmappo_world_order.md).
defaults:
  - mappo_simple_spread
  - _self_
algo:
  bootstrap_truncated: true
  gae_lambda: 0.95
  reward: individual
env:
  time_feature: false
