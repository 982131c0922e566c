"""The evaluation metrics of grasp pairs: FCE, GCR, GSR and TG (thesis 3.5.3, 4.5, 5.4).

Every metric is recomputed from the poses alone, with the Drake scene, so that any method's
grasps (a data set, a learner's samples) are scored by the same rules:

* FCE (force-closure evaluation): the pair's four contacts are found by closing each gripper's
  fingers on the object (``GraspScene.contacts``); a pair passes when both grippers close on the
  object, neither gripper intersects the object, the grippers do not intersect each other, and
  the contacts are in force closure (``force_closure``, the given preset; under `physical` with
  the object's tilt on the pads, ``GraspScene.object_tilt``, as the build labels). Over all pairs.
* GCR (grasp collision rate, lower is better): a gripper intersects the object, or the two
  grippers intersect each other, at the grasp poses (fingers open).
* GSR (grasp success rate): ``simulate_lift`` holds the object (default ``LiftConfig``). Pairs
  that start in collision or close on nothing fail with the simulator's reason.
* TG (target grasp rate, thesis 3.5.3): a gripper's grasp centre is its fingertip centre
  ``p_WT = p_WG + tcp_offset * z_WG``; it is on target when its distance to the nearest point of
  its target region is at most ``tg_threshold`` (6 cm). A pair passes when both grippers are on
  target: with one region, both centres must be within it; with two regions (the thesis'
  ``P_target^1, P_target^2``, one per arm), the centres must match them in either order (which
  arm is "left" is arbitrary in generated pairs).

A failing pair never stops the evaluation: it fails its metric with a reason (see ``REASONS``).
A pose that is not a finite rigid transform (``rigid_pose_mask``: NaN, a bad bottom row, an
improper rotation) is never scored: it fails every computed metric with the one reason
``INVALID_POSE`` ("invalid_pose"), and for GCR it counts as not collision-free (in ``count``).
Every rate carries its 95 % Wilson interval (``Rate.interval``).
Single-arm files (ACRONYM) have GCR and TG only: FCE and GSR are dual-arm metrics (two
contacts of one parallel-jaw gripper cannot resist a torque about the line through them, and
the lift test is dual-arm), so they are reported as not applicable.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from drake_grasp.evaluation.statistics import wilson_interval
from drake_grasp.poses import ROTATION_TOLERANCE, grasp_centers
from drake_grasp.scene import GraspScene
from drake_grasp.stability import force_closure, resolve_physics

METRICS = ("fce", "gcr", "gsr", "tg")
TG_THRESHOLD_M = 0.06  # thesis 3.5.3: "6 cm in our setup"
# FCE failure reasons, in the order they are checked (the first that applies is reported); the
# force-closure solver's own statuses ("unstable", "rank_deficient", "solver_failed") follow.
REASONS = ("object_collision", "gripper_collision", "empty_grasp")
# The reason of every metric of a pair whose pose is not a finite rigid transform, in every
# command (evaluate, report, simulate): such a pair is never handed to the scene or the solver.
INVALID_POSE = "invalid_pose"


@dataclass
class Rate:
    """A pass rate: ``count`` of ``total`` pairs passed; ``value`` is None when not computed.

    Attributes:
        count: pairs that passed (GCR: pairs not collision-free).
        total: pairs evaluated for this metric.
        note: why the metric is missing or how it was computed, or "".
        computed: False when the metric was not computed (``value`` and ``interval`` None).
    """

    count: int = 0
    total: int = 0
    note: str = ""
    computed: bool = True

    @property
    def value(self) -> float | None:
        """count / total; None when not computed or nothing was evaluated."""
        return self.count / self.total if self.computed and self.total else None

    @property
    def interval(self) -> tuple[float, float] | None:
        """The 95 % Wilson score interval of ``value``; None when ``value`` is None."""
        return wilson_interval(self.count, self.total) if self.value is not None else None

    def to_dict(self) -> dict:
        """{"value", "count", "total", "interval": [low, high] or null, maybe "note"}."""
        interval = self.interval
        out = {"value": self.value, "count": self.count, "total": self.total}
        out["interval"] = None if interval is None else [interval[0], interval[1]]
        if self.note:
            out["note"] = self.note
        return out

    @staticmethod
    def missing(note: str) -> Rate:
        return Rate(0, 0, note, computed=False)

    @staticmethod
    def pooled(rates: list[Rate]) -> Rate:
        """The rate over all pairs of ``rates`` (the computed ones); missing when none is."""
        done = [r for r in rates if r.computed]
        if not done:
            return Rate.missing(rates[0].note if rates else "no file evaluated")
        return Rate(sum(r.count for r in done), sum(r.total for r in done))


@dataclass
class PairOutcomes:
    """Per-pair results of one file (arrays of the evaluated pairs, in order).

    Attributes:
        index: (N,) indices of the evaluated pairs in the file.
        valid: (N,) bool the pose is a finite rigid transform (the others: ``INVALID_POSE``).
        fce: (N,) bool passes FCE, or None when not computed.
        fce_reason: (N,) str "pass" or the failure reason (``REASONS`` or a solver status).
        residual: (N,) SOCP residual (N, N*m): the optimum of a stable pair, a certified upper
            bound above the threshold for an unstable one (FCE needs the label only, so the
            evaluator solves labels-only); NaN where the solver did not run.
        collision: (N,) bool not collision-free (GCR): in collision, or an invalid pose; or None.
        object_collision: (N, 2) bool per gripper; gripper_collision: (N,) bool.
        gsr: (N,) bool held in the lift simulation, or None; gsr_reason: (N,) str.
        tg: (N,) bool on target, or None; tg_distance: (N, 2) m from each grasp centre to
            its (matched) region.
        p_WT: (N, 2, 3) grasp centres of the left and right grippers in W, m.
    """

    index: np.ndarray
    valid: np.ndarray | None = None
    fce: np.ndarray | None = None
    fce_reason: np.ndarray | None = None
    residual: np.ndarray | None = None
    collision: np.ndarray | None = None
    object_collision: np.ndarray | None = None
    gripper_collision: np.ndarray | None = None
    gsr: np.ndarray | None = None
    gsr_reason: np.ndarray | None = None
    tg: np.ndarray | None = None
    tg_distance: np.ndarray | None = None
    p_WT: np.ndarray | None = None


@dataclass
class FileEvaluation:
    """The metrics of one file.

    Attributes:
        name: row name (the object). file: the grasp file. format: its layout.
        grippers: (left, right) gripper models. preset: force-closure preset.
        pairs_in_file: pairs (or single grasps) stored; outcomes: the evaluated ones.
        rates: metric name (``METRICS``) -> Rate.
        failures: metric name -> {reason: count} of the failing pairs.
        notes: remarks (single-arm file, subset).
    """

    name: str
    file: str
    format: str
    grippers: tuple[str, str]
    preset: str
    pairs_in_file: int
    outcomes: PairOutcomes
    rates: dict[str, Rate]
    failures: dict[str, dict[str, int]] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def target_distances(p_WT: np.ndarray, regions: list[np.ndarray]) -> np.ndarray:
    """(N, 2) distance (m) from each grasp centre to its region, regions matched per pair.

    Args:
        p_WT: (N, 2, 3) grasp centres in W.
        regions: one or two (K, 3) point sets in W (one region: both grippers use it; two:
            the order, left-right or right-left, that gives the smaller largest distance).
    """

    def nearest(points: np.ndarray, region: np.ndarray) -> np.ndarray:
        return np.min(np.linalg.norm(points[:, None, :] - region[None], axis=-1), axis=1)

    if len(regions) == 1:
        return np.stack([nearest(p_WT[:, arm], regions[0]) for arm in (0, 1)], axis=1)
    straight = np.stack([nearest(p_WT[:, 0], regions[0]), nearest(p_WT[:, 1], regions[1])], 1)
    swapped = np.stack([nearest(p_WT[:, 0], regions[1]), nearest(p_WT[:, 1], regions[0])], 1)
    use_swap = swapped.max(axis=1) < straight.max(axis=1)
    return np.where(use_swap[:, None], swapped, straight)


def evaluate_pairs(
    scene: GraspScene,
    X_WG: np.ndarray,
    *,
    metrics: tuple[str, ...] = METRICS,
    preset: str = "physical",
    target_regions: list[np.ndarray] | None = None,
    tg_threshold: float = TG_THRESHOLD_M,
    lift_config=None,
    workers: int | None = None,
    seed: int = 0,
    executor=None,
) -> tuple[PairOutcomes, dict[str, Rate]]:
    """Scores dual-arm pairs X_WG (N, 2, 4, 4) on the scene's object.

    Args:
        scene: the object and the (left, right) grippers (no approach sweep: collisions are
            judged at the grasp poses).
        X_WG: (N, 2, 4, 4) poses of the left and right gripper frames G in W.
        metrics: which of ``METRICS`` to compute.
        preset: force-closure preset ("physical" or "dg16m").
        target_regions: one or two (K, 3) point sets in W, m (needed for "tg").
        tg_threshold: m, largest distance of an on-target grasp centre to its region.
        lift_config: ``LiftConfig`` of the GSR simulation (default protocol when None).
        workers: simulation processes (None: one per core).
        seed: seed of the simulation's per-episode randomness.
        executor: an executor with ``map`` for the simulation (see ``simulate_lift``); one kept
            open across calls saves the workers' start-up.

    Returns:
        The per-pair outcomes and metric name -> Rate. A pose that is not a finite rigid
        transform fails every computed metric with the reason ``INVALID_POSE``.
    """
    valid = rigid_pose_mask(X_WG)
    out, rates = _score_pairs(
        scene,
        X_WG[valid],
        metrics=metrics,
        preset=preset,
        target_regions=target_regions,
        tg_threshold=tg_threshold,
        lift_config=lift_config,
        workers=workers,
        seed=seed,
        executor=executor,
    )
    if not valid.all():
        out, rates = _with_invalid_poses(out, rates, valid)
    out.valid = valid
    return out, rates


def _score_pairs(
    scene: GraspScene,
    X_WG: np.ndarray,
    *,
    metrics: tuple[str, ...],
    preset: str,
    target_regions: list[np.ndarray] | None,
    tg_threshold: float,
    lift_config,
    workers: int | None,
    seed: int,
    executor,
) -> tuple[PairOutcomes, dict[str, Rate]]:
    """``evaluate_pairs`` on valid poses only."""
    n = len(X_WG)
    out = PairOutcomes(index=np.arange(n))
    rates: dict[str, Rate] = {m: Rate.missing("not requested") for m in METRICS}
    if n == 0:
        return _no_pairs(out, rates, metrics, target_regions, dual_arm=True)
    if {"fce", "gcr"} & set(metrics):
        contacts = scene.contacts(X_WG)
        out.object_collision = contacts.object_collision
        out.gripper_collision = contacts.gripper_collision
        out.collision = contacts.object_collision.any(axis=1) | contacts.gripper_collision
        if "gcr" in metrics:
            rates["gcr"] = Rate(int(out.collision.sum()), n)
        if "fce" in metrics:
            _force_closure_evaluation(out, contacts, scene, preset, X_WG)
            rates["fce"] = Rate(int(out.fce.sum()), n)
    if "gsr" in metrics:
        _grasp_success(out, scene, X_WG, lift_config, workers, seed, executor)
        rates["gsr"] = Rate(int(out.gsr.sum()), n)
    out.p_WT = grasp_centers(X_WG, [g.tcp_offset for g in scene.grippers])
    if "tg" in metrics:
        if not target_regions:
            rates["tg"] = Rate.missing("no target region given (--target-region)")
        else:
            out.tg_distance = target_distances(out.p_WT, target_regions)
            out.tg = np.all(out.tg_distance <= tg_threshold, axis=1)
            rates["tg"] = Rate(int(out.tg.sum()), n)
    return out, rates


def _force_closure_evaluation(
    out: PairOutcomes, contacts, scene: GraspScene, preset: str, X_WG: np.ndarray
) -> None:
    n = len(out.index)
    reason = np.full(n, "pass", dtype=object)
    empty = ~contacts.found.all(axis=1)
    reason[empty] = "empty_grasp"
    reason[contacts.gripper_collision] = "gripper_collision"
    reason[contacts.object_collision.any(axis=1)] = "object_collision"
    out.fce = np.zeros(n, bool)
    out.residual = np.full(n, np.nan)
    candidates = np.flatnonzero(reason == "pass")
    if len(candidates):
        physics = resolve_physics(scene.obj, preset, grippers=scene.grippers)
        fc = force_closure(
            contacts.points[candidates],
            contacts.normals[candidates],
            scene.obj,
            physics=physics,
            exact_residuals=False,
            # The label of the build: the object's tilt on the pads where the preset has it.
            tilt=scene.object_tilt(X_WG[candidates]) if physics.object_tilt else None,
        )
        out.fce[candidates] = fc.stable
        out.residual[candidates] = fc.residual
        reason[candidates] = np.where(fc.stable, "pass", fc.status.astype(object))
    out.fce_reason = reason.astype(str)


def _grasp_success(
    out: PairOutcomes, scene: GraspScene, X_WG: np.ndarray, lift_config, workers, seed, executor
) -> None:
    from drake_grasp.simulation import simulate_lift

    n = len(X_WG)
    try:
        kwargs = {} if lift_config is None else {"config": lift_config}
        result = simulate_lift(scene, X_WG, workers=workers, seed=seed, executor=executor, **kwargs)
        out.gsr = np.asarray(result.success, bool)
        out.gsr_reason = np.where(out.gsr, "pass", np.asarray(result.reason, str)).astype(str)
    except Exception as error:  # noqa: BLE001 - a simulation failure fails the pairs, not the run
        out.gsr = np.zeros(n, bool)
        out.gsr_reason = np.full(n, f"simulation_error: {type(error).__name__}: {error}")


def evaluate_single_arm(
    scene: GraspScene,
    X_WG: np.ndarray,
    *,
    metrics: tuple[str, ...] = METRICS,
    target_regions: list[np.ndarray] | None = None,
    tg_threshold: float = TG_THRESHOLD_M,
) -> tuple[PairOutcomes, dict[str, Rate]]:
    """Scores single-arm grasps X_WG (N, 4, 4) of the scene's left gripper: GCR and TG only.

    GCR counts a grasp whose open gripper intersects the object; TG a grasp whose centre is
    within ``tg_threshold`` of the (first) target region. FCE and GSR are not applicable. A
    pose that is not a finite rigid transform fails GCR and TG with ``INVALID_POSE``.
    """
    valid = rigid_pose_mask(X_WG)
    out, rates = _score_single_arm(scene, X_WG[valid], metrics, target_regions, tg_threshold)
    if not valid.all():
        out, rates = _with_invalid_poses(out, rates, valid)
    out.valid = valid
    return out, rates


def _score_single_arm(scene, X_WG, metrics, target_regions, tg_threshold):
    n = len(X_WG)
    out = PairOutcomes(index=np.arange(n))
    note = (
        "single-arm grasps: FCE and GSR are dual-arm metrics (two contacts cannot be in force "
        "closure; the lift test is dual-arm)"
    )
    rates: dict[str, Rate] = {m: Rate.missing("not requested") for m in METRICS}
    for m in ("fce", "gsr"):
        if m in metrics:
            rates[m] = Rate.missing(note)
    if n == 0:
        return _no_pairs(out, rates, metrics, target_regions, dual_arm=False)
    if "gcr" in metrics:
        contacts = scene.single_contacts(X_WG, arm=0)
        out.object_collision = contacts.object_collision
        out.gripper_collision = np.zeros(n, bool)
        out.collision = contacts.object_collision[:, 0]
        rates["gcr"] = Rate(int(out.collision.sum()), n)
    pairs = np.stack([X_WG, X_WG], axis=1)
    out.p_WT = grasp_centers(pairs, [g.tcp_offset for g in scene.grippers])
    if "tg" in metrics:
        if not target_regions:
            rates["tg"] = Rate.missing("no target region given (--target-region)")
        else:
            out.tg_distance = target_distances(out.p_WT, target_regions[:1])[:, :1]
            out.tg = out.tg_distance[:, 0] <= tg_threshold
            rates["tg"] = Rate(int(out.tg.sum()), n)
    return out, rates


def _no_pairs(out: PairOutcomes, rates: dict[str, Rate], metrics, target_regions, *, dual_arm):
    """Empty outcomes (every pose was invalid, or none given) without querying the scene."""
    empty_bool, empty_text = np.zeros(0, bool), np.zeros(0, str)
    out.p_WT = np.zeros((0, 2, 3))
    if "gcr" in metrics or (dual_arm and "fce" in metrics):
        out.collision, out.gripper_collision = empty_bool, empty_bool
        out.object_collision = np.zeros((0, 2), bool)
        if "gcr" in metrics:
            rates["gcr"] = Rate(0, 0)
    if dual_arm and "fce" in metrics:
        out.fce, out.fce_reason, out.residual = empty_bool, empty_text, np.zeros(0)
        rates["fce"] = Rate(0, 0)
    if dual_arm and "gsr" in metrics:
        out.gsr, out.gsr_reason = empty_bool, empty_text
        rates["gsr"] = Rate(0, 0)
    if "tg" in metrics and target_regions:
        out.tg, out.tg_distance = empty_bool, np.zeros((0, 2 if dual_arm else 1))
        rates["tg"] = Rate(0, 0)
    elif "tg" in metrics:
        rates["tg"] = Rate.missing("no target region given (--target-region)")
    return out, rates


def failure_counts(out: PairOutcomes) -> dict[str, dict[str, int]]:
    """metric -> {reason: count} over the failing pairs (GCR: object or gripper collision)."""
    failures: dict[str, dict[str, int]] = {}
    for metric, reasons in (("fce", out.fce_reason), ("gsr", out.gsr_reason)):
        if reasons is not None:
            names, counts = np.unique(reasons[reasons != "pass"], return_counts=True)
            failures[metric] = {str(k): int(v) for k, v in zip(names, counts, strict=True)}
    invalid = 0 if out.valid is None else int((~out.valid).sum())
    if out.collision is not None:
        failures["gcr"] = {
            "object_collision": int(out.object_collision.any(axis=1).sum()),
            "gripper_collision": int(out.gripper_collision.sum()),
        }
        if invalid:
            failures["gcr"][INVALID_POSE] = invalid
    if out.tg is not None:
        failures["tg"] = {"off_target": int((~out.tg).sum()) - invalid}
        if invalid:
            failures["tg"][INVALID_POSE] = invalid
    return failures


def rigid_pose_mask(X: np.ndarray) -> np.ndarray:
    """(N,) whether each item of X (N, ..., 4, 4) holds only finite rigid transforms.

    The one test of a valid pose for every command: a pose that fails it is reported as
    ``INVALID_POSE`` (never simulated, never handed to the contact query).
    """
    X = np.asarray(X, float)
    if len(X) == 0:
        return np.zeros(0, bool)
    flat = X.reshape(len(X), -1, 4, 4)
    with np.errstate(invalid="ignore"):
        finite = np.isfinite(flat).all(axis=(1, 2, 3))
        safe = np.where(np.isfinite(flat), flat, 0.0)
        bottom = np.abs(safe[:, :, 3] - [0.0, 0.0, 0.0, 1.0]).max(axis=(1, 2)) <= ROTATION_TOLERANCE
        R = safe[:, :, :3, :3]
        orthonormality = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(1, 2, 3))
        determinant = np.abs(np.linalg.det(R) - 1.0).max(axis=1)
    return (
        finite
        & bottom
        & (orthonormality <= ROTATION_TOLERANCE)
        & (determinant <= ROTATION_TOLERANCE)
    )


def _with_invalid_poses(
    outcomes: PairOutcomes, rates: dict[str, Rate], valid: np.ndarray
) -> tuple[PairOutcomes, dict[str, Rate]]:
    """Outcomes over all pairs: the invalid ones fail every computed metric (``INVALID_POSE``).

    A failing GCR pair is one that is not collision-free, so an invalid pair's ``collision``
    is True and it is counted in GCR's count; its other booleans are False, numbers NaN.
    """
    n = len(valid)
    invalid = int((~valid).sum())
    for name, value in vars(outcomes).items():
        if value is None or name in ("index", "valid"):
            continue
        value = np.asarray(value)
        if value.dtype.kind in "USO":
            full = np.full((n, *value.shape[1:]), INVALID_POSE, dtype=object)
        elif value.dtype == bool:
            full = np.full((n, *value.shape[1:]), name == "collision", bool)
        else:
            full = np.full((n, *value.shape[1:]), np.nan)
        full[valid] = value
        setattr(outcomes, name, full.astype(str) if value.dtype.kind in "USO" else full)
    outcomes.index = np.arange(n)
    out = {}
    for m, r in rates.items():
        if not r.computed:
            out[m] = r
        else:
            out[m] = Rate(r.count + (invalid if m == "gcr" else 0), n, r.note)
    return outcomes, out
