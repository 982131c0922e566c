# The small preset as it is: the recipe that passes the fit gate (analysis/recipe_ablations,
# vcgs_canonical_frame_refined_80_eighth): the cloud's own frame about z, 80 refinement steps up
# the evaluator's logit, the best eighth kept. No learning-rate decay, as on the gate.
preset: small
