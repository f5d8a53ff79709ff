# ppo-train's root config. The schema (every key, its type and default, documented) is
# ppo_cli/config.py; these presets set values on top of it. Command-line overrides win.
defaults:
  - base_config
  - _self_
  - env: cartpole
  - algo: ppo
  - model: mlp
  # per (algo, env) tuned values, as rl-baselines3-zoo keeps them: configs/tuned/<algo>_<env>.yaml
  - optional tuned: ${algo}_${env}
  - experiment: null
  # an Optuna search preset (configs/hparams_search)
  - hparams_search: null

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}_${hydra.runtime.choices.env}_${hydra.runtime.choices.algo}_s${seed}
  sweep:
    # the id (set by ppo-train for each command) keeps two sweeps started in the same second
    # apart
    dir: outputs/multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}_${oc.env:PPO_CLI_SWEEP_ID,0}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
  # a failed job is recorded and the sweep goes on; at its end, how many failed (exit code 1
  # if any did)
  callbacks:
    sweep_end:
      _target_: ppo_cli.sweeps.SweepEnd
  # ppo-train's messages: on the console as they are (stdout; errors on stderr), and with times
  # in the run dir's ppo_train.log, which also gets the traceback of an error that ended a run
  job_logging:
    formatters:
      message:
        (): ppo_cli.logs.MessageOnly
    filters:
      below_warning:
        (): ppo_cli.logs.BelowWarning
    handlers:
      console:
        formatter: message
        filters: [below_warning]
      errors:
        class: logging.StreamHandler
        formatter: message
        stream: ext://sys.stderr
        level: WARNING
    root:
      handlers: [console, errors, file]
  job:
    name: ppo_train
    # a job's dir name leaves out some keys (ppo_cli.config.JOB_NAME_EXCLUDED; ppo-train passes
    # them as hydra.job.config.override_dirname.exclude_keys)
