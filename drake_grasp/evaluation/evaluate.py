"""Evaluates grasp files (one file or a folder of them): per-object and overall metrics.

Typical use::

    from drake_grasp.evaluation import evaluate_path
    report = evaluate_path("dataset/", metrics=("fce", "gcr"), limit=200)
    report.overall["fce"].value, [row.rates["fce"].count for row in report.files]
"""

from __future__ import annotations

import io
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_grasp.dataset import PARTIAL_SUFFIX
from drake_grasp.dataset.generated import mesh_sha256, read_target_regions
from drake_grasp.evaluation.metrics import (
    INVALID_POSE,
    METRICS,
    TG_THRESHOLD_M,
    FileEvaluation,
    Rate,
    evaluate_pairs,
    evaluate_single_arm,
    failure_counts,
    rigid_pose_mask,
)
from drake_grasp.evaluation.sources import load_source
from drake_grasp.scene import GraspScene

GRASP_FILE_SUFFIXES = (".h5", ".hdf5")
MESH_MISMATCH_NOTE = "mesh mismatch allowed"
"""How the note of a mesh evaluated despite its hash begins (the command also warns)."""


@dataclass
class EvaluationReport:
    """The evaluation of one file or a folder.

    Attributes:
        files: one FileEvaluation per evaluated file (sorted by file name).
        overall: metric -> Rate pooled over all evaluated pairs of all files.
        errors: (file, message) of the files that could not be evaluated (folders only; a
            single file's problem raises).
    """

    files: list[FileEvaluation]
    overall: dict[str, Rate]
    errors: list[tuple[str, str]] = field(default_factory=list)


def parse_region_points(text: str) -> np.ndarray:
    """A target region from the command line: (K, 3) points in W, m.

    Args:
        text: a point "x,y,z" (m, in W), or a file of points: ``.npy`` (K, 3), or text
            (``.txt``/``.csv``/``.xyz``) with one "x y z" or "x,y,z" row per point.

    Raises:
        ValueError: naming the text and the expected forms.
    """
    path = Path(text)
    if path.is_file():
        try:
            if path.suffix == ".npy":
                points = np.load(path)
            else:
                points = np.loadtxt(io.StringIO(path.read_text().replace(",", " ")), ndmin=2)
        except (OSError, ValueError) as error:
            raise ValueError(f"target region file '{path}' cannot be read ({error})") from error
    else:
        try:
            points = np.array([float(v) for v in text.split(",")], float)
        except ValueError:
            points = np.zeros(0)
    points = np.atleast_2d(np.asarray(points, float))
    if (
        points.ndim != 2
        or points.shape[1] != 3
        or len(points) == 0
        or not np.isfinite(points).all()
    ):
        raise ValueError(
            f"target region {text!r}: expected a point 'x,y,z' in metres (W) or a file of "
            "(K, 3) points (.npy, or text rows 'x y z')"
        )
    return points


def select_pairs(n: int, limit: int | None, *, subset: str = "first", seed: int = 0) -> np.ndarray:
    """Indices of the pairs to evaluate: all, the first ``limit``, or a seeded random subset."""
    if limit is None or limit >= n:
        return np.arange(n)
    if limit < 0:
        raise ValueError(f"--limit must be non-negative, got {limit}")
    if subset == "first":
        return np.arange(limit)
    if subset == "random":
        return np.sort(np.random.default_rng(seed).choice(n, size=limit, replace=False))
    raise ValueError(f"subset must be 'first' or 'random', got {subset!r}")


