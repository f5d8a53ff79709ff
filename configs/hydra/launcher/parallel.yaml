# Jobs of a sweep in parallel on this machine (hydra-joblib-launcher; extra: sweep).
#   ppo-train -m hydra/launcher=parallel seed=0,1,2,3 hydra.launcher.n_jobs=2
# Each job is its own process (joblib's loky backend) with torch_threads=1 (the default), so
# n_jobs jobs use n_jobs cores; keep env.vectorization=sync (or set env.num_workers) so that
# jobs do not start worker processes of their own on every core.
defaults:
  - joblib
# jobs at a time (joblib: -1 = one per CPU core)
n_jobs: 2
