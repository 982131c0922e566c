"""The learning data sets: per-object grasps and SDF points, labelled pairs, the draw's move."""
