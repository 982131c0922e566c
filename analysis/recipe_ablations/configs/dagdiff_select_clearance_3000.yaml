# The released values of the fields the small preset has changed since are stated, so that
# this file means what it meant when its row was measured.
preset: small
fc_head: false
fc_stage: joint
model:
  pair_energy: sum
  time_input: log_std
diffusion:
  parametrisation: noise
sampler:
  energy_quantile: 0.25
  rotation_update: chart
  select_clearance: 0.005
train:
  denoise_pairs_per_object: 64
  lr: 0.0005
  pairs_per_object: 64
  ema_decay: 0.999
  lr_decay_steps: 2600
