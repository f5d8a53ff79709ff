# CartPole-v1: 500-step episodes (truncated at 500), reward 1 per step
name: cartpole
family: gymnasium
id: CartPole-v1
