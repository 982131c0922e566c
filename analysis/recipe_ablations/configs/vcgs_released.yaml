# The released recipe at the small sizes: the small preset before 2026-12-25.
model:
  canonical_frame: false
preset: small
sampler:
  keep_fraction: 0.5
  refine_steps: 0
