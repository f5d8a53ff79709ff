# CartPole-v1 without the velocities: the observation keeps the cart's position and the
# pole's angle only (rl-baselines3-zoo's CartPoleNoVel), so that balancing needs memory
name: cartpole_novel
family: gymnasium
id: CartPole-v1
wrappers:
  - _target_: ppo_cli.envs.wrappers.KeepObservation
    indices: [0, 2]
