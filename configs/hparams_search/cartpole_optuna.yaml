# @package _global_
# Optuna's TPE search over PPO on CartPole-v1 (hydra-optuna-sweeper; extra: optuna).
#   ppo-train hparams_search=cartpole_optuna
# Each trial trains with its parameters and returns its final 100-episode evaluation; the
# sweeper maximizes it and writes the best parameters to <sweep dir>/optimization_results.yaml.
# A failed trial (NaN objective) counts as failed and the search goes on.
defaults:
  - override /hydra/sweeper: optuna
  - override /hydra/sweeper/sampler: tpe

total_timesteps: 50000
eval:
  every: 0

hydra:
  mode: MULTIRUN
  sweep:
    subdir: trial_${hydra.job.num}   # the trial's parameters are in its .hydra/overrides.yaml
  sweeper:
    direction: maximize
    study_name: ppo_cartpole
    storage: null
    n_trials: 20
    n_jobs: 1
    max_failure_rate: 1.0
    sampler:
      seed: 0
    params:
      algo.lr: tag(log, interval(1e-4, 3e-3))
      algo.update_epochs: choice(4, 8, 10)
      algo.gae_lambda: interval(0.8, 0.99)
      algo.ent_coef: interval(0.0, 0.02)
