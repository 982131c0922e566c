preset: small
diffusion:
  parametrisation: noise
model:
  pair_energy: sum
  time_input: log_std
sampler:
  energy_quantile: 0.25
  rotation_update: chart
train:
  denoise_pairs_per_object: 64
  lr: 5.0e-4
  pairs_per_object: 64
  ema_decay: 0.999
  lr_decay_steps: 2600
fc_head: false
