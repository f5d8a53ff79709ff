# Any Gymnasium env: env=gym env.id=Acrobot-v1, or a class path env.id=my_pkg.my_module:MyEnv
# (kwargs go to the constructor: env.kwargs.foo=1)
name: gym
family: gymnasium
id: ???
