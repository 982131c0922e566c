"""The fit gate: does a generative learner fit the objects it was trained on? (issue 25, item 1)

A learner is worth measuring on held-out objects only once it fits its own training objects
(docs/design.md, "Learning conventions"). The gate measures, for each checkpoint of a run:

* the learner's own output on a few training objects: its sampler exactly as ``generate`` runs
  it (energy-based selection included where the config has it; no Drake check in the loop),
  scored by the object's geometry with the scene's exact query (``GraspScene.contacts``). A
  single grasp counts when its gripper closes on the object (``Contacts.found``) and its open
  gripper is clear of it (not ``Contacts.object_collision``). A dual-arm learner's pairs are
  scored as pairs (pair GCR: either gripper hits the object, or the two hit each other, as
  ``drake_grasp.evaluation.metrics`` counts GCR) and as the singles they hold;
* the denoising loss on the training data in bands of the diffusion time t, beside the loss of a
  model whose score is zero, on the same batches and the same t. The zero-score loss is exact:
  the loss is L1(dE/dx~, z / std(t)) (``learning.diffusion.losses``), so a zero gradient costs
  mean |z| / std(t). A ratio near 1 in a band says the model has learnt nothing of the score
  there; the sampler's last phase (t = 1e-3) is the band that decides where samples end.

The verdict: every one of the run's last ``window`` checkpoints (by training time) reaches
``min_share`` closing-and-clear singles (dual-arm: at most ``max_pair_gcr`` pair GCR): a gate
held by one lucky checkpoint is not held. Beside it, the same counts over each object's
lowest-energy quarter of samples say what ranking by the learner's own energy would give (not
part of the verdict: ``generate`` does not rank so). The training loop keeps one checkpoint per
run folder; ``train_snapshots`` trains a run in stages and keeps one per stage for the gate.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

import drake_grasp
from drake_grasp.evaluation.sources import load_source
from learning.diffusion.schedule import noise_std
from learning.registry import learner_spec
from learning.training.checkpoints import read_checkpoint
from learning.training.loop import load_checkpoint

MIN_SHARE = 0.80  # closing-and-clear singles a single-arm learner must reach (issue 25)
MAX_PAIR_GCR = 0.10  # pair collision rate a dual-arm learner must stay under (issue 25)
WINDOW = 3  # checkpoints the verdict must hold over
# Bands of t (uniform within each): the first two split t < 0.01, where the sampler ends
# (FINAL_PHASE = 1e-3) and the target z / std(t) is largest; the schedule's t_min is 1e-5.
T_BANDS: tuple[tuple[float, float], ...] = ((1e-5, 1e-3), (1e-3, 1e-2), (1e-2, 1e-1), (1e-1, 1.0))


@dataclass(frozen=True)
class GateObject:
    """A training object of the gate set, as its data set file names it.

    Attributes:
        name: the build's object name (e.g. "bucket_s0"). category: library category.
        object_seed: library dimension seed. path: the data set file.
    """

    name: str
    category: str
    object_seed: int
    path: Path


@dataclass
class SampleScore:
    """One checkpoint's samples on one object, judged by the scene's exact query.

    Attributes:
        object: the object's name. singles: single grasps scored (a dual-arm learner: both
            grippers of every pair). closing_clear: those that close on the object with the
            open gripper clear of it.
        pairs: pairs scored (0 for a single-arm learner). pairs_colliding: pairs where either
            gripper hits the object or the two grippers hit each other (GCR's count).
        quarter_singles, quarter_closing_clear, quarter_pairs, quarter_pairs_colliding: the same
            counts over the quarter of the samples (pairs) of lowest energy (VCGS: of best
            evaluator score), a selection ``generate`` does not make: what ranking by the
            learner's own energy would give.
    """

    object: str
    singles: int
    closing_clear: int
    pairs: int = 0
    pairs_colliding: int = 0
    quarter_singles: int = 0
    quarter_closing_clear: int = 0
    quarter_pairs: int = 0
    quarter_pairs_colliding: int = 0


@dataclass
class LossBand:
    """The denoising loss in one band of t, against a zero score on the same batches and t.

    Attributes:
        t_low, t_high: the band (t uniform in it; the training draw's own t where t_low is None).
        model: the model's mean L1 denoising loss. zero: the zero-score loss, mean |z| / std(t).
        examples: grasps (or pairs) averaged over.
    """

    t_low: float | None
    t_high: float | None
    model: float
    zero: float
    examples: int

    @property
    def ratio(self) -> float:
        """model / zero: below 1 where the model has learnt some of the score."""
        return self.model / self.zero

    @property
    def label(self) -> str:
        return "training t" if self.t_low is None else f"{self.t_low:g} <= t < {self.t_high:g}"


@dataclass
class CheckpointFit:
    """The gate's measurements of one checkpoint.

    Attributes:
        checkpoint: its file. step: its step count (of its own stage). seconds: its training
            time, backbone stages included (``training_seconds``).
        scores: per object ``SampleScore``. bands: the ``LossBand`` rows (the training draw's t
            first), or None for a learner without a denoising loss (VCGS).
    """

    checkpoint: str
    step: int
    seconds: float
    scores: list[SampleScore]
    bands: list[LossBand] | None

    @property
    def singles(self) -> int:
        return sum(s.singles for s in self.scores)

    @property
    def closing_clear(self) -> int:
        return sum(s.closing_clear for s in self.scores)

    @property
    def share(self) -> float:
        """Closing-and-clear singles over all objects (NaN without any)."""
        return self.closing_clear / self.singles if self.singles else float("nan")

    @property
    def quarter_share(self) -> float:
        """Closing-and-clear singles of the lowest-energy quarters (NaN without any)."""
        total = sum(s.quarter_singles for s in self.scores)
        return sum(s.quarter_closing_clear for s in self.scores) / total if total else np.nan

    @property
    def pairs(self) -> int:
        return sum(s.pairs for s in self.scores)

    @property
    def pair_gcr(self) -> float:
        """Pair collision rate over all objects (NaN for a single-arm learner)."""
        return sum(s.pairs_colliding for s in self.scores) / self.pairs if self.pairs else np.nan


@dataclass
class FitGate:
    """A run's fit gate: its checkpoints' measurements and the verdict.

    Attributes:
        learner: the learner's name. kind: "single-arm" or "dual-arm".
        checkpoints: ``CheckpointFit`` rows, in training-time order.
        objects: the gate objects' names. samples_per_object: n asked of ``generate`` (pairs
            for a dual-arm learner). sample_seed: of the cloud draw and the sampler.
        min_share, max_pair_gcr, window: the thresholds and the checkpoints they must hold over.
    """

    learner: str
    kind: str
    checkpoints: list[CheckpointFit]
    objects: list[str]
    samples_per_object: int
    sample_seed: int
    min_share: float = MIN_SHARE
    max_pair_gcr: float = MAX_PAIR_GCR
    window: int = WINDOW

    def checkpoint_passes(self, fit: CheckpointFit) -> bool:
        """Whether one checkpoint meets the gate (dual-arm: pair GCR; else the singles' share)."""
        if self.kind == "dual-arm":
            return bool(fit.pair_gcr <= self.max_pair_gcr)
        return bool(fit.share >= self.min_share)

    @property
    def last(self) -> list[CheckpointFit]:
        """The last ``window`` checkpoints (fewer where the run has fewer)."""
        return self.checkpoints[-self.window :]

    @property
    def passed(self) -> bool:
        """Every one of the last ``window`` checkpoints meets the gate (over those there are)."""
        return bool(self.checkpoints) and all(self.checkpoint_passes(c) for c in self.last)

    def to_dict(self) -> dict:
        """A JSON-ready record (NaN stays NaN: write it with a strict encoder's care)."""
        record = dataclasses.asdict(self)
        record["passed"] = self.passed
        record["window_held"] = len(self.last)
        for row, fit in zip(record["checkpoints"], self.checkpoints, strict=True):
            row |= {
                "share": fit.share,
                "quarter_share": fit.quarter_share,
                "pair_gcr": fit.pair_gcr,
                "passes": self.checkpoint_passes(fit),
            }
            for band_row, band in zip(row["bands"] or [], fit.bands or [], strict=True):
                band_row["ratio"] = band.ratio
        return record


def gate_objects(data: str | os.PathLike | Sequence) -> list[GateObject]:
    """The library objects of a data set folder (or list of files), sorted by file name.

    Raises:
        ValueError: a file whose object is a mesh, not a library object (``generate`` is asked
            for it by name and dimension seed).
    """
    from learning.data.objects import data_files

    objects = []
    for path in data_files(list(data) if isinstance(data, list | tuple) else data):
        source = load_source(path)
        info = source.data.config.get("object", {})
        category = source.data.category
        if not category or category == "mesh" or "object_seed" not in info:
            raise ValueError(
                f"{path}: the fit gate samples library objects by name and seed; this file's "
                f"object is {source.object_source!r}"
            )
        objects.append(GateObject(source.name, category, int(info["object_seed"]), Path(path)))
    return objects


def training_seconds(record: dict) -> float:
    """A checkpoint's training time, s: its own and its backbones' (DAGDiff's head stages)."""
    seconds = float(record.get("train_seconds", 0.0))
    lineage = record.get("backbone_record")
    while lineage:
        seconds += float(lineage.get("train_seconds", 0.0))
        lineage = lineage.get("backbone_record")
    return seconds


def score_samples(
    learner: str,
    ckpt: str | os.PathLike,
    obj: GateObject,
    *,
    n: int,
    seed: int,
    device: str = "cpu",
) -> SampleScore:
    """Samples ``n`` grasps (pairs for a dual-arm learner) on ``obj`` as ``generate`` does and
    judges them with the scene's exact query.

    Args:
        learner: the learner's name. ckpt: its checkpoint. obj: a ``GateObject``.
        n: asked of ``generate``. seed: of the cloud draw and the sampler. device: torch's.
    """
    spec = learner_spec(learner)
    # raw: the learner's own output, not generation checked by Drake (the gate's question).
    result = spec.generate(
        ckpt,
        n=n,
        object=obj.category,
        object_seed=obj.object_seed,
        seed=seed,
        device=device,
        raw=True,
    )
    grasp_object = drake_grasp.load_object(obj.category, seed=obj.object_seed)
    if spec.kind == "dual-arm":
        grippers = tuple(drake_grasp.load_gripper(g) for g in result.grippers)
        scene = drake_grasp.GraspScene(grasp_object, grippers=grippers)
        contacts = scene.contacts(result.pairs)
        clear = contacts.found & ~contacts.object_collision  # (N, 2): each pair's two singles
        colliding = contacts.object_collision.any(axis=1) | contacts.gripper_collision
    else:
        gripper = drake_grasp.load_gripper(read_checkpoint(ckpt)["gripper"])
        scene = drake_grasp.GraspScene(grasp_object, grippers=(gripper, gripper))
        contacts = scene.single_contacts(result.singles, arm=0)
        clear = (contacts.found[:, 0] & ~contacts.object_collision[:, 0])[:, None]
        colliding = np.zeros(0, bool)
    quarter = lowest_quarter(result.energy)
    return SampleScore(
        obj.name,
        clear.size,
        int(clear.sum()),
        len(colliding),
        int(colliding.sum()),
        clear[quarter].size,
        int(clear[quarter].sum()),
        len(colliding[quarter]) if len(colliding) else 0,
        int(colliding[quarter].sum()) if len(colliding) else 0,
    )


def lowest_quarter(energy: np.ndarray) -> np.ndarray:
    """Indices of the ceil(M / 4) lowest of M energies (ties in sample order)."""
    energy = np.asarray(energy, float)
    return np.argsort(energy, kind="stable")[: -(-len(energy) // 4)]


def zero_score_loss(
    t: torch.Tensor, z: torch.Tensor, sigma: float, parametrisation: str = "score"
) -> torch.Tensor:
    """The denoising loss of a zero score: mean |0 - z / std(t)| (``denoising_loss``'s L1);
    under the "noise" parametrisation mean |0 - z|.

    Args:
        t: (...,) times. z: (..., *coordinates) the noise (CGDF (..., 6), DAGDiff (..., 2, 6)).
        sigma: the schedule's s (``DiffusionConfig.sigma``).
        parametrisation: ``DiffusionConfig.parametrisation``.
    """
    if parametrisation == "noise":
        return z.double().abs().mean()
    std = noise_std(t.double(), sigma).reshape(*t.shape, *[1] * (z.dim() - t.dim()))
    return (z.double().abs() / std).mean()


def _loss_config(config):
    """The config whose batches and losses hold the denoising term: a head stage's checkpoint
    (DAGDiff ``stage: collision``) holds the backbone it froze, whose stage draws the pairs."""
    if getattr(config, "stage", "backbone") != "backbone":
        return dataclasses.replace(config, stage="backbone", backbone="")
    return config


def denoising_bands(
    learner: str,
    ckpt: str | os.PathLike,
    data: str | os.PathLike | Sequence,
    *,
    bands: Sequence[tuple[float, float]] = T_BANDS,
    batches: int = 8,
    seed: int = 0,
    device: str = "cpu",
) -> list[LossBand] | None:
    """The per-t denoising loss of a checkpoint on its training data, against a zero score.

    Batch b is the training loop's own draw of step b (``LearnerSpec.draw_step`` with
    ``seed``; every object slot), so it holds the training data's grasps, clouds and noise z. The
    first row keeps the draw's t (the training loss); each band then replaces t by draws uniform
    in the band (same z), and the model and the zero score see the same t.

    Args:
        learner, ckpt: the learner and its checkpoint. data: the data set (folder or files).
        bands: (low, high) bands of t. batches: batches averaged per row. seed: of the draws.

    Returns:
        ``LossBand`` rows (training t first), or None where the learner has no denoising loss.
    """
    spec = learner_spec(learner)
    if "denoising" not in spec.loss_names:
        return None
    column = spec.loss_names.index("denoising")
    model, config, _ = load_checkpoint(ckpt, device=device, learner=learner)
    config = _loss_config(config)
    dataset = spec.make_dataset(data, config, split="train", seed=seed)
    slots = np.arange(config.train.objects_per_batch)
    rows = [(None, None)] + list(bands)
    model_sum, zero_sum, counts = np.zeros(len(rows)), np.zeros(len(rows)), np.zeros(len(rows))
    for b in range(batches):
        batch = {
            k: v.to(device) for k, v in spec.draw_step(dataset, config, seed, b, slots).items()
        }
        rng = np.random.default_rng([seed, b, len(rows)])
        for i, (low, high) in enumerate(rows):
            t = batch["t"]
            if low is not None:
                t = torch.as_tensor(rng.uniform(low, high, t.shape), dtype=t.dtype, device=t.device)
            losses = spec.step_losses(model, batch | {"t": t}, config)
            model_sum[i] += float(losses[column].detach())
            zero_sum[i] += float(
                zero_score_loss(
                    t, batch["z"], config.diffusion.sigma, config.diffusion.parametrisation
                )
            )
            counts[i] += t.numel()
    return [
        LossBand(low, high, model_sum[i] / batches, zero_sum[i] / batches, int(counts[i]))
        for i, (low, high) in enumerate(rows)
    ]


def measure_checkpoint(
    learner: str,
    ckpt: str | os.PathLike,
    objects: Sequence[GateObject],
    *,
    n: int,
    sample_seed: int = 0,
    loss_batches: int = 8,
    loss_seed: int = 0,
    device: str = "cpu",
) -> CheckpointFit:
    """One checkpoint's samples on every gate object and its per-t loss on their data."""
    record = read_checkpoint(ckpt)
    scores = [
        score_samples(learner, ckpt, obj, n=n, seed=sample_seed, device=device) for obj in objects
    ]
    bands = denoising_bands(
        learner,
        ckpt,
        [obj.path for obj in objects],
        batches=loss_batches,
        seed=loss_seed,
        device=device,
    )
    return CheckpointFit(str(ckpt), int(record["step"]), training_seconds(record), scores, bands)


def train_snapshots(
    data: str | os.PathLike | Sequence,
    out: str | os.PathLike,
    steps: Sequence[int],
    *,
    learner: str = "cgdf",
    config=None,
    seed: int = 0,
    threads: int | None = None,
) -> list[Path]:
    """Trains one run to each of ``steps`` in turn and keeps a copy of its checkpoint at each.

    The training loop keeps one ``checkpoint.pt`` per run folder, overwritten as it goes; the
    gate needs the run's last few. Resuming is exact on the CPU (``learning.training.loop``), so
    the snapshots are those of one uninterrupted run.

    Args:
        data: the data set (folder or files). out: the run folder; snapshots go to
            ``out/snapshots/step_K.pt``. steps: increasing total step counts.
        learner, config, seed, threads: as ``learning.training.loop.train`` (a fresh run:
            ``out`` must not hold one).

    Returns:
        The snapshot files, in step order.
    """
    import shutil

    from learning.training.loop import train

    snapshots = Path(out) / "snapshots"
    snapshots.mkdir(parents=True, exist_ok=True)
    paths = []
    for index, total in enumerate(steps):
        run = train(
            data,
            out=out,
            learner=learner,
            config=config,
            steps=total,
            seed=seed,
            resume=index > 0,
            threads=threads,
            progress=False,
        )
        paths.append(Path(shutil.copy(run.checkpoint, snapshots / f"step_{total}.pt")))
    return paths


def fit_gate(
    learner: str,
    checkpoints: Sequence[str | os.PathLike],
    objects: Sequence[GateObject],
    *,
    n: int = 64,
    sample_seed: int = 0,
    loss_batches: int = 8,
    loss_seed: int = 0,
    device: str = "cpu",
    progress=None,
) -> FitGate:
    """The fit gate of a learner over a run's checkpoints on training objects.

    Args:
        learner: a generative learner's name ("cgdf", "se3dif", "vcgs", "dagdiff").
        checkpoints: the run's checkpoint files (its periodic snapshots, or one shipped file);
            ordered here by training time.
        objects: the gate objects (``gate_objects`` of the training data's files).
        n: samples asked of ``generate`` per object (pairs for a dual-arm learner).
        sample_seed: the same for every checkpoint, so that they sample the same clouds and
            chains. loss_batches, loss_seed: of ``denoising_bands``.
        progress: called with each ``CheckpointFit`` as it is measured (None: silent).

    Raises:
        ValueError: a learner that does not generate (a classifier), or no checkpoint.
    """
    spec = learner_spec(learner)
    if spec.generate is None:
        raise ValueError(f"{learner} does not generate grasps; the fit gate is for generators")
    if not checkpoints:
        raise ValueError("the fit gate needs at least one checkpoint")
    ordered = sorted(checkpoints, key=lambda c: training_seconds(read_checkpoint(c)))
    fits = []
    for ckpt in ordered:
        fit = measure_checkpoint(
            learner,
            ckpt,
            objects,
            n=n,
            sample_seed=sample_seed,
            loss_batches=loss_batches,
            loss_seed=loss_seed,
            device=device,
        )
        fits.append(fit)
        if progress is not None:
            progress(fit)
    return FitGate(learner, spec.kind, fits, [o.name for o in objects], n, sample_seed)
