# @package _global_
# The cheap validation of the meta-RL stack (docs/pearl.md, "Validation"): PEARL's point robot
# with a CPU budget of minutes. Compare algorithms with the same budget and evaluation:
#   pearl-fluid-train -m experiment=point_goal algo=pearl,sac,sac_oracle
# Where it departs from oyster's point-robot settings, and why (each measured in docs/pearl.md):
# - 128 x 2 networks and encoder, meta-batch 8 x 128: tens of times cheaper per update than
#   oyster's 300 x 3 / 200 x 3 at 16 x 256, which a CPU budget of minutes needs;
# - learning rate 1e-3 everywhere (oyster: 3e-4) and discount 0.9 for the 20-step horizon;
# - reward scale 10 (oyster: 100, which made the diagonal posterior's KL explode here);
# - next observations in the context, 100 initial steps per task, 80 iterations;
# - full-rank precisions in the encoder's factors (encoder.precision_rank = latent_dim): one
#   transition constrains the goal along a line, which diagonal factors cannot express;
# - the meta-test's first 4 of 8 trajectories each with a fresh z ~ prior
#   (meta_test.num_exp_traj_eval; oyster uses 5 on its sparse point robot): the encoder is
#   trained on prior-z context, and several exploration trajectories locate the goal.
# Kept from oyster: 80 training tasks, the KL weight 0.1 and the Gaussian encoder (its prior
# samples are the exploration; a deterministic encoder's prior z = 0 explores nothing).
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
