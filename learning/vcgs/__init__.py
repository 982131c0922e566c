"""VCGS (Lundell et al., IROS 2023): a region-conditioned VAE of grasps, chapter 3's baseline."""
