# Jobs of a sweep as a SLURM job array (hydra-submitit-launcher; extra: slurm).
#   ppo-train -m hydra/launcher=slurm hydra.launcher.partition=cpu seed=0,1,2,3,4
# submitit writes its job scripts and logs under <sweep dir>/.submitit/<job id>.
defaults:
  - submitit_slurm
partition: null          # SLURM partition (--partition); null = the cluster's default
timeout_min: 60          # time limit per job, minutes (--time)
cpus_per_task: 2         # CPU cores per job (--cpus-per-task); torch_threads stays 1
gpus_per_node: 0         # GPUs per job (--gpus-per-node); with device=cuda
mem_gb: 8                # memory per job (--mem)
tasks_per_node: 1
nodes: 1
array_parallelism: 64    # jobs of the array running at once (--array=...%64)
# preemption and time limits: SLURM sends USR2 this many seconds before the time limit
# (--signal=USR2@120); the job saves last.pt and submitit requeues it (preemption always; a
# time limit up to max_num_timeout times), and the requeued job resumes from last.pt
signal_delay_s: 120
max_num_timeout: 3
additional_parameters: {}  # any other sbatch option, e.g. {account: myproject, qos: normal}
