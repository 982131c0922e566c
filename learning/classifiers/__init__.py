"""The stability classifiers of dual-arm pairs (thesis 4.4): Dual-PointNetGPD, CGDF-Classifier."""
