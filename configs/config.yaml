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

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}_${hydra.runtime.choices.env}_${hydra.runtime.choices.algo}_s${seed}
  sweep:
    dir: outputs/multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
  job:
    name: ppo_train
    config:
      override_dirname:
        exclude_keys: [resume, progress]
