"""DAGDiff (thesis chapter 5): dual-arm pairs sampled directly, with FC and collision guidance."""
