# PEARL's 2D point robot: hidden goal on a half circle, dense reward -distance, horizon 20.
# Train and test goals come from disjoint arcs (see pearl_fluid/tasks/point_goal.py).
name: point_goal
num_train_tasks: 40
num_test_tasks: 20
