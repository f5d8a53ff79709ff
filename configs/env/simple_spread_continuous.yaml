# MPE Simple Spread with continuous actions: each agent's action is a Box(0, 1, (5,)) of
# force magnitudes (no-op, left, right, down, up); otherwise as env=simple_spread.
defaults:
  - simple_spread
  - _self_
name: simple_spread_continuous
kwargs:
  continuous_actions: true
