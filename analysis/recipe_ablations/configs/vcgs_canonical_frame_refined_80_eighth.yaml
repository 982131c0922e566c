model:
  canonical_frame: true
preset: small
sampler:
  keep_fraction: 0.125
  refine_steps: 80
