data:
  grasps_per_object: 128
diffusion:
  parametrisation: noise
model:
  code_frame: true
  query_frequencies: 8
  time_input: log_std
preset: small
sampler:
  energy_quantile: 0.25
  rotation_update: chart
train:
  ema_decay: 0.999
  lr_decay_steps: 5400
