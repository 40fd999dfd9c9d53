# @package _global_
# BallLift in 3D on a CPU: the whole pipeline end to end at a size one core runs in minutes
# (collection on the 3D solver, the 3D conv auto-encoder, PEARL meta-training, meta-test on
# held-out simulators, a video through the 3D renderer). It shows the pipeline works; it is
# far too short to learn the task (the GPU preset is ball_lift_3d_gpu).
#   pearl-fluid-train experiment=ball_lift_3d_cpu
# Budget: 8 training simulators, 100-step episodes (4 s simulated), 2 tasks per iteration
# with 100 prior-z + 100 posterior-z steps, 200 updates per iteration, 3 iterations.
# Building the 3D env compiles the solver for about a minute (cached afterwards).
defaults:
  - override /task: ball_lift_3d
  - override /algo: pearl
  - override /ae: conv3d

sim:
  cpu_max_num_threads: 1
task:
  num_train_tasks: 8
  num_test_tasks: 4
  max_episode_steps: 100
algo:
  hidden_sizes: [128, 128]
  kl_lambda: 1.0
encoder:
  latent_dim: 5
  hidden_sizes: [128, 128]
  use_next_obs_in_context: true
ae:
  epochs: 5
  max_fields: 1024
logger:
  mode: offline
  video: true
train:
  num_iterations: 3
  num_initial_steps: 100
  num_tasks_sample: 2
  num_steps_prior: 100
  num_steps_posterior: 0
  num_extra_rl_steps_posterior: 100
  posterior_from_start: true
  num_train_steps_per_itr: 200
  meta_batch: 4
  batch_size: 64
  embedding_batch_size: 32
  eval_every: 3
  num_eval_train_tasks: 1
  num_eval_test_tasks: 2
  num_exp_traj_eval: 1
  num_eval_episodes: 1
  checkpoint_every: 3
  replay_buffer_size: 2000
meta_test:
  num_tasks: 4
  num_episodes: 2
