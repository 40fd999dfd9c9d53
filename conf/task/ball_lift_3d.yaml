# The fluid task in 3D: a round jet must hold a sphere at a target height in the seed's box
# (open sides, bouncing top); the 2D family's randomized parameters and held-out region with a
# 3D feasibility check (pearl_fluid/tasks/ball_lift_3d.py). The observed field is
# (4, 16, 16, 16); `ae=conv3d` encodes it.
name: ball_lift_3d
num_train_tasks: 20
num_test_tasks: 8
