# The small preset (the recipe that passes the fit gate) with its cosine decay over the run's
# 12,000 steps on the 120 training objects (the preset's 2,400 was fitted to 3,000 steps on 4).
preset: small
train:
  lr_decay_steps: 12000
