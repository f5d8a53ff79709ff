# MountainCar-v0: drive an underpowered car up the right hill by rocking it; reward -1 per
# step, 200-step episodes (truncated at 200), so -200 means the goal was never reached
name: mountaincar
family: gymnasium
id: MountainCar-v0
