"""CGDF (thesis chapter 3) and SE(3)-DiF, CGDF's model with the global encoder."""
