# PPO (Schulman et al. 2017) with the implementation details of CleanRL's ppo.py.
# On a multi-agent env: a shared actor and a critic on each agent's own observation.
name: ppo
lr: 2.5e-4
anneal_lr: true
num_steps: 128
gamma: 0.99
gae_lambda: 0.95
num_minibatches: 4
update_epochs: 4
norm_adv: true
clip_coef: 0.2
clip_vloss: false
ent_coef: 0.0
vf_coef: 0.5
max_grad_norm: 0.5
target_kl: null
critic: local
