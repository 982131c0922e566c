model:
  canonical_frame: false
preset: small
sampler:
  keep_fraction: 0.5
  refine_steps: 0
train:
  ema_decay: 0.999
  kl_weight: 0.0003
  lr_decay_steps: 4000
