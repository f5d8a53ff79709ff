# The SLURM launcher's code path on this machine: submitit's local executor
# (hydra-submitit-launcher; extra: slurm). Each job is a subprocess; what slurm runs on a
# cluster node, this runs here.
#   ppo-train -m hydra/launcher=local seed=0,1
defaults:
  - submitit_local
timeout_min: 60
cpus_per_task: 1
gpus_per_node: 0
mem_gb: 4
tasks_per_node: 1
nodes: 1
