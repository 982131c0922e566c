"""Torch learners trained on drake-grasp's labels: SE(3) diffusion, CGDF and SE(3)-DiF (ch. 3).

Their samples go back through ``drake_grasp``'s evaluator. The package's split follows
grasp_diffusion's: ``data`` (learning data set over data set folders), ``se3`` (exp/log, the
diffusion coordinates), ``encoders`` (VN-PointNet, tri-planes, U-Net), ``models`` (CGDF),
``losses``, ``samplers`` (Langevin, part guidance, pairs), ``trainer`` and ``generation``;
``configs`` holds the ``tiny``/``small``/``paper`` presets; ``reconstruction`` scores the SDF
head (Chamfer distance of its zero level set to the true mesh). SE(3)-DiF is CGDF's model with
the global encoder (``learner="se3dif"``). Python API::

    import learning
    result = learning.train("dataset/", out="runs/cgdf", config="small", minutes=30)
    learning.generate(result.checkpoint, object="bucket", n=64, out="g.h5")
    baseline = learning.train("dataset/", out="runs/se3dif", learner="se3dif", config="small")
    learning.generate(baseline.checkpoint, learner="se3dif", object="bucket", n=64)
"""

from learning.configs import LEARNER_ENCODERS, CGDFConfig, load_config, preset_config
from learning.dagdiff_generation import generate as generate_dagdiff
from learning.generation import GenerationResult, generate
from learning.ranking import rank_folder
from learning.trainer import TrainResult, load_checkpoint, train
from learning.vcgs_generation import generate as generate_vcgs

__all__ = [
    "CGDFConfig",
    "LEARNER_ENCODERS",
    "GenerationResult",
    "TrainResult",
    "generate",
    "generate_dagdiff",
    "generate_vcgs",
    "load_checkpoint",
    "load_config",
    "preset_config",
    "rank_folder",
    "train",
]
