"""Builds one object's data set file: sampling, pairing, labelling, writing (one job).

This is the unit of work that the process pool and Ray both run; it builds its Drake scene once
and reuses it for every query of the object, and it catches any error of its object so that one
bad mesh never stops a build: the error comes back as the result's reason.

The physics preset is resolved once per object, and the resolved physics is passed to the
labelling; an object heavier than the two grippers can hold in a horizontal squeeze (its weight
above :func:`~drake_grasp.pipeline.labelling.grip_capacity`, 4 mu F for two equal grippers)
is built, but with a warning (logged once, and kept in the result and the build log): few or
none of its pairs can pass.
"""

from __future__ import annotations

import logging
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import metadata

import numpy as np
import trimesh

from drake_grasp.dataset.writer import ObjectRecord, write_object_file
from drake_grasp.grippers import load_gripper
from drake_grasp.objects import load_object
from drake_grasp.pairing import candidate_pairs
from drake_grasp.pipeline.jobs import BuildConfig, ObjectJob
from drake_grasp.pipeline.labelling import grip_capacity, label_pairs, singles_tilt
from drake_grasp.sampling import sample_single_grasps
from drake_grasp.scene import GraspScene
from drake_grasp.stability import ContactPhysics, resolve_physics

LOGGER = logging.getLogger(__name__)


@dataclass
class ObjectResult:
    """What became of one job.

    Attributes:
        name: the job's name. status: "done", "skipped" (resumed: already built) or "failed".
        reason: why it failed ("" otherwise).
        num_singles: (left, right) single-arm grasps.
        num_pairs: candidate pairs labelled. num_passing: passing among them.
        num_saved: pairs written. method_counts: solver path -> pairs.
        seconds: wall time of the job; timings: stage -> seconds ("load", "sampling",
            "pairing", "patches" (the singles' patches for the object tilt), "labelling" of all
            candidates, "exact" solve of the kept pairs,
            "qualities" of the kept pairs, "writing").
        warnings: what the build of this object warns about (e.g. the mass warning).
    """

    name: str
    status: str
    reason: str = ""
    num_singles: tuple[int, int] = (0, 0)
    num_pairs: int = 0
    num_passing: int = 0
    num_saved: int = 0
    method_counts: dict[str, int] = field(default_factory=dict)
    seconds: float = 0.0
    timings: dict[str, float] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


def mass_warning(name: str, physics: ContactPhysics) -> str | None:
    """The warning for an object heavier than a horizontal squeeze of both grippers holds.

    Args:
        name: the object's name, for the message.
        physics: the physics its labels are computed with (mass, g, mu, force bounds).

    Returns:
        The message, or None when m g is within :func:`grip_capacity`.
    """
    weight = physics.mass * physics.gravity
    capacity = grip_capacity(physics)
    if weight <= capacity:
        return None
    forces = "/".join(f"{f:g}" for f in physics.f_max)
    return (
        f"{name}: its weight m g = {weight:.1f} N ({physics.mass:g} kg under preset "
        f"{physics.preset!r}) exceeds the {capacity:.1f} N that friction (mu {physics.mu:g}) can "
        f"carry when both grippers squeeze it horizontally (contact force bounds {forces} N, "
        f"{physics.force_bound} bound): only pairs that also push it up from below can pass"
    )


