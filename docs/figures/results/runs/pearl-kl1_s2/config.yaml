seed: 2
device: cpu
run_dir: runs/ball_lift_cpu_pearl_fix_kl1_s2
checkpoint: null
sim:
  arch: cpu
  cpu_max_num_threads: 1
  default_fp: f32
  debug: false
  solver: {}
task:
  name: ball_lift
  _target_: null
  params: {}
  num_train_tasks: 16
  num_test_tasks: 8
  train_seed: 0
  test_seed: 1000
  max_episode_steps: 250
  requires_sim: true
algo:
  name: pearl
  use_context: true
  oracle: false
  hidden_sizes:
  - 128
  - 128
  discount: 0.99
  tau: 0.005
  policy_lr: 0.0003
  qf_lr: 0.0003
  vf_lr: 0.0003
  context_lr: 0.0003
  reward_scale: 5.0
  kl_lambda: 1.0
  sac_variant: v_target
  policy_mean_reg: 0.001
  policy_std_reg: 0.001
  policy_pre_activation_reg: 0.0
  alpha_lr: 0.0003
  init_alpha: 1.0
  target_entropy: null
  matmul_dtype: float32
encoder:
  latent_dim: 5
  hidden_sizes:
  - 128
  - 128
  use_information_bottleneck: true
  use_next_obs_in_context: true
  precision_rank: 0
ae:
  enabled: true
  mode: conv
  pool_shape:
  - 4
  - 4
  latent_dim: 16
  max_fields: 4096
  epochs: 20
  batch_size: 64
  lr: 0.001
  val_fraction: 0.1
logger:
  mode: offline
  project: pearl-fluid
  entity: null
  group: null
  tags: []
  progress: false
  plots: true
  video: true
  video_fps: 25
train:
  num_iterations: 25
  num_initial_steps: 250
  num_tasks_sample: 4
  num_steps_prior: 250
  num_steps_posterior: 0
  num_extra_rl_steps_posterior: 250
  num_train_steps_per_itr: 500
  meta_batch: 8
  batch_size: 128
  embedding_batch_size: 64
  update_post_train: 1
  posterior_from_start: true
  replay_buffer_size: 10000
  num_envs: null
  eval_every: 5
  num_eval_train_tasks: 2
  num_eval_test_tasks: 4
  num_exp_traj_eval: 1
  num_eval_episodes: 2
  checkpoint_every: 5
  resume: null
  torch_threads: 1
meta_test:
  split: test
  num_tasks: 8
  num_episodes: 3
  num_exp_traj_eval: null
  deterministic: true
  seed: null
  task_params: {}
render:
  controller: null
  split: test
  task_index: 0
  num_episodes: 1
  max_steps: null
play: {}
