# The released values of the fields the small preset has changed since are stated, so that
# this file means what it meant when its row was measured.
preset: small
fc_stage: joint
model:
  time_input: log_std
  pair_energy: joint
diffusion:
  parametrisation: noise
sampler:
  energy_quantile: 0.25
  rotation_update: chart
  select_clearance: null
train:
  lr: 0.0005
  pairs_per_object: 64
  ema_decay: 0.999
  lr_decay_steps: 1400
  denoise_pairs_per_object: 0
