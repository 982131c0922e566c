# The small preset (CGDF's recipe with the global encoder) with the query points' positional
# encoding, the best SE(3)-DiF measured on the fit gate (analysis/recipe_ablations,
# se3dif_recipe_fourier_long: 53 / 49 / 50 % closing-and-clear singles against the preset's
# 2-4 %; it still fails the gate), and its cosine decay over the run's 6,000 steps.
preset: small
model:
  query_frequencies: 8
train:
  lr_decay_steps: 6000
