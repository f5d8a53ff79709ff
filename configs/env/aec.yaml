# Any turn-based PettingZoo env (the AEC API: one agent moves at a time) by module path
# (its env()), or a "pkg.module:factory" returning an AEC env:
#   env=aec env.id=pettingzoo.classic.go_v6 env.kwargs.board_size=9
# Legal moves come from the observation's action_mask; every seat plays the shared network
# with the seat in its input (algo.agent_id), the selfplay section adds past snapshots.
name: aec
family: aec
id: ???
