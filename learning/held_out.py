"""The learners' side of the held-out experiments: sampling files, regions, budgets, Chamfer.

``drake_grasp.evaluation.held_out`` evaluates and pools grasp files of the held-out objects
with no learner in sight; this module makes the learners' files and the numbers only a
checkpoint can give:

* ``held_out_regions``: an object's two target regions, its two extremes on the cloud the model
  sees (the first two farthest-point samples, each grown to ``sampler.part_points`` nearest
  cloud points); fixed by the object and the seed, never chosen by looking at results;
* ``write_generated`` (the single-arm learners' methods), ``write_dagdiff``: a method's file of
  an object, sampled again only when the file was sampled from other checkpoint bytes (seconds;
  its evaluation is read back when the poses come out the same, ``evaluation.held_out``);
* ``checkpoint_digest``: what a checkpoint's samples and surfaces depend on (its learner, model
  version, config, gripper and weights), not its file's bytes: the shipped checkpoints were
  re-saved as plain data in issue 24, every tensor kept bit for bit and every byte changed;
* ``evaluation_of``: a method's evaluation of an object, cached, TG against the regions the
  method targets;
* ``chamfer_record``: Table 3.2's Chamfer distance of the SDF head's surface, cached under the
  checkpoint's digest;
* ``budget_line``, ``classifier_budget_line``: a checkpoint's training budget for a caption.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from pathlib import Path

import h5py
import numpy as np

from drake_grasp.evaluation.cache_keys import cached_record, file_digest, value_digest
from drake_grasp.evaluation.held_out import evaluation_key, evaluation_record

__all__ = [
    "PAIR_METHODS",
    "SINGLE_METHODS",
    "CHAMFER_VERSION",
    "MODEL_FIELDS",
    "budget_line",
    "chamfer_key",
    "chamfer_record",
    "checkpoint_digest",
    "classifier_budget_line",
    "evaluation_of",
    "generated_by",
    "held_out_regions",
    "record_digest",
    "write_dagdiff",
    "write_generated",
]

# The single-arm learners' methods: learner and what is sampled (pairs by the farthest-region
# rule, pairs on one target region per arm, single grasps with and without part guidance).
# "_checked": the same request through ``generate``'s Drake check (``learning.generation.
# checked``: oversampled, centred on their contacts, the singles the scene's query calls
# closing and clear kept); the others write the learner's samples as they are.
PAIR_METHODS = {
    f"{learner}_{pairing}{suffix}": (learner, what + checked)
    for learner in ("vcgs", "se3dif", "cgdf")
    for pairing, what in (("farthest", "pairs"), ("regions", "region pairs"))
    for suffix, checked in (("", ""), ("_checked", ", checked"))
}
SINGLE_METHODS = {"cgdf_guided": ("cgdf", "region singles"), "cgdf_unguided": ("cgdf", "singles")}
# Version of the Chamfer records' keys; bumped when the reconstruction, its metric or the key
# changes (2: the checkpoint by ``checkpoint_digest``, no longer by its file's sha256).
CHAMFER_VERSION = 2
# The fields of a checkpoint record, beside its weights ("model"), that sampling and the SDF
# surface read: which learner, its model version and config, the gripper(s) it was trained for.
# Training's bookkeeping (losses, times, machine, command, the torch that pickled it) is not
# read, and re-saving a checkpoint (issue 24: plain data) changes the file's bytes, not these.
MODEL_FIELDS = ("learner", "model_version", "config", "gripper", "grippers")


def _plain(value):
    """Tensors as numpy arrays, recursively (an old record holds numpy where a plain-data one
    holds tensors: the same values digest the same)."""
    import torch

    if isinstance(value, torch.Tensor):
        return value.detach().cpu().numpy()
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def record_digest(record: Mapping) -> str:
    """sha256 (hex) of what a checkpoint record's model computes from: ``MODEL_FIELDS`` and
    every weight it generates with (``model_weights``: name, dtype, shape and bytes, in name
    order).

    Args:
        record: a checkpoint's record, as ``learning.training.checkpoints.read_checkpoint``
            reads it (or, for a trusted file of the older format, ``torch.load``).
    """
    import torch

    from learning.training.checkpoints import model_weights

    weights = model_weights(record)
    digest = hashlib.sha256(value_digest(_plain({f: record.get(f) for f in MODEL_FIELDS})).encode())
    for name in sorted(weights):
        tensor = weights[name].detach().cpu().contiguous()
        digest.update(f"{name}={tensor.dtype}{tuple(tensor.shape)};".encode())
        digest.update(tensor.reshape(-1).view(torch.uint8).numpy().tobytes())
    return digest.hexdigest()


def checkpoint_digest(ckpt: str | os.PathLike) -> str:
    """``record_digest`` of a checkpoint file (read as plain data, checked to be ours)."""
    from learning.training.checkpoints import read_checkpoint

    return record_digest(read_checkpoint(ckpt))


def held_out_regions(data, config, seed: int) -> list[np.ndarray]:
    """The two target regions of a held-out object, (part_points, 3) each, m in W.

    Args:
        data: the object's data set file (``GraspDataset``: category and seed).
        config: the CGDF checkpoint's config (its cloud size and ``sampler.part_points``).
        seed: the seed ``generate`` draws the cloud with, so the regions are on its cloud.
    """
    from drake_grasp.objects import load_object
    from learning.generation.objects import farthest_point_sampling, object_cloud
    from learning.generation.regions import TargetRegion

    obj = load_object(data.category, seed=data.object_seed)
    cloud = object_cloud(obj, config.data.num_points, seed)
    first, second = farthest_point_sampling(cloud, 2)
    part = config.sampler.part_points
    return [TargetRegion(centre=cloud[i]).part(cloud, part) for i in (first, second)]


def generated_by(path: Path, ckpt: Path) -> bool:
    """Whether a generated-grasps file exists and was sampled from this checkpoint's bytes and,
    if checked, by today's check (a file left by an earlier checkpoint or an earlier check,
    such as one before centring, is sampled again, not evaluated)."""
    from learning.generation.checked import check_settings

    if not path.exists():
        return False
    with h5py.File(path, "r") as f:
        config = json.loads(f["meta/config"][()])
    if config.get("checkpoint_sha256") != file_digest(ckpt):
        return False
    if not config.get("checked"):
        return True
    stored = config.get("check", {})
    return all(stored.get(key) == value for key, value in check_settings().items())


def write_generated(
    data,
    folder: Path,
    regions: list[np.ndarray] | None,
    *,
    checkpoints: Mapping[str, Path],
    methods: set[str],
    pairs: int,
    singles: int,
    seed: int,
) -> dict[str, Path]:
    """The single-arm learners' files of one held-out object, ``folder/METHOD/<file name>``.

    Args:
        data: the object's data set file (``GraspDataset``).
        folder: files root.
        regions: its two target regions (``held_out_regions``); None: the methods that need
            none only.
        checkpoints: learner -> checkpoint; a method whose learner is absent is skipped.
        methods: the methods wanted (of ``PAIR_METHODS`` and ``SINGLE_METHODS``).
        pairs: pairs per pair method. singles: grasps per single method.
        seed: the sampling seed.

    Returns:
        method -> its file.
    """
    from learning.generation.regions import TargetRegion
    from learning.registry import learner_spec

    options = {"pairs": {"n": pairs, "pairs": True}, "singles": {"n": singles}}
    if regions is not None:
        targets = [TargetRegion(points=points) for points in regions]
        options["region pairs"] = {"n": pairs, "pairs": True, "target_region": targets}
        options["region singles"] = {"n": singles, "target_region": targets[0]}
    for what in list(options):
        options[what] = options[what] | {"raw": True}
        options[f"{what}, checked"] = options[what] | {"raw": False}
    out = {}
    for method, (learner, what) in (PAIR_METHODS | SINGLE_METHODS).items():
        if method not in methods or learner not in checkpoints:
            continue
        if what not in options:
            raise ValueError(f"method {method} samples on target regions; none were given")
        path = folder / method / Path(data.path).name
        if not generated_by(path, checkpoints[learner]):
            learner_spec(learner).generate(
                checkpoints[learner],
                object=data.category,
                object_seed=data.object_seed,
                seed=seed,
                out=path,
                **options[what],
            )
        out[method] = path
    return out


def write_dagdiff(
    data, path: Path, ckpt: Path, *, pairs: int, seed: int, options: Mapping | None = None
) -> Path:
    """DAGDiff's pairs of a held-out object at ``path`` (kept when sampled from ``ckpt``).

    ``options``: of DAGDiff's generation (``learner_spec("dagdiff").generate``:
    ``fc_guidance``, ``collision_guidance``; ``raw``: False for the pairs checked by Drake,
    default True).
    """
    from learning.registry import learner_spec

    if not generated_by(path, ckpt):
        learner_spec("dagdiff").generate(
            ckpt,
            n=pairs,
            object=data.category,
            object_seed=data.object_seed,
            seed=seed,
            out=path,
            **({"raw": True} | dict(options or {})),
        )
    return path


def evaluation_of(
    method: str,
    grasp_file: Path,
    regions: list[np.ndarray],
    cache: Path,
    *,
    seed: int,
    pool,
    workers: int,
) -> dict:
    """One method's evaluation of one object (``cache/METHOD/<file stem>.json``): TG against
    the first region for the single-grasp methods (they target it alone), both for pairs."""
    tg_regions = [regions[0]] if method in SINGLE_METHODS else regions
    return evaluation_record(
        method,
        grasp_file,
        cache / method / f"{grasp_file.stem}.json",
        evaluation_key(grasp_file, tg_regions, seed=seed),
        target_regions=tg_regions,
        seed=seed,
        workers=workers,
        executor=pool,
    )


def chamfer_key(ckpt: Path, *, seed: int) -> dict:
    """The key of a Chamfer record: the checkpoint's weights and config
    (``checkpoint_digest``) and the seed of its cloud; the object is the record's file name."""
    return {"version": CHAMFER_VERSION, "checkpoint": checkpoint_digest(ckpt), "seed": seed}


