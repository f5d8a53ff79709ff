# Pendulum-v1: continuous torque in [-2, 2], 200-step episodes, reward in [-16.3, 0]
name: pendulum
family: gymnasium
id: Pendulum-v1
