"""What is measured on a folder of data set files for a report or an experiment.

For each of our data set files (``drake-grasp build``), with the evaluator that scores any
method's grasps (``evaluate_pairs``: one definition of FCE, GCR and GSR):

* the lifted pairs: a seeded random subset of the file's kept pairs (passing and failing
  alike) is scored again (FCE, GCR) and lifted (GSR), joined with the file's stored label and
  quality metrics: how well the force-closure label and Q(G) predict a held lift;
* thesis Table 4.3: the pairings of ``drake_grasp.evaluation.pairings`` (random, farthest
  without reused singles, force-closure selected at random and by robust margin), each scored
  for FCE and GCR, and a seeded subset of each lifted for GSR.

The result of one file, an ``ObjectMeasurements``, is JSON; ``measure_file`` with a cache
folder reads it back when what it depends on is unchanged: the key (``measurement_key``) is made
of digests of exactly what the measurements read (``drake_grasp.evaluation.cache_keys``), not
of the whole file, so a rebuild whose poses, contacts, labels and object are the same hits the
cache although its metadata moved on; a miss says which of those parts changed.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_grasp.evaluation.cache_keys import (
    CONTACT_STEP,
    POSE_STEP,
    QUALITY_BITS,
    array_digest,
    file_digest,
    grid_digest,
    gripper_digest,
    lift_physics_key,
    object_digests,
    preset_key,
    read_cached,
    significant_digest,
    value_digest,
)
from drake_grasp.evaluation.evaluate import grasp_files
from drake_grasp.evaluation.metrics import (
    INVALID_POSE,
    PairOutcomes,
    Rate,
    evaluate_pairs,
    failure_counts,
)
from drake_grasp.evaluation.pairings import (
    MARGIN_QUALITY,
    PAIRINGS,
    distinct_singles,
    margin_ranked_pairs,
    table_pairs,
)
from drake_grasp.evaluation.report import json_text
from drake_grasp.evaluation.sources import EvaluationSource, load_source
from drake_grasp.files import write_text_atomic
from drake_grasp.scene import GraspScene
from drake_grasp.simulation import LiftConfig

# 3: keyed by the digests of what is read (``measurement_key``); 2 keyed by the file's sha256.
CACHE_VERSION = 3
# The stored quality metrics carried with the lifted pairs (the ROC analyses' predictors).
QUALITY_NAMES = ("q_volume", "min_singular", "ferrari_canny", "robust_margin")


def lift_pool(workers: int | None = None):
    """A kept-open lift worker pool (``drake_grasp.simulation.lift_worker_pool``), to pass as
    ``executor=`` to ``evaluate_file`` or ``measure_file`` over many files, for callers outside
    the measuring stages (reporting, analysis). A context manager; yields None for one worker."""
    from drake_grasp.simulation import lift_worker_pool

    return lift_worker_pool(workers)


def resolve_lift_config(lift: LiftConfig | str | os.PathLike | None) -> LiftConfig:
    """A lift protocol from a ``LiftConfig``, a YAML file of one (``LiftConfig.from_yaml``), or
    None (the default protocol)."""
    if lift is None:
        return LiftConfig()
    if isinstance(lift, LiftConfig):
        return lift
    path = Path(lift)
    if not path.is_file():
        raise FileNotFoundError(f"lift protocol YAML '{path}' does not exist")
    return LiftConfig.from_yaml(path)


@dataclass(frozen=True)
class MeasurementConfig:
    """How much is measured per data set file.

    Attributes:
        sim_pairs: kept pairs of each file lifted (a seeded random subset: passing and failing
            pairs in the file's proportion), for the label-vs-lift agreement and the ROC AUCs.
        table_pairs: pairs of each Table 4.3 pairing scored for FCE and GCR per file.
        table_sim_pairs: of those, pairs lifted per pairing and file for GSR (the experiment's
            question needs >= 500 per pairing in all, e.g. 25 on each of 20 objects).
        seed: seed of every subset and of the simulation.
        workers: simulation processes (None: one per core).
        lift: the lift protocol.
        pairings: which Table 4.3 pairings (``PAIRINGS``).
    """

    sim_pairs: int = 24
    table_pairs: int = 200
    table_sim_pairs: int = 10
    seed: int = 0
    workers: int | None = None
    lift: LiftConfig = field(default_factory=LiftConfig)
    pairings: tuple[str, ...] = PAIRINGS

    def __post_init__(self) -> None:
        for name in ("sim_pairs", "table_pairs", "table_sim_pairs"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
                raise ValueError(f"{name} must be a non-negative integer: {value!r}")
        unknown = sorted(set(self.pairings) - set(PAIRINGS))
        if unknown:
            raise ValueError(f"unknown pairings {unknown}; choose from {', '.join(PAIRINGS)}")

    def key(self) -> dict:
        """The settings the measurements depend on (not the workers); "lift" is the digest of
        the lift settings that can change an outcome (``cache_keys.lift_physics_key``)."""
        return {
            "version": CACHE_VERSION,
            "sim_pairs": self.sim_pairs,
            "table_pairs": self.table_pairs,
            "table_sim_pairs": self.table_sim_pairs,
            "seed": self.seed,
            "pairings": list(self.pairings),
            "lift": lift_physics_key(self.lift),
        }


@dataclass
class PairingMeasurement:
    """One Table 4.3 pairing on one file.

    Attributes:
        rates: "fce", "gcr" (over the scored pairs) and "gsr" (over the lifted ones) -> Rate.
        failures: metric -> {reason: count} of the failing pairs.
        distinct_singles: distinct single-arm poses the scored pairs use (both arms).
    """

    rates: dict[str, Rate]
    failures: dict[str, dict[str, int]]
    distinct_singles: int

    def to_json(self) -> dict:
        return {
            "rates": {m: dataclasses.asdict(r) for m, r in self.rates.items()},
            "failures": self.failures,
            "distinct_singles": self.distinct_singles,
        }

    @staticmethod
    def from_json(data: dict) -> PairingMeasurement:
        rates = {m: Rate(**r) for m, r in data["rates"].items()}
        return PairingMeasurement(rates, data["failures"], int(data["distinct_singles"]))


@dataclass
class ObjectMeasurements:
    """The measurements on one data set file.

    Attributes:
        name: object name (e.g. "bucket_s0"). file: the data set file. category: its category.
        grippers: (left, right) gripper models. preset: the labels' force-closure preset.
        mass: kg. pairs_kept: pairs stored in the file.
        pairs_labelled, pairs_passing: candidate pairs the build labelled and passed (the file's
            ``meta/counts``; the kept pairs when the file predates the counts).
        counts_complete: whether pairs_labelled/passing are the build's full counts.
        sim_index: (K,) indices of the file's pairs that were lifted.
        sim_label: (K,) bool the file's stored force-closure label of those pairs.
        sim_fce, sim_collision, sim_gsr: (K,) bool outcomes of those pairs (FCE recomputed by
            the evaluator, not collision-free at the grasp poses, held in the lift).
        sim_reason: (K,) the lift's reason ("pass" or why it failed, e.g. "invalid_pose").
        sim_qualities: quality name -> (K,) the file's stored value for those pairs (NaN where
            the file has none).
        pairings: pairing name (``PAIRINGS``) -> its measurement.
        colliding_pairs: (C, 2, 4, 4) a few random pairs in collision (for the pictures).
        seconds: time the measurements took, s.
        key: what the measurements depend on (``measurement_key``: the settings and the
            digests of the parts of the file and its object that were read).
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
    sim_label: np.ndarray
    sim_fce: np.ndarray
    sim_collision: np.ndarray
    sim_gsr: np.ndarray
    sim_reason: np.ndarray
    sim_qualities: dict[str, np.ndarray]
    pairings: dict[str, PairingMeasurement]
    colliding_pairs: np.ndarray
    seconds: float
    key: dict

    @property
    def lifted(self) -> int:
        """Pairs lifted in all: the kept pairs' subset and every pairing's."""
        return len(self.sim_gsr) + sum(p.rates["gsr"].total for p in self.pairings.values())

    def to_json(self) -> dict:
        """A JSON-serialisable dict (``from_json`` reads it back; NaN written as null)."""
        out = {}
        for item in dataclasses.fields(self):
            value = getattr(self, item.name)
            if item.name == "pairings":
                value = {m: p.to_json() for m, p in value.items()}
            elif item.name == "sim_qualities":
                value = {q: np.asarray(v, float).tolist() for q, v in value.items()}
            elif isinstance(value, np.ndarray | tuple):
                value = np.asarray(value).tolist()
            out[item.name] = value
        return json.loads(json_text(out, indent=None))

    @staticmethod
    def from_json(data: dict) -> ObjectMeasurements:
        """The measurements written by ``to_json``."""
        data = dict(data)
        data["grippers"] = tuple(data["grippers"])
        data["sim_index"] = np.asarray(data["sim_index"], np.int64)
        for name in ("sim_label", "sim_fce", "sim_collision", "sim_gsr"):
            data[name] = np.asarray(data[name], bool)
        data["sim_reason"] = np.asarray(data["sim_reason"], str)
        data["sim_qualities"] = {
            q: np.array([np.nan if x is None else x for x in v], float)
            for q, v in data["sim_qualities"].items()
        }
        data["colliding_pairs"] = np.asarray(data["colliding_pairs"], float).reshape(-1, 2, 4, 4)
        data["pairings"] = {m: PairingMeasurement.from_json(p) for m, p in data["pairings"].items()}
        return ObjectMeasurements(**data)