def chamfer_record(method: str, ckpt: Path, data, cache: Path, *, seed: int) -> dict:
    """Table 3.2's first row for one object (cached in ``cache/METHOD/<stem>.json``): the
    Chamfer distance of the checkpoint's SDF surface to the mesh, m (None: no surface)."""
    from learning.cgdf.reconstruction import reconstruction_chamfer

    stem = Path(data.path).stem
    key = chamfer_key(ckpt, seed=seed)

    def compute() -> dict:
        record = {"key": key, "object": stem, "method": method}
        try:
            result = reconstruction_chamfer(
                ckpt, object=data.category, object_seed=data.object_seed, seed=seed
            )
            record["chamfer_m"] = float(result.chamfer)
        except ValueError as error:  # no zero level set: the model predicts no surface at all
            record["chamfer_m"] = None
            record["error"] = str(error)
        return record

    return cached_record(cache / method / f"{stem}.json", key, compute)


def _trained(spec, config, record: Mapping) -> str:
    """ "8000 steps of 2 objects x 32 grasps, 30.6 min on MACHINE, data set hash H (N files)"."""
    minutes = float(record.get("train_seconds", float("nan"))) / 60
    return (
        f"{int(record['step'])} steps of {spec.describe_batch(config)}, {minutes:.1f} min on "
        f"{record.get('machine', '?')}, data set hash {record['dataset_hash'][:12]} "
        f"({len(record['dataset_files'])} files)"
    )


