# @package _global_
# Optuna's TPE search over MAPPO on MPE Simple Spread (hydra-optuna-sweeper; extra: optuna).
#   ppo-train hparams_search=spread_optuna
# Each trial trains for 100k env steps and returns its final 100-episode evaluation (summed
# over the agents); the best parameters land in <sweep dir>/optimization_results.yaml.
defaults:
  - override /env: simple_spread
  - override /algo: mappo
  - override /hydra/sweeper: optuna
  - override /hydra/sweeper/sampler: tpe

total_timesteps: 100000
eval:
  every: 0

hydra:
  mode: MULTIRUN
  sweep:
    subdir: trial_${hydra.job.num}   # the trial's parameters are in its .hydra/overrides.yaml
  sweeper:
    direction: maximize
    study_name: mappo_simple_spread
    storage: null
    n_trials: 30
    n_jobs: 1
    max_failure_rate: 1.0
    sampler:
      seed: 0
    params:
      algo.lr: tag(log, interval(1e-4, 3e-3))
      algo.update_epochs: choice(5, 10, 15)
      algo.num_minibatches: choice(1, 2, 4)
      algo.ent_coef: interval(0.0, 0.03)
      algo.clip_coef: interval(0.1, 0.3)