def _sim_index(pairs: int, config: MeasurementConfig) -> np.ndarray:
    """(K,) the file's kept pairs lifted against their label: a seeded subset, sorted."""
    rng = np.random.default_rng(config.seed)
    return np.sort(rng.permutation(pairs)[: config.sim_pairs])


COUNTS_READ = ("pairs_labelled", "pairs_passing")
"""The build counts (``meta/counts``) the measurements read: not its ``solver_paths``, which
say which solver answered each label and change with the solver, not with the labels."""


def counts_digest(counts: dict) -> str:
    """The digest of the build counts the measurements read (None where a file lacks one)."""
    return value_digest({name: counts.get(name) for name in COUNTS_READ})


def measurement_key(source: EvaluationSource, config: MeasurementConfig) -> dict:
    """What one file's measurements depend on: the settings (``MeasurementConfig.key``) and a
    digest of each part of the file and its object that they read.

    Parts: "object" (the row's name and category); "poses" (the pairs X_WG and the singles,
    on ``cache_keys.POSE_STEP``, and the singles' arms); "contacts" (the stored contact points
    and normals, behind the labels and qualities, on ``cache_keys.CONTACT_STEP``); "labels"
    (the labels, the labels' preset, the stored qualities of the lifted kept pairs to
    ``cache_keys.QUALITY_BITS``, and the margin-ranked selection, which is all the measurements
    read of the qualities); "counts" (the build's labelled and passing counts, not which solver
    answered them); "mesh" and
    "mass_properties" (the object rebuilt as the lift sees it); "grippers" (names and SDF
    models). The file's own metadata (config text, versions, dates) is not read, so it is not
    in the key; nor are the quality values of pairs that are neither lifted nor ranked.
    """
    data, obj = source.data, source.obj
    sim_index = _sim_index(len(data), config)
    read = {q: np.asarray(v, float)[sim_index] for q, v in sorted(data.qualities.items())}
    ranked = None
    if "margin_selected" in config.pairings and MARGIN_QUALITY in data.qualities:
        ranked = margin_ranked_pairs(data, config.table_pairs)
    return {
        **config.key(),
        "object": value_digest([source.name, data.category or "mesh"]),
        "poses": value_digest(
            [grid_digest(data.X_WG, data.singles, step=POSE_STEP), array_digest(data.singles_arm)]
        ),
        "contacts": grid_digest(data.contact_points, data.contact_normals, step=CONTACT_STEP),
        "labels": value_digest(
            {
                "labels": array_digest(np.asarray(data.labels, bool)),
                # The label code's model too: the pairings' FCE is computed under it.
                "preset": preset_key(source.preset),
                "qualities_lifted": {
                    q: significant_digest(v, bits=QUALITY_BITS) for q, v in read.items()
                },
                "margin_ranked": array_digest(ranked),
            }
        ),
        "counts": counts_digest(data.counts),
        **object_digests(obj),
        "grippers": gripper_digest(source.gripper_names),
    }


