# The MLP preset with an LSTM after the MLP of the actor and of the critic (each its own); the
# update trains on sequences of algo.chunk_length steps (null: the whole rollout)
defaults:
  - mlp
  - _self_
recurrent: lstm
recurrent_hidden: 64
