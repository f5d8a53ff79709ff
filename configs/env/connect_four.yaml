# PettingZoo's connect_four_v3 (a turn-based game, env.family=aec): two seats, 7 columns to
# drop a piece in, the 6x7x2 board from the mover's side and the open columns as
# action_mask; +1 / -1 to the winner / loser, 0 for a draw
name: connect_four
family: aec
id: pettingzoo.classic.connect_four_v3
