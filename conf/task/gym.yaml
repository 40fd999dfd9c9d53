# One Gymnasium environment as a single task (every sampled task is the same one): a sanity
# check of the SAC core, e.g. `task=gym task.params.env_id=Pendulum-v1 algo=sac`.
name: gym
params:
  env_id: Pendulum-v1
num_train_tasks: 1
num_test_tasks: 1
