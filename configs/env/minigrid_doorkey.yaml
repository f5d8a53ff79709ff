# MiniGrid-DoorKey-5x5-v0 (the minigrid extra): pick up the key, open the door, reach the
# goal; the agent's 7x7x3 partial view as an image (MiniGrid's ImgObsWrapper), flattened into
# the MLP by the tuned PPO preset (model.encoder=cnn: the small CNN); the reward
# 1 - 0.9 * steps / max_steps on reaching the goal
name: minigrid_doorkey
family: gymnasium
id: minigrid:MiniGrid-DoorKey-5x5-v0
wrappers:
  - minigrid.wrappers.ImgObsWrapper
