# The small preset's FC stage (--stage fc --backbone CKPT) on the frozen backbone, 2,000 steps
# with the decay over them (analysis/recipe_ablations, dagdiff_fc_after).
preset: small
train:
  lr_decay_steps: 2000
