# PettingZoo's tictactoe_v3 (a turn-based game, env.family=aec): two seats, 9 squares, the
# board from the mover's side (3x3x2: its marks, the opponent's) and the legal squares as
# action_mask; +1 / -1 to the winner / loser, 0 for a draw
name: tictactoe
family: aec
id: pettingzoo.classic.tictactoe_v3
