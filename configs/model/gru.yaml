# The MLP preset with a GRU after the MLP of the actor and of the critic (each its own); the
# update trains on sequences of algo.chunk_length steps (null: the whole rollout)
defaults:
  - mlp
  - _self_
recurrent: gru
recurrent_hidden: 64
