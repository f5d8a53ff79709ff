# MAPPO (Yu et al. 2022): PPO with a shared actor on each agent's observation and a
# centralised critic on the global state. Its own values are the official MAPPO code's for
# MPE, so that an env without a configs/tuned/ file learns: lr 7e-4, one minibatch over the
# whole rollout, 10 epochs, entropy bonus 0.01, value normalization, a clipped Huber value
# loss (delta 10), and the actor's and critic's gradients each clipped on its own at norm 10.
# With the PPO preset's values instead (lr 2.5e-4, 4 minibatches, 4 epochs, no entropy bonus,
# one norm of 0.5) the policy barely moved on mpe2 simple_reference (approx KL about 1e-5 per
# update, entropy at ln 50 after 30k env steps). Measured: docs/benchmarks.md, "Envs without a tuned preset".
defaults:
  - ppo
  - _self_
name: mappo
critic: global
value_norm: true
lr: 7e-4
num_minibatches: 1
update_epochs: 10
ent_coef: 0.01
clip_vloss: true
value_loss: huber
huber_delta: 10.0
separate_grad_clip: true
max_grad_norm: 10.0
