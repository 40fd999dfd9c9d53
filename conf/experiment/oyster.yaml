# @package _global_
# oyster-scale networks and schedule (PEARL's reference code), for any task family:
#   pearl-fluid-train experiment=oyster task=<family>
# 300 x 3 policy / Q / V networks and a 200 x 3 encoder, meta-batch 16 tasks x 256
# transitions, 2000 initial steps per training task, 400 prior-z and 600 posterior-z steps per
# refreshed task, 1000 gradient steps per iteration, 200 iterations, a replay buffer of 1e6
# transitions per task. A gradient step costs tens of times one at the schema's default sizes
# (128 x 2 networks, 8 x 128 batches), so on a CPU a run takes hours: this is PEARL's
# published scale, for a GPU or a family that needs the capacity. Everything else keeps the
# schema's defaults (docs/config.md, "Defaults and presets").
algo:
  hidden_sizes: [300, 300, 300]
encoder:
  hidden_sizes: [200, 200, 200]
train:
  num_iterations: 200
  num_initial_steps: 2000
  num_steps_prior: 400
  num_extra_rl_steps_posterior: 600
  num_train_steps_per_itr: 1000
  meta_batch: 16
  batch_size: 256
  replay_buffer_size: 1000000
