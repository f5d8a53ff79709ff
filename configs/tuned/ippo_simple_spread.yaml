# @package _global_
# IPPO on MPE Simple Spread within the paper's budget (150 iterations x 40 episodes = 150k
# env steps): the MPE settings of _mpe_150k.yaml (8 env copies x 50 steps, 2 minibatches,
# 10 epochs, lr 1e-3, entropy 0.01, ReLU), with the 25-step horizon treated as the task's end
# (no bootstrap from the critic at the time limit), and the share of it used so far in the
# observations (env.time_feature: the critic can tell how many steps are left) with lambda
# 0.95; without the time column lambda 1 was needed (docs/seeds/spread_ippo_no_time.md).
# With the truncation bootstrapped, the local critic's values past the horizon are anchored
# by nothing but the critic itself, and on 2 of 10 seeds the shared policy learns to drive
# every agent off the landmarks (-142.64 and -156.12 at 150k) while the critic still fits
# (explained variance 0.95); halving lr, entropy 0.03 or agent ids did not stop it, and
# neither did algo=mappo's loss values, observation normalization or target_kl=0.01 before.
# With env=simple_spread's nearest-first observations -45.69 +- 1.39 over seeds 0-9, no seed
# below -48.36 (docs/seeds/spread_ippo.md); in mpe2's world order -58.15 +- 1.02, what the
# lines above were measured in (docs/seeds/spread_ippo_world_order.md).
# Measured: docs/benchmarks.md, "Every seed", and docs/seeds/spread_ippo.md.
defaults:
  - _mpe_150k
  - _self_
env:
  time_feature: true
algo:
  bootstrap_truncated: false
  gae_lambda: 0.95
