# MPE Simple Speaker Listener (mpe2): a speaker that sees the goal colour (obs 3, Discrete(3)
# messages) and a listener that must reach it (obs 11, Discrete(5) moves); a shared reward.
# The two agents have different spaces, so each gets its own networks (parameter_sharing=group).
name: simple_speaker_listener
family: pettingzoo
id: mpe2.simple_speaker_listener_v4
kwargs:
  max_cycles: 25
  continuous_actions: false
