# Ablation: no auto-encoder; the velocity field (per-channel scaled by its std over the initial
# collection) average-pooled to a pool_shape grid and flattened (3 x 4 x 4 = 48 numbers).
enabled: true
mode: pool
pool_shape: [4, 4]
