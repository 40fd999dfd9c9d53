# Conv auto-encoder of the velocity field, trained on the initial collection, then frozen.
enabled: true
mode: conv
