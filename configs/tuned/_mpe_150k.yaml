# @package _global_
# Not an (algo, env) pair: the MAPPO settings that the tuned MPE presets of
# simple_speaker_listener, simple_adversary, simple_tag and the continuous simple_spread were
# measured with (docs/benchmarks.md, "Heterogeneous, competitive and continuous multi-agent envs"): 8 env
# copies x 50 steps, 2 minibatches, 10 epochs, lr 1e-3, entropy 0.01, ReLU, 150k env steps,
# and the loss and clipping details of the PPO preset (squared value loss, no value clipping,
# one gradient norm of 0.5 over actor and critic), pinned here so that the generic MAPPO
# values in configs/algo/mappo.yaml do not change them.
env:
  num_envs: 8
algo:
  lr: 1e-3
  num_steps: 50
  num_minibatches: 2
  update_epochs: 10
  ent_coef: 0.01
  clip_vloss: false
  value_loss: mse
  separate_grad_clip: false
  max_grad_norm: 0.5
model:
  activation: relu
total_timesteps: 150000