def evaluate_file(
    path: str | os.PathLike,
    *,
    metrics: tuple[str, ...] = METRICS,
    mesh: str | os.PathLike | None = None,
    grippers: tuple[str, str] | None = None,
    preset: str | None = None,
    target_regions: list[np.ndarray] | None = None,
    tg_threshold: float = TG_THRESHOLD_M,
    limit: int | None = None,
    subset: str = "first",
    seed: int = 0,
    workers: int | None = None,
    lift_config=None,
    mesh_overrides: dict[str, float] | None = None,
    executor=None,
    allow_mesh_mismatch: bool = False,
) -> FileEvaluation:
    """Evaluates one grasp file (ours, DG16M, DA2 or ACRONYM); see ``metrics`` for the rules.

    A generated file that stores its mesh's hash (``drake_grasp.dataset.generated``) is
    evaluated only on that mesh (``check_object``); one that stores its target regions gives
    TG without ``target_regions``.

    Args:
        path: the grasp file.
        metrics: which of ("fce", "gcr", "gsr", "tg") to compute.
        mesh: the object's mesh, for files whose ``object/file`` is not available here.
        grippers: (left, right) gripper models; default from the file (see ``sources``).
        preset: force-closure preset; default from the file's layout.
        target_regions: one or two (K, 3) regions in W, m, for TG (None: the file's stored
            regions, where it has them).
        tg_threshold: m.
        limit: evaluate only this many pairs (None: all).
        subset: "first" (the first ``limit`` pairs) or "random" (a subset drawn with ``seed``).
        seed: seed of the random subset and of the simulation.
        workers: simulation processes (None: one per core).
        lift_config: ``LiftConfig`` of GSR.
        mesh_overrides: with ``mesh``: scale=, mass=, friction= of the mesh object.
        executor: an executor with ``map`` for the simulation (see ``simulate_lift``).
        allow_mesh_mismatch: evaluate even on a mesh whose hash is not the file's (noted).

    Returns:
        The file's row. A pose that is not a rigid transform (non-finite, bad bottom row,
        improper rotation) fails every computed metric with the reason "invalid_pose" (GCR:
        counted as not collision-free).

    Raises:
        FileNotFoundError, ValueError: the file or its object cannot be read (naming them); the
            object is not the mesh the file's grasps were generated on (``check_object``).
    """
    unknown = sorted(set(metrics) - set(METRICS))
    if unknown:
        raise ValueError(f"unknown metrics {unknown}; choose from {', '.join(METRICS)}")
    source = load_source(path, mesh=mesh, grippers=grippers, mesh_overrides=mesh_overrides)
    notes = check_object(source, given_mesh=mesh is not None, allow_mismatch=allow_mesh_mismatch)
    preset = preset or source.preset
    data = source.data
    if "tg" in metrics and not target_regions and data.format == "generated":
        target_regions = read_target_regions(data.path) or None
        if target_regions:
            notes.append(f"TG on the file's {len(target_regions)} stored target region(s)")
    index = select_pairs(len(data), limit, subset=subset, seed=seed)
    scene = GraspScene(source.obj, source.gripper_names)
    if len(index) < len(data):
        notes.append(f"{len(index)} of {len(data)} pairs evaluated ({subset})")
    X_WG = data.X_WG[index]
    valid = rigid_pose_mask(X_WG)
    if not valid.all():
        notes.append(f"{int((~valid).sum())} pairs are not rigid transforms: {INVALID_POSE}")
    if data.dual_arm:
        outcomes, rates = evaluate_pairs(
            scene,
            X_WG,
            metrics=metrics,
            preset=preset,
            target_regions=target_regions,
            tg_threshold=tg_threshold,
            lift_config=lift_config,
            workers=workers,
            seed=seed,
            executor=executor,
        )
    else:
        outcomes, rates = evaluate_single_arm(
            scene,
            X_WG,
            metrics=metrics,
            target_regions=target_regions,
            tg_threshold=tg_threshold,
        )
        notes.append(
            f"single-arm {data.format} file: grasps of the left gripper "
            f"({source.gripper_names[0]}) alone; FCE and GSR not applicable"
        )
    outcomes.index = index
    return FileEvaluation(
        name=source.name,
        file=str(data.path),
        format=data.format,
        grippers=source.gripper_names,
        preset=preset,
        pairs_in_file=len(data),
        outcomes=outcomes,
        rates=rates,
        failures=failure_counts(outcomes),
        notes=notes,
    )


