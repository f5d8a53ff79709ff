# Jobs of a sweep as Ray tasks (hydra-ray-launcher; extra: ray). With ray.init.address null a
# Ray instance starts on this machine (about 5-7 s) and stops after the sweep; to use a
# running cluster, give its address: hydra.launcher.ray.init.address=ray://head:10001 (or
# "auto" on a cluster node).
#   ppo-train -m hydra/launcher=ray_local seed=0,1,2,3
defaults:
  - ray
ray:
  init:
    address: null
    num_cpus: null       # CPUs Ray may use on this machine; null = all
    # Ray's session files (logs, sockets): a configured place rather than /tmp/ray; kept
    # short because Ray's socket paths must stay under 108 characters
    _temp_dir: ${oc.env:PPO_CLI_RAY_TMP,/tmp/ppo_cli_ray}
  remote:
    num_cpus: 1          # CPUs per job
    num_gpus: 0
