# MinAtar Breakout (the minatar extra; Young & Tian 2019): a paddle under three rows of
# bricks on a 10x10 grid, +1 a brick, the episode ends when the ball passes the paddle. The
# observation is the grid's four object channels (paddle, ball, trail, brick) as a 10x10x4
# image, which the small CNN encodes; the three moves of MinAtar's minimal action set, sticky
# actions (0.1) and ramping difficulty as MinAtar's defaults; episodes capped at 2,500 steps.
name: minatar_breakout
family: gymnasium
id: minatar.gym:BaseEnv
kwargs:
  game: breakout
  use_minimal_action_set: true
max_episode_steps: 2500
