# PettingZoo's leduc_holdem_v4 (a turn-based card game, env.family=aec; the classic extra:
# RLCard): two seats, a six-card deck, two betting rounds; the hand and the public card as
# 36 features, call / raise / fold / check with the legal ones as action_mask; the payoff in
# chips to each player at the hand's end
name: leduc_holdem
family: aec
id: pettingzoo.classic.leduc_holdem_v4
