# @package _global_
# Display preset: BallLift on a finer solver and a larger frame, for watching it (play,
# videos, demos), not for training (policies are trained at the CPU default n_grid 48):
#   pearl-fluid-play experiment=display
#   pearl-fluid-render experiment=display render.controller=pd
# n_grid 96 halves the cell and the particle spacing, so the jet is eight particles wide
# instead of four; it costs about 4x the particles and 2x the substeps per control step.
# Rates on the 2-core CPU (experiments/bench_display.py, docs/envs.md "Rendering, video,
# human play"): the play loop runs slower than real time here, which a person can still steer.
defaults:
  - oyster  # pearl-fluid-train experiment=display trains at oyster's sizes
  - override /task: ball_lift

sim:
  solver:
    n_grid: 96
    max_particles: 8192  # about 4,000 in flight at n_grid 96 (4,096 is the n_grid 48 pool)
task:
  params:
    render_width: 640
