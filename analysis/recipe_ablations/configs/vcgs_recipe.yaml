preset: small
train:
  kl_weight: 3.0e-4
  lr_decay_steps: 4000
  ema_decay: 0.999
