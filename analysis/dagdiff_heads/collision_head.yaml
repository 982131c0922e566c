preset: small
stage: collision
backbone: learning/checkpoints/dagdiff_small.pt
train: {lr: 1.0e-3}
