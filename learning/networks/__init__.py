"""Network blocks the learners share: the point-cloud encoders and the descriptor head."""
