# @package _global_
# rMAPPO, the official MAPPO code's default for MPE: MAPPO with a GRU (hidden size 64) after
# the MLP of the actor and of the critic, trained on chunks of 10 steps (its
# data_chunk_length), each chunk started from the hidden state stored at its first step.
# model=lstm swaps the GRU for an LSTM; model.recurrent=null gives MAPPO's MLP.
defaults:
  - /algo/mappo@algo
  - _self_
algo:
  name: rmappo
  chunk_length: 10
  # a rollout of whole chunks (MAPPO's 128 steps would not divide into 10s); the tuned MPE
  # presets use 50 as well
  num_steps: 50
model:
  recurrent: gru
  recurrent_hidden: 64
