# Level-Based Foraging (the lbf extra: lbforaging 2.0), EPyMARL's benchmark: agents with
# levels collect food whose level their summed levels must reach; one Gymnasium env with
# Tuple spaces, one element per agent (ppo_cli.envs.gymma_env). Any LBF task by env.id:
#   env=lbf env.id=lbforaging:Foraging-10x10-3p-3f-v3
# Rewards are normalised: an episode's rewards summed over agents are 1 when all food is
# collected. EPyMARL's time limit: 50 steps (lbforaging ends its episodes there itself).
name: lbf
family: gymnasium
id: lbforaging:Foraging-8x8-2p-2f-coop-v3
max_episode_steps: 50
