# Vanilla advantage actor-critic, the paper's baseline (its Figure 4): the same loop as PPO
# with no clipping, one epoch and one minibatch per rollout, i.e. one gradient step of
# -log pi(a|s) * A (the ratio is 1 at that step, so -ratio * A has the same gradient).
name: a2c
lr: 7e-4
anneal_lr: true
num_steps: 5
gamma: 0.99
gae_lambda: 1.0
num_minibatches: 1
update_epochs: 1
norm_adv: false
clip_coef: null
clip_vloss: false
ent_coef: 0.0
vf_coef: 0.5
max_grad_norm: 0.5
target_kl: null
critic: local
