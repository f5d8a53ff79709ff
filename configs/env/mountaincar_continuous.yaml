# MountainCarContinuous-v0: the same hill with a continuous force in [-1, 1]; +100 at the goal
# less 0.1 x force^2 per step, 999-step episodes, so doing nothing scores 0 and a return
# near 90-95 means the goal was reached with little force
name: mountaincar_continuous
family: gymnasium
id: MountainCarContinuous-v0
