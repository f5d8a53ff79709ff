# The Multi-Robot Warehouse (the rware extra: rware 2.0), EPyMARL's benchmark: robots carry
# requested shelves to the goal and back; one Gymnasium env with Tuple spaces, one element
# per agent (ppo_cli.envs.gymma_env). Any RWARE task by env.id:
#   env=rware env.id=rware:rware-small-4ag-v2
# A robot gets 1 per delivered shelf; EPyMARL's time limit: 500 steps. rware's own max_steps
# (500 in its registered tasks) ends the episode on that same step as a termination, so the
# trainer takes the end as terminal, as EPyMARL does; env.kwargs.max_steps=null leaves the
# limit to max_episode_steps, a truncation (bootstrapped).
name: rware
family: gymnasium
id: rware:rware-tiny-2ag-v2
max_episode_steps: 500