def load_cached(
    cache: Path, key: dict, *, reason: list[str] | None = None
) -> ObjectMeasurements | None:
    """The measurements cached in ``cache`` when made with ``key``; None otherwise (with
    ``reason``, why is appended to it: ``cache_keys.miss_reason``)."""
    found = read_cached(cache, key, parse=ObjectMeasurements.from_json)
    if not found.hit and reason is not None:
        reason.append(found.reason)
    return found.value


def measure_file(
    path: str | os.PathLike,
    config: MeasurementConfig,
    *,
    cache_dir: str | os.PathLike | None = None,
    executor=None,
    source: EvaluationSource | None = None,
    on_miss: Callable[[str], None] | None = None,
) -> tuple[ObjectMeasurements, bool]:
    """Measures one data set file (see the module docstring), or reads the cached measurements.

    Args:
        path: one of our data set files.
        config: what to measure.
        cache_dir: folder of the cached measurements (``<file stem>.json``); None: no cache.
        executor: a kept-open simulation pool (``drake_grasp.simulation.lift_worker_pool``).
        source: the file already loaded (``load_source(path)``); loaded when None.
        on_miss: called with why the cache missed (e.g. "labels, contacts changed") when
            ``cache_dir`` is given and the file is measured.

    Returns:
        The measurements, and whether they came from the cache.

    Raises:
        ValueError: the file is not one of ours (it lacks the labels, qualities and singles
            the measurements need), or has fewer than two single-arm grasps.
        FileNotFoundError: no such file, or its object cannot be rebuilt.
    """
    path = Path(path)
    start = time.perf_counter()
    source = source or load_source(path)
    data = source.data
    if data.format != "drake_grasp":
        raise ValueError(
            f"'{path}' is a {data.format} file: the measurements need drake-grasp data set "
            "files (labels, quality metrics and single-arm grasps; see 'drake-grasp build')"
        )
    key = measurement_key(source, config)
    cache = Path(cache_dir) / f"{path.stem}.json" if cache_dir is not None else None
    if cache is not None:
        reason: list[str] = []
        cached = load_cached(cache, key, reason=reason)
        if cached is not None:
            return cached, True
        if on_miss is not None:
            on_miss(reason[0])
    if data.singles is None or len(data.singles) < 2:
        raise ValueError(f"'{path}' stores fewer than two single-arm grasps (singles/transforms)")
    scene = GraspScene(source.obj, source.gripper_names)
    sim_index = _sim_index(len(data), config)
    pairs = table_pairs(
        data, scene.grippers, count=config.table_pairs, seed=config.seed, pairings=config.pairings
    )
    # One contact query and one simulation batch for everything: the pool's workers build the
    # object's diagram once.
    scored = [data.X_WG[sim_index]] + [pairs[m] for m in pairs]
    X_scored = np.concatenate(scored) if sum(map(len, scored)) else np.zeros((0, 2, 4, 4))
    outcomes, _ = evaluate_pairs(scene, X_scored, metrics=("fce", "gcr"), preset=source.preset)
    rows = {"sim": np.arange(len(sim_index))}
    lifted = {"sim": rows["sim"]}
    offset = len(sim_index)
    for m in pairs:
        rows[m] = np.arange(offset, offset + len(pairs[m]))
        order = np.random.default_rng([config.seed, PAIRINGS.index(m)]).permutation(len(pairs[m]))
        lifted[m] = offset + np.sort(order[: config.table_sim_pairs])
        offset += len(pairs[m])
    lift_index = np.concatenate(list(lifted.values()))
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
    measured_pairings = {}
    for m in pairs:
        scored_rows, lifted_rows = rows[m], lifted[m]
        scored_outcomes = PairOutcomes(
            index=scored_rows,
            valid=outcomes.valid[scored_rows],
            fce_reason=outcomes.fce_reason[scored_rows],
            collision=outcomes.collision[scored_rows],
            object_collision=outcomes.object_collision[scored_rows],
            gripper_collision=outcomes.gripper_collision[scored_rows],
        )
        lifted_outcomes = PairOutcomes(
            index=lifted_rows, gsr_reason=gsr_reason[lifted_rows].astype(str)
        )
        measured_pairings[m] = PairingMeasurement(
            rates={
                "fce": Rate(int(outcomes.fce[scored_rows].sum()), len(scored_rows)),
                "gcr": Rate(int(outcomes.collision[scored_rows].sum()), len(scored_rows)),
                "gsr": Rate(int(gsr[lifted_rows].sum()), len(lifted_rows)),
            },
            failures=failure_counts(scored_outcomes) | failure_counts(lifted_outcomes),
            distinct_singles=distinct_singles(pairs[m]),
        )
    colliding = np.zeros(0, np.int64)
    if "random" in rows:
        random_rows = rows["random"]
        hit = outcomes.collision[random_rows] & outcomes.valid[random_rows]
        colliding = random_rows[hit][:2]
    counts = data.counts
    k = len(sim_index)
    measured = ObjectMeasurements(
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
        sim_label=np.asarray(data.labels, bool)[sim_index],
        sim_fce=outcomes.fce[:k],
        sim_collision=outcomes.collision[:k],
        sim_gsr=gsr[:k],
        sim_reason=np.asarray(gsr_reason[:k], str),
        sim_qualities={
            q: np.asarray(data.qualities[q], float)[sim_index]
            for q in QUALITY_NAMES
            if q in data.qualities
        },
        pairings=measured_pairings,
        colliding_pairs=X_scored[colliding],
        seconds=time.perf_counter() - start,
        key=key,
    )
    # A simulation that crashed is not a measurement: such measurements are not cached.
    crashed = any(str(r).startswith("simulation_error") for r in gsr_reason[lift_index])
    if cache is not None and not crashed:
        write_text_atomic(cache, json_text(measured.to_json(), indent=None))
    return measured, False


