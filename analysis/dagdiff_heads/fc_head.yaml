# The released values of the fields the small preset has changed since are stated, so that
# this file means what it meant when its row was measured.
preset: small
stage: fc
backbone: learning/checkpoints/dagdiff_small.pt
fc_stage: after
model:
  pair_energy: joint
  time_input: t
diffusion:
  parametrisation: score
sampler:
  energy_quantile: 1.0
  rotation_update: left
  select_clearance: null
train:
  lr: 0.001
  pairs_per_object: 32
  denoise_pairs_per_object: 0
  lr_decay_steps: 0
  ema_decay: 0.0
