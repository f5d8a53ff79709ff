site_name: ppo_cli
site_description: PPO, MAPPO, IPPO and A2C for Gymnasium, PettingZoo and VMAS environments, driven by Hydra configs
docs_dir: docs
site_dir: site
strict: true
validation:
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
hooks:
  - docs/hooks/config_reference.py
exclude_docs: |
  hooks/
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Configuration: configuration.md
  - Environments: environments.md
  - Algorithms: algorithms.md
  - Run outputs and metrics: outputs.md
  - "Tools: ppo-eval, ppo-plot, ppo-summary": tools.md
  - Sweeps and launchers: sweeps.md
  - Resume and errors: resume-and-errors.md
  - Transfer: transfer.md
  - Data-parallel training: distributed.md
  - Benchmarks:
      - Benchmarks: benchmarks.md
      - "The paper's experiments": results.md
      - Mutation testing: mutation.md
      - Every seed:
          - CartPole: seeds/cartpole.md
          - CartPole, one gradient norm: seeds/cartpole_joint_clip.md
          - CartPole, ReLU: seeds/cartpole_relu.md
          - MAPPO, Simple Spread: seeds/spread_mappo.md
          - MAPPO, Simple Spread, world order: seeds/spread_mappo_world_order.md
          - MAPPO, Simple Spread, minibatches of agent rows: seeds/spread_mappo_agent_rows.md
          - MAPPO, Simple Spread, no time column: seeds/spread_mappo_no_time.md
          - MAPPO, Simple Spread, the critic at 3x the rate: seeds/spread_mappo_critic_lr.md
          - MAPPO, Simple Spread, one minibatch: seeds/spread_mappo_1minibatch.md
          - rMAPPO, Simple Spread: seeds/spread_rmappo.md
          - rMAPPO, Simple Spread, world order: seeds/spread_rmappo_world_order.md
          - MAPPO, Simple Spread, 2 torchrun ranks: seeds/spread_mappo_2ranks_nearest.md
          - MAPPO, Simple Spread, 2 torchrun ranks of 8 copies: seeds/spread_mappo_2ranks_x8_nearest.md
          - MAPPO, Simple Spread, 2 torchrun ranks, world order: seeds/spread_mappo_2ranks.md
          - MAPPO, Simple Spread, 2 torchrun ranks of 8 copies, world order: seeds/spread_mappo_2ranks_x8.md
          - MAPPO, Simple Spread, 16 copies: seeds/spread_mappo_16envs.md
          - PPO, Acrobot: seeds/acrobot.md
          - PPO with gSDE, Pendulum: seeds/pendulum.md
          - PPO, LunarLander: seeds/lunarlander.md
          - PPO, LunarLanderContinuous: seeds/lunarlander_continuous.md
          - PPO, BipedalWalker: seeds/bipedalwalker.md
          - PPO, MountainCar: seeds/mountaincar.md
          - PPO, MountainCar, advantages normalized (the preset before): seeds/mountaincar_norm_adv.md
          - PPO, MountainCar with reward scaling: seeds/mountaincar_reward_scaling.md
          - PPO with gSDE, MountainCarContinuous: seeds/mountaincar_continuous.md
          - PPO with gSDE, MountainCarContinuous, one learning rate: seeds/mountaincar_continuous_shared_lr.md
          - PPO with gSDE, MountainCarContinuous, learning rate decayed: seeds/mountaincar_continuous_anneal_lr.md
          - PPO with gSDE, MountainCarContinuous, advantages normalized (the preset before): seeds/mountaincar_continuous_norm_adv.md
          - PPO with gSDE, MountainCarContinuous, orthogonal initialisation: seeds/mountaincar_continuous_ortho.md
          - Recurrent PPO, CartPole without velocities: seeds/cartpole_novel.md
          - Recurrent PPO, CartPole without velocities, whole rollouts, the LSTM after the MLP: seeds/cartpole_novel_whole.md
          - Recurrent PPO (GRU), CartPole without velocities: seeds/cartpole_novel_gru.md
          - MLP PPO, CartPole without velocities: seeds/cartpole_novel_mlp.md
          - Recurrent PPO, CartPole without velocities, gamma 0.98: seeds/cartpole_novel_gamma098.md
          - Recurrent PPO, CartPole without velocities, 5 epochs: seeds/cartpole_novel_e5.md
          - Recurrent PPO, CartPole without velocities, PyTorch's initialisation: seeds/cartpole_novel_ortho_off.md
          - Recurrent PPO, CartPole without velocities, the zoo's initialisation and clipping: seeds/cartpole_novel_zoo.md
          - Recurrent PPO, CartPole without velocities, an LSTM of 32: seeds/cartpole_novel_lstm32.md
          - PPO, MiniGrid DoorKey: seeds/minigrid_doorkey.md
          - PPO with the CNN, MiniGrid DoorKey: seeds/minigrid_doorkey_cnn.md
          - PPO with a CNN, MinAtar Breakout: seeds/minatar_breakout.md
          - PPO with an MLP, MinAtar Breakout: seeds/minatar_breakout_mlp.md
          - MAPPO with CNNs, pistonball: seeds/pistonball.md
          - MAPPO with CNNs, pistonball with 4 pistons: seeds/pistonball_4.md
          - MAPPO with CNNs, pistonball with 10 pistons: seeds/pistonball_10.md
          - MAPPO, Level-Based Foraging: seeds/lbf_mappo.md
          - MAPPO and IPPO, three LBF and two RWARE tasks: seeds/epymarl_tasks.md
          - PPO self-play, tictactoe: seeds/tictactoe.md
          - PPO self-play, connect four: seeds/connect_four.md
          - PPO self-play, Leduc hold'em: seeds/leduc_holdem.md
          - IPPO, Simple Spread: seeds/spread_ippo.md
          - IPPO, Simple Spread, world order: seeds/spread_ippo_world_order.md
          - IPPO, Simple Spread, no time column: seeds/spread_ippo_no_time.md
          - IPPO, Simple Spread, the truncation bootstrapped: seeds/spread_ippo_bootstrap.md
          - IPPO, Simple Spread, MAPPO's values: seeds/spread_ippo_mappo_values.md
          - IPPO, Simple Spread, observation normalization: seeds/spread_ippo_norm_obs.md
          - MAPPO, VMAS simple_spread: seeds/vmas_simple_spread.md
          - MAPPO, simple_reference (no tuned file): seeds/generic_mappo_simple_reference_v3.md
          - MAPPO, simple_formation (no tuned file): seeds/generic_mappo_simple_formation_v2.md
          - MAPPO, simple_line (no tuned file): seeds/generic_mappo_simple_line_v2.md
          - IPPO, simple_reference (no tuned file): seeds/generic_ippo_simple_reference_v3.md
          - PPO, Acrobot (no tuned file): seeds/generic_ppo_acrobot.md
          - PPO, Pendulum (no tuned file): seeds/generic_ppo_pendulum.md
      - Figure tables:
          - PPO, CartPole-v0: figures/cartpole_ppo.md
          - A2C, CartPole-v0: figures/cartpole_a2c.md
          - PPO vs A2C, CartPole-v0: figures/cartpole_ppo_vs_a2c.md
          - PPO, Simple: figures/simple_ppo.md
          - MAPPO, Simple Spread: figures/spread_mappo.md
          - MAPPO from Simple: figures/spread_transfer.md
          - Scratch vs transfer: figures/spread_scratch_vs_transfer.md
  - Design: design.md
  - Python API: python-api.md