def package_versions() -> dict[str, str]:
    """Versions of the packages that decide a file's contents."""
    out = {}
    for name in ("drake-grasp", "drake", "numpy", "scipy", "trimesh", "h5py"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "unknown"
    return out


def build_object(
    job: ObjectJob, config: BuildConfig, progress: Callable[[int], None] | None = None
) -> ObjectResult:
    """Builds and writes one object's file; never raises for a problem of the object.

    Args:
        job: the object and its output file.
        config: the build configuration.
        progress: optional callable(num_pairs) called after each labelled chunk.

    Returns:
        The job's result ("done" or "failed" with the reason).
    """
    start = time.perf_counter()
    timings: dict[str, float] = {}
    warnings: list[str] = []
    try:
        result = _build(job, config, timings, warnings, progress)
    except Exception as error:  # noqa: BLE001 - one object's failure must not stop the build
        reason = f"{type(error).__name__}: {error}"
        if not isinstance(error, (ValueError, FileNotFoundError, OSError)):
            reason += " | " + traceback.format_exc(limit=3).replace("\n", " ")
        result = ObjectResult(job.name, "failed", reason=reason)
    result.seconds = time.perf_counter() - start
    result.timings = timings
    result.warnings = warnings
    return result


def _tick(timings: dict[str, float], stage: str, since: float) -> float:
    now = time.perf_counter()
    timings[stage] = timings.get(stage, 0.0) + now - since
    return now


def _build(
    job: ObjectJob,
    config: BuildConfig,
    timings: dict[str, float],
    warnings: list[str],
    progress: Callable[[int], None] | None,
) -> ObjectResult:
    t = time.perf_counter()
    seed_sequence = np.random.SeedSequence(job.derived_seed(config.seed))
    seeds = [int(s.generate_state(1)[0] % (2**31)) for s in seed_sequence.spawn(4)]
    obj = load_object(job.source, seed=job.object_seed, **job.overrides())
    grippers = tuple(load_gripper(name) for name in config.grippers)
    scene = GraspScene(obj, grippers, config=config.scene)
    physics = resolve_physics(obj, config.labels.preset, grippers=grippers)
    warning = mass_warning(job.name, physics)
    if warning is not None:
        LOGGER.warning(warning)
        warnings.append(warning)
    t = _tick(timings, "load", t)
    same_set = grippers[0].name == grippers[1].name
    left = sample_single_grasps(scene, arm=0, config=config.sampling, seed=seeds[0])
    right = (
        left
        if same_set
        else sample_single_grasps(scene, arm=1, config=config.sampling, seed=seeds[1])
    )
    t = _tick(timings, "sampling", t)
    for arm, singles in enumerate((left, right)):
        if len(singles) == 0:
            raise ValueError(
                f"no collision-free antipodal grasp of {grippers[arm].name!r} on "
                f"{job.source!r}: {singles.num_candidates} candidates narrower than the "
                f"{grippers[arm].max_width} m opening, {singles.num_queries} checked exactly "
                "after the prefilter; the object is too wide for this gripper or its narrow "
                "parts cannot be reached without collision"
            )
    pairs = candidate_pairs(
        left.X_WG, right.X_WG, grippers, same_set=same_set, config=config.pairing
    )
    t = _tick(timings, "pairing", t)
    tilt = singles_tilt(scene, left, right) if physics.object_tilt else None
    t = _tick(timings, "patches", t)
    labelled = label_pairs(
        left,
        right,
        pairs.index,
        obj,
        grippers,
        config=config.labels,
        physics=physics,
        seed=seeds[2],
        progress=progress,
        timings=timings,
        tilt=tilt,
    )
    t = time.perf_counter()
    point_cloud, _ = trimesh.sample.sample_surface(
        obj.mesh, config.point_cloud_points, seed=np.random.default_rng(seeds[3])
    )
    singles_X = left.X_WG if same_set else np.concatenate([left.X_WG, right.X_WG])
    singles_p = left.p_WC if same_set else np.concatenate([left.p_WC, right.p_WC])
    singles_n = left.n_WC if same_set else np.concatenate([left.n_WC, right.n_WC])
    singles_arm = (
        np.zeros(len(left), np.int8)
        if same_set
        else np.concatenate([np.zeros(len(left), np.int8), np.ones(len(right), np.int8)])
    )
    record = ObjectRecord(
        object_file=str(job.source),
        scale=float(obj.scale),
        mass=float(obj.mass),
        com=np.asarray(obj.com, float),
        friction=float(obj.friction),
        category=str(obj.category),
        gripper_names=(grippers[0].name, grippers[1].name),
        max_width=np.array([g.max_width for g in grippers]),
        grip_force=np.array([g.grip_force for g in grippers]),
        grasps=labelled.X_WG,
        contact_points=labelled.p_WC,
        contact_normals=labelled.n_WC,
        contact_forces=labelled.forces,
        loss_values=labelled.residual,
        stable=labelled.stable,
        qualities=labelled.qualities,
        singles_transforms=singles_X,
        singles_contact_points=singles_p,
        singles_contact_normals=singles_n,
        singles_arm=singles_arm,
        point_cloud=np.asarray(point_cloud),
        # The resolved numbers, so that a reader can recompute the labels without the preset
        # registry of this version.
        config={**file_config(job, config), "physics": physics.to_dict()},
        counts={
            "pairs_labelled": int(labelled.num_labelled),
            "pairs_passing": int(labelled.num_passing),
            "solver_paths": labelled.method_counts,
        },
    )
    write_object_file(job.out_path, record)
    _tick(timings, "writing", t)
    return ObjectResult(
        job.name,
        "done",
        num_singles=(len(left), len(right)),
        num_pairs=labelled.num_labelled,
        num_passing=labelled.num_passing,
        num_saved=len(labelled.stable),
        method_counts=labelled.method_counts,
    )


def file_config(job: ObjectJob, config: BuildConfig) -> dict:
    """The ``meta/config`` of a job's file: build configuration, object, seeds, versions."""
    return {
        "build": config.to_dict(),
        "object": {
            "source": str(job.source),
            "object_seed": job.object_seed,
            "name": job.name,
            **job.overrides(),
        },
        "object_derived_seed": job.derived_seed(config.seed),
        "versions": package_versions(),
    }