@dataclass
class FolderMeasurements:
    """The measurements of a folder of data set files.

    Attributes:
        objects: one per measured file, in file order.
        cached: (len(objects),) whether each came from the cache.
        errors: (file, message) of the files that could not be measured.
        seconds: wall time of the whole call, s.
    """

    objects: list[ObjectMeasurements]
    cached: list[bool]
    errors: list[tuple[str, str]]
    seconds: float


def data_set_files(path: str | os.PathLike) -> list[Path]:
    """One data set file, or the data set files of a folder.

    Raises:
        FileNotFoundError: no such file or folder, or a folder without data set files.
    """
    path = Path(path)
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise FileNotFoundError(f"no data set folder or file '{path}'")
    files = grasp_files(path)
    if not files:
        raise FileNotFoundError(
            f"folder '{path}' holds no data set files (.h5); build one with "
            "'drake-grasp build --out DIR'"
        )
    return files


def measure_folder(
    path: str | os.PathLike,
    config: MeasurementConfig,
    *,
    cache_dir: str | os.PathLike | None = None,
    log: Callable[[dict], None] | None = None,
    progress: Callable[[str], None] | None = None,
    executor=None,
    files: list[Path] | None = None,
) -> FolderMeasurements:
    """Measures every data set file of a folder (or one file) with one kept-open lift pool.

    Args:
        path: a folder of data set files, or one file.
        config: what to measure.
        cache_dir: folder of cached measurements (see ``measure_file``); None: no cache.
        log: called with one dict per file: {"file", "status": "done"|"cached"|"failed",
            "object" or "reason"}; a file measured with a cache also has "cache": why the
            cache missed.
        progress: called with one line per file (a measured one saying why the cache missed).
        executor: an executor with ``map`` for the lifts (e.g. one reporting progress, over
            a ``lift_worker_pool``); None: a ``lift_worker_pool`` kept open for the folder.
        files: the files of ``path`` to measure (default: all, ``data_set_files(path)``).

    Raises:
        FileNotFoundError: as ``data_set_files``.
    """
    from drake_grasp.simulation import lift_worker_pool

    files = data_set_files(path) if files is None else list(files)
    say = progress or (lambda _: None)
    note = log or (lambda _: None)
    start = time.perf_counter()
    objects, cached, errors = [], [], []
    given = contextlib.nullcontext(executor) if executor is not None else None
    with given or lift_worker_pool(config.workers) as pool:
        for k, file in enumerate(files):
            begin = time.perf_counter()
            missed: list[str] = []
            try:
                measured, from_cache = measure_file(
                    file, config, cache_dir=cache_dir, executor=pool, on_miss=missed.append
                )
            except (OSError, ValueError, KeyError, RuntimeError) as error:
                message = f"{type(error).__name__}: {error}"
                errors.append((str(file), message))
                note({"file": str(file), "status": "failed", "reason": message})
                say(f"[{k + 1}/{len(files)}] {file.name}: failed: {message}")
                continue
            objects.append(measured)
            cached.append(from_cache)
            status = "cached" if from_cache else "done"
            entry = {"file": str(file), "status": status, "object": measured.name}
            note(entry | ({"cache": missed[0]} if missed else {}))
            held = Rate(int(measured.sim_gsr.sum()), len(measured.sim_gsr))
            why = f" (cache: {missed[0]})" if missed else ""
            say(
                f"[{k + 1}/{len(files)}] {measured.name}: {status}{why}, {measured.lifted} pairs "
                f"lifted (kept pairs held {_percent(held)}), {time.perf_counter() - begin:.1f} s"
            )
    return FolderMeasurements(objects, cached, errors, time.perf_counter() - start)


def _percent(rate: Rate) -> str:
    return "-" if rate.value is None else f"{100 * rate.value:.0f} % of {rate.total}"


__all__ = [
    "INVALID_POSE",
    "FolderMeasurements",
    "LiftConfig",
    "MeasurementConfig",
    "ObjectMeasurements",
    "PairingMeasurement",
    "data_set_files",
    "file_digest",
    "load_cached",
    "measure_file",
    "measurement_key",
    "measure_folder",
    "resolve_lift_config",
]
