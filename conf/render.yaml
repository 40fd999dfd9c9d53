# Primary config of pearl-fluid-render: the main config with the fluid task as the default task
# (its controllers and the tube only exist there); task=... still picks any other family.
defaults:
  - config
  - override task: ball_lift
  - _self_
