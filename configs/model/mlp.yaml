# separate actor and critic MLPs
actor_hidden: [64, 64]
critic_hidden: [64, 64]
activation: tanh
