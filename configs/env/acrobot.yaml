# Acrobot-v1: swing the lower link's tip above the bar; reward -1 per step, 500-step episodes
# (truncated at 500), so a return of -100 is 100 steps to the goal
name: acrobot
family: gymnasium
id: Acrobot-v1
