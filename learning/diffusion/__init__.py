"""SE(3) diffusion: coordinates (``se3``), noise schedule (``schedule``), denoising loss
(``losses``) and annealed Langevin sampling (``langevin``)."""
