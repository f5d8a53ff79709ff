# BipedalWalker-v3 (Box2D, the box2d extra): walk to the end of rough flat terrain with four
# continuous joint torques; 1600-step episodes, -100 for a fall, 300 or more counts as solved
name: bipedalwalker
family: gymnasium
id: BipedalWalker-v3
