"""Torch learners trained on drake-grasp's labels; their samples go back through its evaluator.

Six learners, each one ``LearnerSpec`` of ``learning.registry`` (the only list of their names):

* ``cgdf``: Constrained Grasp Diffusion Fields (thesis chapter 3), an SE(3) diffusion energy
  over single grasps from tri-plane features, with part guidance on a target region;
* ``se3dif``: SE(3)-DiF, CGDF's model with one global shape code (the "w/o conv" ablation);
* ``vcgs``: VCGS, a region-conditioned VAE of grasps with its evaluator (chapter 3's baseline);
* ``dagdiff``: DAGDiff (chapter 5), a diffusion energy over dual-arm pairs with force-closure
  and collision guidance, trained in stages;
* ``pointnetgpd`` and ``cgdf-classifier``: the stability classifiers of dual-arm pairs
  (chapter 4.4), trained on our labels or DA2's, ranking candidate pairs.

The folders follow the pipeline: ``training`` (the one loop, checkpoints, config loading,
threads), ``data`` (per-object data, labelled pairs, the draw's transform), ``networks``
(encoders, the descriptor head), ``diffusion`` (SE(3) coordinates, the noise schedule, the
denoising loss, Langevin sampling: diffusers' scheduler-and-pipeline split), ``generation``
(the object and its cloud, input checks, regions, chunks, pairing, the output file, ranking),
then one folder per learner with the same files: ``config``, ``model``, ``spec`` (its
``LearnerSpec``), ``generate`` and ``sampler`` where it has them; ``checkpoints`` holds the
shipped ``small`` checkpoints. Python API (imported on first use)::

    import learning
    result = learning.train("dataset/", out="runs/cgdf", config="small", minutes=30)
    learning.generate(result.checkpoint, object="bucket", n=64, out="g.h5")
    baseline = learning.train("dataset/", out="runs/se3dif", learner="se3dif", config="small")
    learning.generate(baseline.checkpoint, learner="se3dif", object="bucket", n=64)
"""

from __future__ import annotations

import importlib

# Public name -> "module:attribute", imported on first use: ``import learning`` stays cheap (the
# command line asks the registry for names before torch is needed).
_API = {
    "CGDFConfig": "learning.cgdf.config:CGDFConfig",
    "LEARNER_ENCODERS": "learning.cgdf.config:LEARNER_ENCODERS",
    "load_config": "learning.cgdf.config:load_config",
    "preset_config": "learning.cgdf.config:preset_config",
    "generate": "learning.cgdf.generate:generate",
    "generate_vcgs": "learning.vcgs.generate:generate",
    "generate_dagdiff": "learning.dagdiff.generate:generate",
    "GenerationResult": "learning.generation.output:GenerationResult",
    "rank_folder": "learning.generation.ranking:rank_folder",
    "TrainResult": "learning.training.loop:TrainResult",
    "load_checkpoint": "learning.training.loop:load_checkpoint",
    "train": "learning.training.loop:train",
}

__all__ = sorted(_API)


def __getattr__(name: str):
    if name not in _API:
        raise AttributeError(f"module 'learning' has no attribute {name!r}")
    module, attribute = _API[name].split(":")
    value = getattr(importlib.import_module(module), attribute)
    globals()[name] = value
    return value
