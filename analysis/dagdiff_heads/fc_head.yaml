preset: small
fc_stage: after
stage: fc
train: {lr: 1.0e-3}
backbone: learning/checkpoints/dagdiff_small.pt
