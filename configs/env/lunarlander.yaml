# LunarLander-v3 (Box2D, the box2d extra): land between the flags with four discrete moves
# (nothing, left, main, right engine); 1000-step episodes, 200 or more counts as solved
name: lunarlander
family: gymnasium
id: LunarLander-v3
