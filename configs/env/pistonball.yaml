# PettingZoo Butterfly pistonball_v6 (the butterfly extra): 20 pistons move a ball to the left
# wall; each piston sees the 120x457 pixels over itself and its two neighbours and moves down,
# stays or up (continuous: false); every piston gets the team reward (the ball's progress,
# 100 for the whole way, less 0.1 a step), 125 steps. SuperSuit's wrappers turn each view
# into three stacked 40x40 grey frames, which the Nature CNN encodes. The env draws its
# observations only with a render mode (without one they stay the first frame's).
name: pistonball
family: pettingzoo
id: pettingzoo.butterfly.pistonball_v6
kwargs:
  continuous: false
  render_mode: rgb_array
wrappers:
  - {_target_: supersuit.color_reduction_v0, mode: full}
  - {_target_: supersuit.resize_v1, x_size: 40, y_size: 40}
  - {_target_: supersuit.frame_stack_v1, stack_size: 3}
# the critic reads every piston's frames (a CNN on each, features concatenated): env.state()
# is the whole 560x880 screen in colour
state: concat
