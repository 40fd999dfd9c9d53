# @package _global_
# BallLift study (experiments/ball_lift/README.md), CPU preset: one meta-training run of
# PEARL, `sac` or `sac_oracle` within 90 minutes on the project's 2-core CPU machine.
#   pearl-fluid-train -m experiment=ball_lift_cpu algo=pearl seed=0,1,2
#   pearl-fluid-train -m experiment=ball_lift_cpu algo=sac,sac_oracle seed=0,1
# Budget (estimated from a timed 2-iteration run of this preset, docs/results.md "Budget"):
# 16 training simulators, 250-step episodes (10 s simulated, the horizon of the
# reference-controller table in docs/results.md), 4 tasks refreshed per iteration with 250
# prior-z + 250 posterior-z steps each (one batched solver of 4 envs), 500 gradient steps per
# iteration, 25 iterations: 54k training env steps and 12.5k updates. Collection dominates
# (about 17 env steps/s on one thread here, against 37 updates/s).
defaults:
  - override /task: ball_lift
  - override /algo: pearl

sim:
  cpu_max_num_threads: 1  # as timed; the shared 2-core machine gains little from 2 threads
task:
  num_train_tasks: 16
  num_test_tasks: 8
  max_episode_steps: 250  # 10 s simulated at 0.04 s per control step
algo:
  hidden_sizes: [128, 128]
encoder:
  latent_dim: 5
  hidden_sizes: [128, 128]
  use_next_obs_in_context: true
ae:
  latent_dim: 16  # the code size of experiments/ball_lift/autoencoder.py
  epochs: 20
  max_fields: 4096
logger:
  mode: offline
  video: true
train:
  num_iterations: 25
  num_initial_steps: 250  # one prior-z episode per training simulator
  num_tasks_sample: 4
  num_steps_prior: 250
  num_steps_posterior: 0
  num_extra_rl_steps_posterior: 250
  # One 250-step trajectory per phase: under oyster's schedule the posterior phase would
  # run on the prior z (PEARL then never acts on an inferred z while training).
  posterior_from_start: true
  num_train_steps_per_itr: 500
  meta_batch: 8
  batch_size: 128
  embedding_batch_size: 64
  eval_every: 5
  num_eval_train_tasks: 2
  num_eval_test_tasks: 4
  num_exp_traj_eval: 1
  num_eval_episodes: 2
  checkpoint_every: 5
  replay_buffer_size: 10000  # per task; a task gets about 250 + 10 x 500 = 5250 steps
meta_test:
  num_tasks: 8
  num_episodes: 3