def budget_line(ckpt: Path) -> str:
    """The training budget of a generative learner's checkpoint, for a page's caption."""
    import learning
    from learning.registry import learner_spec
    from learning.training.loop import checkpoint_learner

    _, config, record = learning.load_checkpoint(ckpt)
    spec = learner_spec(checkpoint_learner(record))
    line = (
        f"{spec.display_name} `{config.preset}` checkpoint `{ckpt.name}` "
        f"(sha256 {file_digest(ckpt)[:12]}): {_trained(spec, config, record)}"
    )
    backbone = record.get("backbone_record") or {}
    if getattr(config, "stage", "backbone") != "backbone" and "step" in backbone:
        # A head stage's own steps are the small part of its budget.
        minutes = float(backbone.get("train_seconds", float("nan"))) / 60
        line += (
            f"; its {config.stage} stage on a frozen backbone of {int(backbone['step'])} steps, "
            f"{minutes:.1f} min"
        )
    return line


def classifier_budget_line(ckpt: Path, shown: str | os.PathLike) -> str:
    """The training budget of a stability classifier's checkpoint (``shown``: its path as the
    page gives it), with its loss and batch accuracy over the last 10 % of steps."""
    import learning
    from learning.registry import learner_spec

    _, config, record = learning.load_checkpoint(ckpt)
    losses = np.asarray(record["losses"], float)
    tail = losses[-max(1, len(losses) // 10) :].mean(0) if len(losses) else [np.nan, np.nan]
    backbone = ""
    if record.get("learner") == "cgdf-classifier":
        backbone = f", frozen backbone `{config.backbone}`"
    return (
        f"`{shown}` ({record['learner']}, labels {config.labels}, `{config.preset}`): "
        f"{_trained(learner_spec(record['learner']), config, record)}{backbone}; last 10% of "
        f"steps: BCE {tail[0]:.3f}, batch accuracy {tail[1]:.3f}"
    )
