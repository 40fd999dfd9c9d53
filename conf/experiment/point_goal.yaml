# @package _global_
# The cheap validation of the meta-RL stack (docs/pearl.md, "Validation"): PEARL's point robot
# with a CPU budget of minutes. Compare algorithms with the same budget and evaluation:
#   pearl-fluid-train -m experiment=point_goal algo=pearl,sac,sac_oracle
# Deviations from oyster's point-robot settings, chosen for learning speed on a CPU (measured in
# docs/pearl.md): 128x2 networks and a 128x2 encoder with meta-batch 8 x 128 (about 60 updates/s
# on one thread here; oyster's 300x3 / 200x3 at 16 x 256: about 2), learning rate 1e-3
# everywhere (oyster: 3e-4), a discount of 0.9 for the 20-step horizon, reward scale 10
# (oyster: 100, which made the diagonal posterior's KL explode at this budget; with full-rank
# factors 30 makes every algorithm faster and leaves the normalised score at 0.956, docs/pearl.md
# "The remaining gap"), next observations in the
# context, 100 initial steps per task, 80 iterations (24,000 updates). Kept from oyster: 80
# training tasks (at 6,000 updates the held-out return was -15.8 with 20 tasks, -10.4 with 80),
# the KL weight 0.1, and PEARL's Gaussian encoder: its prior samples are the exploration (the
# deterministic encoder's prior is z = 0 for every task, so nothing explores). Added: full-rank
# precisions in the encoder's factors (encoder.precision_rank = latent_dim; PEARL's factors are
# diagonal and cannot express one transition's linear constraint on the goal; with them the
# held-out return at 12,000 updates went from -5.96 to -5.25, docs/pearl.md "Encoder
# precision"). The meta-test runs K = 8 trajectories, the first 4 with a fresh z ~ prior each
# (num_exp_traj_eval, oyster uses 5 on its sparse point robot): the encoder is trained on
# prior-z context, and a posterior of 4 exploration trajectories locates the goal far better
# than one (measured in docs/pearl.md).
defaults:
  - override /task: point_goal

task:
  num_train_tasks: 80
  num_test_tasks: 20
algo:
  hidden_sizes: [128, 128]
  discount: 0.9
  reward_scale: 10.0
  policy_lr: 1.0e-3
  qf_lr: 1.0e-3
  vf_lr: 1.0e-3
  context_lr: 1.0e-3
encoder:
  latent_dim: 5
  hidden_sizes: [128, 128]
  use_next_obs_in_context: true
  precision_rank: 5  # full-rank factor precisions (docs/pearl.md, "Encoder precision")
logger:
  mode: disabled
  video: false
train:
  num_iterations: 80
  num_initial_steps: 100
  num_tasks_sample: 5
  num_steps_prior: 100
  num_steps_posterior: 0
  num_extra_rl_steps_posterior: 100
  num_train_steps_per_itr: 300
  meta_batch: 8
  batch_size: 128
  embedding_batch_size: 64
  eval_every: 10
  num_eval_train_tasks: 5
  num_eval_test_tasks: 10
  num_exp_traj_eval: 1
  num_eval_episodes: 3
  checkpoint_every: 10
  replay_buffer_size: 20000
meta_test:
  num_tasks: 20
  num_episodes: 8
  num_exp_traj_eval: 4
