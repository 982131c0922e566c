# The released recipe at the small sizes, sampled with the chart rotation update.
preset: small
data:
  grasps_per_object: 32
diffusion:
  parametrisation: score
model:
  time_input: t
sampler:
  energy_quantile: 1.0
  rotation_update: chart
train:
  lr_decay_steps: 0
  ema_decay: 0.0
