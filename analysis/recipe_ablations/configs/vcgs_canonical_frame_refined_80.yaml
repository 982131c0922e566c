model:
  canonical_frame: true
preset: small
sampler:
  keep_fraction: 0.5
  refine_steps: 80
