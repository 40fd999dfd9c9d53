# @package _global_
# BallLift study, GPU preset (experiments/ball_lift/README.md): the seed's scale. More
# particles (a finer solver grid), the seed's ~1000-step episodes (40 s simulated), 40
# training simulators stepped 8 at a time in one CUDA solver, oyster-sized networks and
# batches. Its wall time is not measured yet (docs/results.md lists what ran where); time one
# iteration before a sweep and read time/iteration_s in metrics.csv:
#   pearl-fluid-train experiment=ball_lift_gpu train.num_iterations=1 train.eval_every=1
defaults:
  - override /task: ball_lift
  - override /algo: pearl
  - override /sim: cuda

device: cuda
sim:
  solver:
    n_grid: 96  # 2x the CPU grid: cells of 1.04 cm, the ball 4-6 cells in radius
    max_particles: 16384  # per env (particles_per_cell 2 on the 4x finer cells)
task:
  num_train_tasks: 40
  num_test_tasks: 20
  max_episode_steps: 1000  # 40 s simulated, as in the seed
algo:
  hidden_sizes: [300, 300, 300]
  kl_lambda: 1.0  # as the CPU preset (docs/results_history.md, "Why PEARL did not learn")
encoder:
  latent_dim: 5
  hidden_sizes: [200, 200, 200]
  use_next_obs_in_context: true
ae:
  latent_dim: 16
  epochs: 30
  max_fields: 16384
logger:
  mode: offline
  video: true
train:
  num_iterations: 200
  num_initial_steps: 1000
  num_tasks_sample: 8
  num_envs: 8
  num_steps_prior: 1000
  num_steps_posterior: 0
  num_extra_rl_steps_posterior: 1000
  # One 1000-step trajectory per phase: under oyster's schedule the posterior phase would
  # run on the prior z (PEARL then never acts on an inferred z while training).
  posterior_from_start: true
  # Half an update per collected env step (8 tasks x 2000 steps per iteration): more updates
  # per env step learned faster on the CPU preset (docs/results_history.md).
  num_train_steps_per_itr: 8000
  meta_batch: 16
  batch_size: 256
  embedding_batch_size: 100
  eval_every: 10
  num_eval_train_tasks: 5
  num_eval_test_tasks: 10
  num_exp_traj_eval: 1
  num_eval_episodes: 3
  checkpoint_every: 10
  replay_buffer_size: 1000000
meta_test:
  num_tasks: 20
  num_episodes: 5
