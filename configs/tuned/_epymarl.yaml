# @package _global_
# Not an (algo, env) pair: EPyMARL's MAPPO and IPPO values (uoe-agents/epymarl
# src/config/algs/mappo.yaml, ippo.yaml: lr 3e-4, hidden size 128, agent ids in the input, 10
# env copies) on the team reward (the agents' rewards summed), for its benchmark envs (LBF,
# RWARE); one 50-step stretch per env copy per rollout and the algos' own 10 epochs on one
# minibatch (configs/algo/mappo.yaml). EPyMARL evaluates these policies with sampled actions
# (its soft_policies selector samples in test mode too); the headline here stays greedy, and
# summary.json's final_eval_sampled holds the sampled figure that compares with its tables.
env:
  num_envs: 10
algo:
  lr: 3.0e-4
  num_steps: 50
  reward: sum
  agent_id: true
model:
  actor_hidden: [128, 128]
  critic_hidden: [128, 128]
