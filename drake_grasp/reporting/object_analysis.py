"""What the report measures on one data set file: lifts, Table 4.3's three pairings, pictures.

For one of our data set files (``drake-grasp build``), with the same evaluator that scores any
method's grasps (``drake_grasp.evaluation.evaluate_pairs``):

* a seeded random subset of the file's kept pairs (passing and failing alike) is scored again
  (FCE, GCR) and lifted in the Drake simulation (GSR); joined with the file's labels and quality
  metrics, these pairs show how well Q(G) and the other metrics predict a held lift;
* thesis Table 4.3: from the file's single-arm grasps, random pairs and farthest pairs (CGDF's
  heuristic), and the file's force-closure-selected pairs (DG16M), are scored for FCE and GCR,
  and a seeded subset of each is lifted for GSR.

The result, an ``ObjectAnalysis``, is a JSON file in the report folder; a rerun of the report
with the same file and settings reads it instead of simulating again.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_grasp.evaluation import PairOutcomes, Rate, evaluate_pairs, load_source
from drake_grasp.evaluation.metrics import failure_counts
from drake_grasp.files import write_text_atomic
from drake_grasp.pairing import farthest_pairs, random_pairs
from drake_grasp.reporting.records import PairRecords
from drake_grasp.scene import GraspScene
from drake_grasp.simulation import LiftConfig

# Table 4.3's pairings, in the thesis' row order.
METHODS = ("random", "farthest", "fc_selected")
METHOD_TITLES = {
    "random": "random pairs",
    "farthest": "farthest pairs",
    "fc_selected": "force-closure selected (DG16M)",
}
CACHE_VERSION = 1


@dataclass(frozen=True)
class ReportConfig:
    """How much the report measures per object.

    Attributes:
        sim_pairs: kept pairs of each file lifted in simulation (a seeded random subset, so
            passing and failing pairs in the file's proportion).
        table_pairs: pairs of each Table 4.3 pairing scored for FCE and GCR per object.
        table_sim_pairs: of those, pairs lifted per pairing and object for GSR.
        picture_pairs: pairs of each label (stable, unstable) drawn in an object's picture.
        html_pairs: simulated pairs recorded as Meshcat HTML for the whole report.
        gallery_objects: most objects in the gallery picture.
        seed: seed of every subset and of the simulation.
        workers: simulation processes (None: one per core).
        lift: the lift protocol (``LiftConfig()``: close, lift 0.10 m, hold 1 s).
    """

    sim_pairs: int = 24
    table_pairs: int = 200
    table_sim_pairs: int = 10
    picture_pairs: int = 2
    html_pairs: int = 2
    gallery_objects: int = 12
    seed: int = 0
    workers: int | None = None
    lift: LiftConfig = field(default_factory=LiftConfig)

    def __post_init__(self) -> None:
        for name in ("sim_pairs", "table_pairs", "table_sim_pairs", "picture_pairs", "html_pairs"):
            value = getattr(self, name)
            if not isinstance(value, int | np.integer) or value < 0:
                raise ValueError(f"ReportConfig.{name} must be a non-negative integer: {value!r}")

    def measurement_key(self) -> dict:
        """The settings an object's measurements depend on (not workers, pictures or HTML)."""
        return {
            "version": CACHE_VERSION,
            "sim_pairs": self.sim_pairs,
            "table_pairs": self.table_pairs,
            "table_sim_pairs": self.table_sim_pairs,
            "seed": self.seed,
            "lift": self.lift.cache_key(),
        }


@dataclass
class ObjectAnalysis:
    """The report's measurements on one data set file.

    Attributes:
        name: object name (e.g. "bucket_s0"). file: the data set file. category: its category.
        grippers: (left, right) gripper models. preset: the labels' force-closure preset.
        mass: kg. pairs_kept: pairs stored in the file.
        pairs_labelled, pairs_passing: candidate pairs the build labelled and passed (the file's
            ``meta/counts``; the kept pairs when the file predates the counts).
        counts_complete: whether pairs_labelled/passing are the build's full counts.
        sim_index: (K,) indices of the file's pairs that were lifted.
        sim_fce, sim_collision, sim_gsr: (K,) bool outcomes of those pairs (FCE recomputed by
            the evaluator, collision at the grasp poses, held in the lift).
        sim_reason: (K,) the lift's reason ("held" or why it failed).
        methods: pairing (``METHODS``) -> metric ("fce", "gcr", "gsr") -> Rate.
        method_failures: pairing -> metric -> {reason: count}.
        colliding_pairs: (C, 2, 4, 4) a few random pairs in collision (for the pictures).
        seconds: time the measurements took, s.
        key: what the measurements depend on (file digest and ``measurement_key``).
    """

    name: str
    file: str
    category: str
    grippers: tuple[str, str]
    preset: str
    mass: float
    pairs_kept: int
    pairs_labelled: int
    pairs_passing: int
    counts_complete: bool
    sim_index: np.ndarray
    sim_fce: np.ndarray
    sim_collision: np.ndarray
    sim_gsr: np.ndarray
    sim_reason: np.ndarray
    methods: dict[str, dict[str, Rate]]
    method_failures: dict[str, dict[str, dict[str, int]]]
    colliding_pairs: np.ndarray
    seconds: float
    key: dict

    def to_json(self) -> dict:
        """A JSON-serialisable dict (``from_json`` reads it back)."""
        out = {}
        for item in dataclasses.fields(self):
            value = getattr(self, item.name)
            if isinstance(value, np.ndarray | tuple):
                value = np.asarray(value).tolist()
            elif item.name == "methods":
                value = {
                    m: {k: {**dataclasses.asdict(r)} for k, r in rates.items()}
                    for m, rates in value.items()
                }
            out[item.name] = value
        return out

    @staticmethod
    def from_json(data: dict) -> ObjectAnalysis:
        """The analysis written by ``to_json``."""
        data = dict(data)
        data["grippers"] = tuple(data["grippers"])
        data["sim_index"] = np.asarray(data["sim_index"], np.int64)
        for name in ("sim_fce", "sim_collision", "sim_gsr"):
            data[name] = np.asarray(data[name], bool)
        data["sim_reason"] = np.asarray(data["sim_reason"], str)
        data["colliding_pairs"] = np.asarray(data["colliding_pairs"], float).reshape(-1, 2, 4, 4)
        data["methods"] = {
            m: {k: Rate(**r) for k, r in rates.items()} for m, rates in data["methods"].items()
        }
        return ObjectAnalysis(**data)


def file_digest(path: str | os.PathLike) -> str:
    """SHA-256 of a file's bytes (hex)."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def load_cached_analysis(cache: Path, key: dict) -> ObjectAnalysis | None:
    """The analysis cached in ``cache`` when it was made with ``key``; None otherwise."""
    if not cache.is_file():
        return None
    try:
        analysis = ObjectAnalysis.from_json(json.loads(cache.read_text()))
    except (OSError, ValueError, TypeError, KeyError):
        return None  # an unreadable cache is measured again, never trusted
    return analysis if analysis.key == key else None


def analyse_object(
    path: str | os.PathLike,
    config: ReportConfig,
    *,
    cache_dir: str | os.PathLike | None = None,
    executor=None,
) -> tuple[ObjectAnalysis, bool]:
    """Measures one data set file (see the module docstring), or reads the cached measurements.

    Args:
        path: one of our data set files.
        config: what to measure.
        cache_dir: folder of the cached analyses (``<name>.json``); None: no cache.
        executor: a kept-open simulation pool (``drake_grasp.simulation.lift_worker_pool``).

    Returns:
        The analysis, and whether it came from the cache.

    Raises:
        ValueError: the file is not one of ours (it lacks the labels, qualities and singles the
            report needs), or has no single-arm grasps.
        FileNotFoundError: no such file, or its object cannot be rebuilt.
    """
    path = Path(path)
    key = {"file_sha256": file_digest(path), **config.measurement_key()}
    cache = Path(cache_dir) / f"{path.stem}.json" if cache_dir is not None else None
    if cache is not None:
        cached = load_cached_analysis(cache, key)
        if cached is not None:
            return cached, True
    start = time.perf_counter()
    source = load_source(path)
    data = source.data
    if data.format != "drake_grasp":
        raise ValueError(
            f"'{path}' is a {data.format} file: the report needs drake-grasp data set files "
            "(labels, quality metrics and single-arm grasps; see 'drake-grasp build')"
        )
    if data.singles is None or len(data.singles) < 2:
        raise ValueError(f"'{path}' stores fewer than two single-arm grasps (singles/transforms)")
    scene = GraspScene(source.obj, source.gripper_names)
    rng = np.random.default_rng(config.seed)
    sim_index = np.sort(rng.permutation(len(data))[: config.sim_pairs])
    pairs = table_pairs(data, scene.grippers, config)
    # One contact query and one simulation batch for everything: the pool's workers build the
    # object's diagram once.
    scored = [data.X_WG[sim_index]] + [pairs[m] for m in METHODS]
    X_scored = np.concatenate(scored) if sum(map(len, scored)) else np.zeros((0, 2, 4, 4))
    outcomes, _ = evaluate_pairs(scene, X_scored, metrics=("fce", "gcr"), preset=source.preset)
    lifted = [np.arange(len(sim_index))]
    offset = len(sim_index)
    for m in METHODS:
        order = np.random.default_rng([config.seed, METHODS.index(m)]).permutation(len(pairs[m]))
        lifted.append(offset + np.sort(order[: config.table_sim_pairs]))
        offset += len(pairs[m])
    lift_index = np.concatenate(lifted)
    lift, _ = evaluate_pairs(
        scene,
        X_scored[lift_index],
        metrics=("gsr",),
        lift_config=config.lift,
        workers=config.workers,
        seed=config.seed,
        executor=executor,
    )
    gsr = np.zeros(len(X_scored), bool)
    gsr_reason = np.full(len(X_scored), "", dtype=object)
    gsr[lift_index] = lift.gsr
    gsr_reason[lift_index] = lift.gsr_reason
    methods, failures = {}, {}
    offset = len(sim_index)
    for m, subset in zip(METHODS, lifted[1:], strict=True):
        rows = np.arange(offset, offset + len(pairs[m]))
        offset += len(pairs[m])
        methods[m] = {
            "fce": Rate(int(outcomes.fce[rows].sum()), len(rows)),
            "gcr": Rate(int(outcomes.collision[rows].sum()), len(rows)),
            "gsr": Rate(int(gsr[subset].sum()), len(subset)),
        }
        failures[m] = failure_counts(
            PairOutcomes(index=rows, fce_reason=outcomes.fce_reason[rows])
        ) | failure_counts(PairOutcomes(index=subset, gsr_reason=gsr_reason[subset].astype(str)))
    random_rows = np.arange(len(sim_index), len(sim_index) + len(pairs["random"]))
    colliding = random_rows[outcomes.collision[random_rows]][:2]
    counts = data.counts
    analysis = ObjectAnalysis(
        name=source.name,
        file=str(path),
        category=data.category or "mesh",
        grippers=tuple(source.gripper_names),
        preset=source.preset,
        mass=float(source.obj.mass),
        pairs_kept=len(data),
        pairs_labelled=int(counts.get("pairs_labelled", len(data))),
        pairs_passing=int(counts.get("pairs_passing", int(data.labels.sum()))),
        counts_complete="pairs_labelled" in counts,
        sim_index=sim_index,
        sim_fce=outcomes.fce[: len(sim_index)],
        sim_collision=outcomes.collision[: len(sim_index)],
        sim_gsr=gsr[: len(sim_index)],
        sim_reason=np.asarray(gsr_reason[: len(sim_index)], str),
        methods=methods,
        method_failures=failures,
        colliding_pairs=X_scored[colliding],
        seconds=time.perf_counter() - start,
        key=key,
    )
    # A simulation that crashed is not a measurement: such an analysis is not cached.
    crashed = any(str(r).startswith("simulation_error") for r in gsr_reason[lift_index])
    if cache is not None and not crashed:
        write_text_atomic(cache, json.dumps(analysis.to_json()))
    return analysis, False


def table_pairs(data, grippers, config: ReportConfig) -> dict[str, np.ndarray]:
    """Table 4.3's pairs of one file: pairing name -> (K, 2, 4, 4) X_WG.

    Random and farthest pairs are formed from the file's single-arm grasps (the left gripper's
    singles with the right one's; one shared set when the build used one set for both arms);
    the force-closure-selected pairs are a seeded subset of the file's passing pairs.
    """
    arm = data.singles_arm if data.singles_arm is not None else np.zeros(len(data.singles), int)
    left = data.singles[arm == 0]
    right = data.singles[arm == 1]
    same_set = len(right) == 0
    if same_set:
        right = left
    if len(left) == 0 or len(right) == 0 or (same_set and len(left) < 2):
        raise ValueError(f"'{data.path}' has too few single-arm grasps of one arm to pair")
    k = config.table_pairs
    index = {
        "random": random_pairs(len(left), len(right), k, same_set=same_set, seed=config.seed),
        "farthest": farthest_pairs(left, right, grippers, k, same_set=same_set),
    }
    out = {m: np.stack([left[i[:, 0]], right[i[:, 1]]], axis=1) for m, i in index.items()}
    passing = np.flatnonzero(data.labels)
    chosen = np.random.default_rng([config.seed, 2]).permutation(len(passing))[:k]
    out["fc_selected"] = data.X_WG[np.sort(passing[chosen])]
    return out


def pair_records(analysis: ObjectAnalysis, data=None) -> PairRecords:
    """The file's kept pairs with their labels and qualities, and the lift outcome of the
    simulated ones (NaN for the others).

    Args:
        analysis: the file's analysis.
        data: the file's contents when already read (``GraspDataset``); read otherwise.
    """
    from drake_grasp.dataset import read_grasp_file

    data = data if data is not None else read_grasp_file(analysis.file)
    sim_success = np.full(len(data), np.nan)
    sim_success[analysis.sim_index] = analysis.sim_gsr.astype(float)
    return PairRecords.from_dataset(data, object_name=analysis.name, sim_success=sim_success)