def check_object(source, *, given_mesh: bool, allow_mismatch: bool = False) -> list[str]:
    """Compares the object loaded for a file with the mesh hash the file stores.

    Generated files store ``meta/config`` object.mesh_sha256, the hash of the mesh as loaded
    (scale included) when the grasps were generated; the object loaded now (``--mesh``, the
    mesh found next to the file, or the library object rebuilt) must hash the same.

    Args:
        source: the file's ``EvaluationSource``. given_mesh: the object came from ``--mesh``.
        allow_mismatch: note a mismatch (``MESH_MISMATCH_NOTE``) instead of refusing it.

    Returns:
        Notes for the file's row: a mismatch allowed; or, for a given mesh and a generated file
        with no stored hash (an older one), that nothing was checked.

    Raises:
        ValueError: the hashes differ and not ``allow_mismatch`` (naming the file, the object,
            both hashes and the scale, and the fix).
    """
    info = source.data.config.get("object", {})
    stored = info.get("mesh_sha256") if isinstance(info, dict) else None
    if not stored:
        if given_mesh and source.data.format == "generated":
            return ["--mesh not checked: the file stores no mesh hash (an older file)"]
        return []
    actual = mesh_sha256(source.obj.mesh)
    if actual == stored:
        return []
    scale = float(info.get("scale", source.data.scale))
    message = (
        f"'{source.data.path}': object {source.object_source!r} is not the mesh its grasps "
        f"were generated on (mesh sha256 {actual[:12]}..., the file's {stored[:12]}... at "
        f"scale {scale:g})"
    )
    if not allow_mismatch:
        raise ValueError(
            f"{message}; pass that object's mesh with --mesh (and its --scale), or "
            "--allow-mesh-mismatch to evaluate on this one anyway"
        )
    return [f"{MESH_MISMATCH_NOTE}: {message}"]


def grasp_files(folder: Path) -> list[Path]:
    """The grasp files of a folder (not recursive; partial files of a build skipped)."""
    return sorted(
        p
        for p in folder.iterdir()
        if p.is_file()
        and p.suffix.lower() in GRASP_FILE_SUFFIXES
        and not p.name.endswith(PARTIAL_SUFFIX)
    )


def evaluate_path(
    path: str | os.PathLike,
    *,
    progress: Callable[[str], None] | None = None,
    **kwargs,
) -> EvaluationReport:
    """Evaluates a grasp file or every grasp file of a folder.

    Args:
        path: a file, or a folder of ``.h5`` files (one object each).
        progress: called with each file name once it is done.
        **kwargs: as ``evaluate_file`` (``mesh`` applies to every file of a folder).

    Returns:
        The per-file rows and the pooled overall rates. In a folder, a file that cannot be
        evaluated is listed in ``errors`` and the others are still evaluated.

    Raises:
        FileNotFoundError: no such path, or a folder without grasp files.
        ValueError, FileNotFoundError: a single file that cannot be evaluated.
    """
    path = Path(path)
    if path.is_dir():
        files = grasp_files(path)
        if not files:
            raise FileNotFoundError(
                f"folder '{path}' holds no grasp files ({', '.join(GRASP_FILE_SUFFIXES)})"
            )
    elif path.exists():
        files = [path]
    else:
        raise FileNotFoundError(f"no grasp file or folder '{path}'")
    rows, errors = [], []
    for file in files:
        try:
            rows.append(evaluate_file(file, **kwargs))
        except (ValueError, FileNotFoundError, OSError, KeyError) as error:
            if not path.is_dir():
                raise
            errors.append((str(file), f"{type(error).__name__}: {error}"))
        if progress is not None:
            progress(file.name)
    overall = {m: Rate.pooled([row.rates[m] for row in rows]) for m in METRICS}
    return EvaluationReport(rows, overall, errors)
