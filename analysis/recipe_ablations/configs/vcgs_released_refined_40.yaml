model:
  canonical_frame: false
preset: small
sampler:
  keep_fraction: 0.5
  refine_steps: 40
