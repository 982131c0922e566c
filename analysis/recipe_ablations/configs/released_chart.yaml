preset: small
sampler:
  rotation_update: chart
