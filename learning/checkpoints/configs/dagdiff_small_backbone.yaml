# The small preset's backbone stage (no FC loss: fc_stage after), decay over the run's 10,000 steps.
preset: small
train:
  lr_decay_steps: 10000
