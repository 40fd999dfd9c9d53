# @package _global_
# BallLift study (experiments/ball_lift/README.md), CPU preset: one meta-training run of
# PEARL, `sac` or `sac_oracle` per CPU core.
#   pearl-fluid-train -m experiment=ball_lift_cpu algo=pearl seed=0,1,2
#   pearl-fluid-train -m experiment=ball_lift_cpu algo=sac,sac_oracle seed=0,1
# Budget: 16 training simulators, 250-step episodes (10 s simulated), 4 tasks refreshed per
# iteration with 250 prior-z + 250 posterior-z steps each (one batched solver of 4 envs),
# 2000 gradient steps per iteration (one per collected env step), 60 iterations: 124k
# training env steps and 120k updates. The updates take most of an iteration's time; the
# time of each phase is in metrics.csv (time/collect_s, time/train_s). Resume is exact, so
# `train.resume=<run> train.num_iterations=<more>` extends a run.
# KL weight 1.0: rewards of up to 11 per step give a critic loss of ~200, against which
# oyster's 0.1 hardly weighs (docs/results_history.md, "Why PEARL did not learn").
defaults:
  - override /task: ball_lift
  - override /algo: pearl

sim:
  cpu_max_num_threads: 1  # one core per run; one thread also fuses each run's substeps
task:
  num_train_tasks: 16
  num_test_tasks: 8
  max_episode_steps: 250  # 10 s simulated at 0.04 s per control step
algo:
  hidden_sizes: [128, 128]
  kl_lambda: 1.0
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
  num_iterations: 60
  num_initial_steps: 250  # one prior-z episode per training simulator
  num_tasks_sample: 4
  num_steps_prior: 250
  num_steps_posterior: 0
  num_extra_rl_steps_posterior: 250
  # One 250-step trajectory per phase: under oyster's schedule the posterior phase would
  # run on the prior z (PEARL then never acts on an inferred z while training).
  posterior_from_start: true
  num_train_steps_per_itr: 2000  # one update per collected env step (SAC's usual ratio)
  meta_batch: 8
  batch_size: 128
  embedding_batch_size: 64
  eval_every: 5
  num_eval_train_tasks: 2
  num_eval_test_tasks: 4
  num_exp_traj_eval: 1
  num_eval_episodes: 2
  checkpoint_every: 5
  # per task; over 60 iterations a task gets about 250 + 60 x 4 / 16 x 500 = 7750 steps, so
  # nothing is evicted
  replay_buffer_size: 10000
meta_test:
  num_tasks: 8
  num_episodes: 3
