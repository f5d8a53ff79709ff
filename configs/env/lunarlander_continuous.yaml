# LunarLanderContinuous-v3 (Box2D, the box2d extra): the same landing with two continuous
# throttles (main, lateral) in [-1, 1]; 200 or more counts as solved
name: lunarlander_continuous
family: gymnasium
id: LunarLanderContinuous-v3
