# @package _global_
# Not an (algo, env) pair: MAPPO's settings for batched VMAS scenarios, chained by the
# mappo_vmas* presets. One rollout is 512 copies x 100 steps (51,200 env steps, as BenchMARL's
# fine-tuned VMAS config collects 60,000 frames per batch); 4 epochs of 4 minibatches of whole
# env steps, gamma 0.9 (BenchMARL's for VMAS: shaped per-step rewards), two torch threads (the
# batches are large enough for both cores to help). Measured: docs/benchmarks.md, "Batched VMAS envs".
env:
  num_envs: 512
  max_episode_steps: 100
algo:
  num_steps: 100
  num_minibatches: 4
  update_epochs: 4
  gamma: 0.9
  # minibatches of whole steps: the centralised critic runs once per step, not per agent
  minibatch_by_step: null  # whole env steps; a recurrent policy's sequences
torch_threads: 2
total_timesteps: 1024000
eval:
  every: 2
  # the batched evaluation runs all 100 episodes as one batch: no dearer than 10
  episodes: 100
