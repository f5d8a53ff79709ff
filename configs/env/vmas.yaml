# Any VMAS scenario (pip install 'ppo_cli[vmas]'), simulated as one batch of env.num_envs
# copies in PyTorch tensors on the run's device:
#   ppo-train algo=mappo env=vmas env.id=navigation
# env.kwargs go to the scenario (n_agents, ...), except continuous_actions (VMAS's own;
# false: discrete actions). Episodes end where the scenario says it is done, or are cut off
# (and bootstrapped) at env.max_episode_steps, the scenario's horizon.
name: vmas
family: vmas
id: ???
num_envs: 512
max_episode_steps: 100
kwargs:
  continuous_actions: false
