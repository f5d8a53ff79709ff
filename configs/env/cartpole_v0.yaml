# CartPole-v0: the paper's 200-step version
name: cartpole_v0
family: gymnasium
id: CartPole-v0
