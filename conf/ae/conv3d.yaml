# Conv auto-encoder of a 3D velocity field (C, D, H, W), e.g. 4 x 16^3 (vx, vy, vz, mass).
# mode=conv follows the field's rank, so this is ae=conv with a code sized for 16^3 fields:
# Conv3d stages 16 @ 8^3, 32 @ 4^3 (base_channels 16, a 2048-number bottleneck) to 32 numbers.
# Raise ae.base_channels for a wider model (32: about twice the training time on a CPU).
enabled: true
mode: conv
latent_dim: 32
