model:
  canonical_frame: true
preset: small
sampler:
  keep_fraction: 0.25
  refine_steps: 40
