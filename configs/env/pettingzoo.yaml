# Any PettingZoo env by module path (parallel_env() or a parallelizable env()), or a
# "pkg.module:factory" returning a ParallelEnv:
#   env=pettingzoo env.id=mpe2.simple_reference_v3 env.kwargs.max_cycles=25
name: pettingzoo
family: pettingzoo
id: ???
