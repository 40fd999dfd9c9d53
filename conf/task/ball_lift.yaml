# The fluid task: a tube's water jet must hold a ball at a target height; randomized simulators
# (see pearl_fluid/tasks/ball_lift.py for the parameter ranges and the held-out region).
name: ball_lift
num_train_tasks: 20
num_test_tasks: 8
