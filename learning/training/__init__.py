"""The one training loop of every learner, its checkpoints, config loading and torch threads."""
