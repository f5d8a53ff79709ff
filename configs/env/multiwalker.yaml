# SISL Multiwalker (PettingZoo): three bipedal walkers carry a package; continuous 4-D torques,
# obs 31 each, shared reward, an episode ends when a walker or the package falls (-100).
# Needs the extra: pip install 'ppo_cli[sisl]' (Box2D).
name: multiwalker
family: pettingzoo
id: pettingzoo.sisl.multiwalker_v10
kwargs:
  n_walkers: 3
  max_cycles: 500
  terminate_on_fall: true
  shared_reward: true
# its state() fails once a walker has fallen: the critic reads the walkers' observations
state: concat
