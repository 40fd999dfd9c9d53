# @package _global_
# BallLift in 3D, GPU preset for the full study (one CUDA GPU per run): the 2D GPU preset's
# learner and schedule on the 3D family, with a grid fine enough for the sphere.
#   pearl-fluid-train experiment=ball_lift_3d_gpu seed=0
# Grid: 64 cells across the 1 m cube (1.56 cm cells, the ball 2.6 - 3.8 cells in radius,
# the outlet 2 - 3 cells across; the CPU default of 32 cells gives the ball under 2 cells),
# 8 envs in one batched solver. The pool: the CPU default's 8192 particles hold the jets at
# 32 cells with room to spare; 8x the particles per volume at 64 cells need 32768.
# Not yet run: no GPU has been lent to this project's work (experiments/gpu_check.sh).
defaults:
  - override /task: ball_lift_3d
  - override /algo: pearl
  - override /ae: conv3d
  - override /sim: cuda

device: cuda
sim:
  solver:
    n_grid: 64
    max_particles: 32768
task:
  num_train_tasks: 40
  num_test_tasks: 20
  max_episode_steps: 1000  # 40 s simulated, as in the seed
algo:
  hidden_sizes: [300, 300, 300]
  kl_lambda: 1.0
encoder:
  latent_dim: 5
  hidden_sizes: [200, 200, 200]
  use_next_obs_in_context: true
ae:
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
  posterior_from_start: true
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
