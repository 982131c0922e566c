"""Force-closure labels of candidate pairs, streamed in chunks, and the pairs a data set keeps.

Every candidate pair is labelled by :func:`drake_grasp.stability.force_closure` (the batched,
certified solver, with the MathematicalProgram reference for the pairs it cannot certify), one
chunk at a time so that memory stays bounded whatever the number of pairs. A data set keeps up
to ``max_passing`` passing pairs (DG16M: 2000) and failures for negatives (by default as many as
the passing pairs kept, at least ``min_failed``). Which ones: each pair gets a seeded random key
and the smallest keys of each class are kept, which is the same as a uniform random subset and
can be decided chunk by chunk (two bounded buffers). The quality metrics, which cost far more
than the label, are computed on the kept pairs only.

Why the candidates are labelled "labels only". Only the kept pairs (a few thousand of about
100,000 candidates) store their residual (``loss_values``) and optimal forces, and only they need
the exact optimum; a label needs only its certificate. So, with ``residuals="kept"`` (the
default), every candidate is labelled with ``exact_residuals=False`` (certified labels, the
residual of an unstable pair only an upper bound; see :mod:`drake_grasp.stability.force_closure`)
and the kept pairs are then solved again with exact residuals. Both solves certify every label
against the reference, so the labels, and hence the kept pairs, are the same as with
``residuals="all"`` (every candidate solved exactly), and so are the kept pairs' residuals and
forces, to floating-point rounding: the batched solver's last bits on a pair depend on which
pairs share its batch, so about one kept pair per object differs, by ~1e-15 N in its residual.
What else differs between the modes is which few pairs near the threshold each sends to the
reference path (``method_counts``).

The physics preset is resolved once per object (:func:`drake_grasp.stability.resolve_physics`)
and the resolved :class:`~drake_grasp.stability.ContactPhysics` is passed to every solve.
"""

# No `from __future__ import annotations`: Drake's yaml_load_typed reads LabelConfig's field
# types at run time (BuildConfig embeds it).
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from drake_grasp.poses import grasp_centers
from drake_grasp.protocols import PhysicalObject
from drake_grasp.stability import (
    ContactPhysics,
    da2_force_closure,
    ferrari_canny,
    force_closure,
    grasp_matrix,
    grasp_quality_volume,
    min_singular_value,
    resolve_physics,
    robust_margin,
)
from drake_grasp.stability.object_tilt import FingerTilt, ObjectTilt, tolerated_rotation

ALL_METRICS = ("q_volume", "min_singular", "ferrari_canny", "robust_margin")
# Computed only when listed in LabelConfig.metrics (`drake-grasp build --labels da2`): DA2's
# released force-closure label (drake_grasp.stability.da2), bool per kept pair.
OPTIONAL_METRICS = ("da2_force_closure",)
RESIDUAL_MODES = ("kept", "all")
LABEL_METHODS = ("batched", "mathematicalprogram")


@dataclass
class LabelConfig:
    """Parameters of labelling and of the selection of the pairs a data set keeps.

    Attributes:
        preset: physics preset of the force-closure test ("physical", "dg16m", ...; see
            :mod:`drake_grasp.stability.presets`).
        method: "batched" (certified, with the reference fallback) or "mathematicalprogram"
            (the reference for every pair).
        residuals: which pairs are solved for their exact optimal residual wrench norm (N,
            stored as ``loss_values``) and forces: "kept" (every candidate labelled labels-only,
            then the kept pairs solved exactly; about 4x faster labelling) or "all" (every
            candidate solved exactly). Same labels, same kept pairs, either way.
        max_passing: passing pairs kept at most (DG16M: 2000).
        failed_per_passing: failures kept per passing pair kept (-).
        min_failed: failures kept at least (when there are that many).
        chunk_size: pairs labelled per chunk (peak memory about 1 kB per pair).
        metrics: quality metrics computed on the kept pairs (subset of ALL_METRICS, plus
            OPTIONAL_METRICS, which the default leaves out).
        ferrari_canny_cone_edges: edges of the polyhedral friction cones of the Ferrari-Canny
            metric. 4 (a pyramid) by default: Qhull's cost grows steeply with the 6-D point
            count (6 and 8 edges cost 2.6x and 6.6x as much per pair, benchmarks/RESULTS.md).
            The pyramid's epsilon is a lower bound of the 8-edge one.
    """

    preset: str = "physical"
    method: str = "batched"
    residuals: str = "kept"
    max_passing: int = 2000
    failed_per_passing: float = 1.0
    min_failed: int = 200
    chunk_size: int = 16384
    metrics: list[str] = field(default_factory=lambda: list(ALL_METRICS))
    ferrari_canny_cone_edges: int = 4

    def __post_init__(self) -> None:
        self.metrics = [str(m) for m in self.metrics]
        self.check()

    def check(self) -> None:
        """Raises ValueError naming the field that is out of range (also after a YAML load).

        Raises:
            ValueError: a field is out of range or names an unknown choice.
        """
        if self.method not in LABEL_METHODS:
            raise ValueError(
                f"LabelConfig.method={self.method!r} is not known; choose one of {LABEL_METHODS}"
            )
        if self.residuals not in RESIDUAL_MODES:
            raise ValueError(
                f"LabelConfig.residuals={self.residuals!r} is not known; choose one of "
                f"{RESIDUAL_MODES}"
            )
        unknown = sorted(set(self.metrics) - set(ALL_METRICS) - set(OPTIONAL_METRICS))
        if unknown:
            raise ValueError(
                f"LabelConfig.metrics: unknown metrics {unknown}; choose from "
                f"{ALL_METRICS + OPTIONAL_METRICS}"
            )
        for name in ("max_passing", "min_failed", "chunk_size", "ferrari_canny_cone_edges"):
            if int(getattr(self, name)) < (0 if name == "min_failed" else 1):
                raise ValueError(f"LabelConfig.{name} must be positive, got {getattr(self, name)}")
        if not self.failed_per_passing >= 0.0:
            raise ValueError(
                f"LabelConfig.failed_per_passing must be >= 0, got {self.failed_per_passing}"
            )


@dataclass
class LabelledPairs:
    """The kept pairs of one object with their labels and qualities.

    Attributes:
        index: (S, 2) [left single, right single] of each kept pair, sorted.
        X_WG: (S, 2, 4, 4) poses of the left and right grippers in W.
        p_WC: (S, 4, 3) contact points in W, m, ordered [l f1, l f2, r f1, r f2].
        n_WC: (S, 4, 3) inward unit normals in W.
        forces: (S, 4, 3) optimal contact forces in W, N (NaN where no optimisation ran).
        residual: (S,) optimal residual wrench norm, N (NaN where none).
        stable: (S,) force-closure label.
        rank: (S,) grasp matrix rank.
        status: (S,) solver status strings.
        method: (S,) which solver path answered the kept pair's (exact) solve.
        qualities: metric name -> (S,) values.
        num_labelled: pairs labelled (all candidates).
        num_passing: passing pairs among them.
        method_counts: solver path -> pairs it labelled, over all labelled pairs.
    """

    index: np.ndarray
    X_WG: np.ndarray
    p_WC: np.ndarray
    n_WC: np.ndarray
    forces: np.ndarray
    residual: np.ndarray
    stable: np.ndarray
    rank: np.ndarray
    status: np.ndarray
    method: np.ndarray
    qualities: dict[str, np.ndarray] = field(default_factory=dict)
    num_labelled: int = 0
    num_passing: int = 0
    method_counts: dict[str, int] = field(default_factory=dict)

    @property
    def passing_indices(self) -> np.ndarray:
        """Indices of the kept passing pairs (DG16M's fc_passing_indices)."""
        return np.flatnonzero(self.stable)

    @property
    def failed_indices(self) -> np.ndarray:
        """Indices of the kept failed pairs (DG16M's fc_failed_indices)."""
        return np.flatnonzero(~self.stable)


_ROW_FIELDS = ("index", "p_WC", "n_WC", "forces", "residual", "stable", "rank", "status", "method")
_SOLVE_FIELDS = ("forces", "residual", "stable", "rank", "status", "method")


def pair_contacts(left, right, index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(K, 4, 3) contact points and normals of pairs ``index`` of two ``SingleGrasps`` sets."""
    p_WC = np.concatenate([left.p_WC[index[:, 0]], right.p_WC[index[:, 1]]], axis=1)
    n_WC = np.concatenate([left.n_WC[index[:, 0]], right.n_WC[index[:, 1]]], axis=1)
    return p_WC, n_WC


def grip_capacity(physics: ContactPhysics) -> float:
    """The largest weight (N) that friction can carry in a horizontal squeeze of both grippers.

    Each of the four contacts squeezes along a horizontal normal; friction then carries at most
    mu f_n <= mu F (``force_bound="normal"``) or, when the bound is on the whole force
    (``"norm"``), mu F / sqrt(1 + mu^2). An object heavier than the sum (4 mu F for two equal
    grippers) can only be held by pairs that also push it up from below.

    Args:
        physics: the resolved physics (mu, the (4,) per-contact bounds f_max in N).

    Returns:
        The capacity in N.
    """
    per_contact = physics.mu * np.asarray(physics.f_max, dtype=float)
    if physics.force_bound == "norm":
        per_contact = per_contact / np.sqrt(1.0 + physics.mu**2)
    return float(per_contact.sum())


def _keep_smallest(buffer: dict | None, rows: dict, keys: np.ndarray, limit: int) -> dict:
    """Merges ``rows`` into ``buffer`` and keeps the ``limit`` rows of smallest key."""
    rows = {**rows, "key": keys}
    if buffer is not None:
        rows = {k: np.concatenate([buffer[k], rows[k]]) for k in rows}
    order = np.argsort(rows["key"], kind="stable")[:limit]
    return {k: v[order] for k, v in rows.items()}


@dataclass(frozen=True)
class SinglesTilt:
    """The left and right singles' patches and grasp centres, for the pairs' object tilt.

    Attributes:
        fingers: (left, right) :class:`~drake_grasp.stability.object_tilt.FingerTilt` of the
            singles (``GraspScene.finger_tilt``).
        p_WT: (left, right) the singles' grasp centres in W, (M, 3) each, m.
    """

    fingers: tuple[FingerTilt, FingerTilt]
    p_WT: tuple[np.ndarray, np.ndarray]

    def of_pairs(self, index: np.ndarray, physics: ContactPhysics) -> ObjectTilt:
        """The object tilt of pairs [left single, right single] (K, 2)."""
        p_WT = np.stack([self.p_WT[0][index[:, 0]], self.p_WT[1][index[:, 1]]], axis=1)
        rotation = tolerated_rotation(p_WT, physics.p_WCm)
        return ObjectTilt.of_pairs(*self.fingers, index, rotation)


def singles_tilt(scene, left, right) -> SinglesTilt:
    """The :class:`SinglesTilt` of the left and right ``SingleGrasps`` in `scene`."""
    fingers = scene.finger_tilt(left.X_WG, arm=0)
    other = fingers if right is left else scene.finger_tilt(right.X_WG, arm=1)
    offsets = [g.tcp_offset for g in scene.grippers]
    p_WT = (grasp_centers(left.X_WG, offsets[0]), grasp_centers(right.X_WG, offsets[1]))
    return SinglesTilt((fingers, other), p_WT)


def _solve(
    p_WC: np.ndarray,
    n_WC: np.ndarray,
    obj: PhysicalObject,
    physics: ContactPhysics,
    config: LabelConfig,
    *,
    exact_residuals: bool,
    tilt: ObjectTilt | None = None,
) -> dict[str, np.ndarray]:
    """The force-closure fields of one chunk of pairs as row arrays."""
    fc = force_closure(
        p_WC,
        n_WC,
        obj,
        physics=physics,
        method=config.method,
        chunk_size=config.chunk_size,
        exact_residuals=exact_residuals,
        tilt=tilt,
    )
    return {
        "forces": fc.forces,
        "residual": fc.residual,
        "stable": fc.stable,
        "rank": fc.rank,
        "status": fc.status.astype("U14"),
        "method": fc.method.astype("U19"),
    }


def label_pairs(
    left,
    right,
    index: np.ndarray,
    obj: PhysicalObject,
    grippers,
    *,
    config: LabelConfig | None = None,
    physics: ContactPhysics | None = None,
    seed: int = 0,
    progress: Callable[[int], None] | None = None,
    timings: dict[str, float] | None = None,
    tilt: SinglesTilt | None = None,
) -> LabelledPairs:
    """Labels all candidate pairs and returns the ones a data set keeps, with their qualities.

    Args:
        left, right: the ``SingleGrasps`` of the left and right grippers.
        index: (K, 2) candidate pairs [left single, right single].
        obj: the object (com, mass, friction).
        grippers: the (left, right) ``GripperSpec``.
        config: labelling parameters.
        physics: the physics resolved for this object (``resolve_physics(obj, config.preset,
            grippers=grippers)``), passed to every solve; resolved here when None.
        seed: random seed of the kept subset.
        progress: optional callable(num_pairs_done) called after each chunk.
        timings: optional dict to which the seconds of the stages are added: "labelling" (all
            candidates), "exact" (the kept pairs' exact solve), "qualities".
        tilt: the singles' patches (:func:`singles_tilt`): under a preset with
            ``object_tilt`` (`physical`) the label adds the object's tilt on the pads; None
            labels point contacts.

    Returns:
        The kept pairs (sorted by pair index) and the counts over all labelled pairs.

    Raises:
        ValueError: ``physics`` comes from another preset than ``config.preset``.
        RuntimeError: the exact solve of a kept pair gave another label than its labels-only
            solve (both are certified: this would be a solver defect, never written to a file).
    """
    config = config or LabelConfig()
    timings = {} if timings is None else timings
    start = time.perf_counter()
    if physics is None:
        physics = resolve_physics(obj, config.preset, grippers=grippers)
    elif physics.preset != config.preset:
        raise ValueError(
            f"physics was resolved from preset {physics.preset!r} but the LabelConfig says "
            f"{config.preset!r}; resolve it with resolve_physics(obj, config.preset, ...)"
        )
    exact_all = config.residuals == "all"
    keys = np.random.default_rng(seed).random(len(index))
    max_failed = max(
        config.min_failed, int(np.ceil(config.failed_per_passing * config.max_passing))
    )
    buffers: dict[bool, dict | None] = {True: None, False: None}
    num_passing = 0
    methods: Counter = Counter()
    for s in range(0, len(index), config.chunk_size):
        chunk = index[s : s + config.chunk_size]
        p_WC, n_WC = pair_contacts(left, right, chunk)
        rows = {"index": chunk, "p_WC": p_WC, "n_WC": n_WC}
        chunk_tilt = None if tilt is None else tilt.of_pairs(chunk, physics)
        rows |= _solve(p_WC, n_WC, obj, physics, config, exact_residuals=exact_all, tilt=chunk_tilt)
        num_passing += int(rows["stable"].sum())
        methods.update(rows["method"].tolist())
        for label, limit in ((True, config.max_passing), (False, max_failed)):
            mask = rows["stable"] == label
            buffers[label] = _keep_smallest(
                buffers[label],
                {k: v[mask] for k, v in rows.items()},
                keys[s : s + config.chunk_size][mask],
                limit,
            )
        if progress is not None:
            progress(len(chunk))
    passing = _truncate(buffers[True], config.max_passing)
    num_failed_kept = max(
        config.min_failed, int(np.ceil(config.failed_per_passing * _len(passing)))
    )
    failed = _truncate(buffers[False], num_failed_kept)
    kept = _merge_sorted([passing, failed])
    start = _tick(timings, "labelling", start)
    if not exact_all and len(kept["index"]):
        kept_tilt = None if tilt is None else tilt.of_pairs(kept["index"], physics)
        exact = _solve(
            kept["p_WC"], kept["n_WC"], obj, physics, config, exact_residuals=True, tilt=kept_tilt
        )
        changed = np.flatnonzero(exact["stable"] != kept["stable"])
        if changed.size:
            pair = kept["index"][changed[0]].tolist()
            raise RuntimeError(
                f"{changed.size} kept pairs (first {pair}) got another label from the exact "
                "solve than from the labels-only one; both are certified, so this is a solver "
                "defect: rebuild with LabelConfig(residuals='all') and report it"
            )
        kept |= exact
        start = _tick(timings, "exact", start)
    X_WG = np.stack([left.X_WG[kept["index"][:, 0]], right.X_WG[kept["index"][:, 1]]], axis=1)
    result = LabelledPairs(
        X_WG=X_WG,
        num_labelled=len(index),
        num_passing=num_passing,
        method_counts=dict(sorted(methods.items())),
        **{k: kept[k] for k in _ROW_FIELDS},
    )
    result.qualities = compute_qualities(result, obj, grippers, config, physics=physics)
    _tick(timings, "qualities", start)
    return result


def compute_qualities(
    pairs: LabelledPairs,
    obj: PhysicalObject,
    grippers,
    config: LabelConfig,
    *,
    physics: ContactPhysics | None = None,
) -> dict[str, np.ndarray]:
    """The configured quality metrics of the kept pairs (see :mod:`drake_grasp.stability`).

    Args:
        pairs: the kept pairs.
        obj: the object.
        grippers: the (left, right) grippers.
        config: which metrics (``config.metrics``) and their parameters.
        physics: the physics resolved for this object; resolved from ``config.preset`` when
            None.

    Returns:
        Metric name -> (S,) values, with "rank" and "collision" (all False: the kept pairs
        passed the scene's collision checks).

    The robust margin is 0 by definition for a pair that fails the force-closure test, so it is
    solved for the passing pairs only.
    """
    if physics is None:
        physics = resolve_physics(obj, config.preset, grippers=grippers)
    n = len(pairs.stable)
    out: dict[str, np.ndarray] = {"rank": pairs.rank.astype(np.int64)}
    out["collision"] = np.zeros(n, dtype=bool)
    if n == 0:
        return out | {name: np.zeros(0) for name in config.metrics}
    G = grasp_matrix(pairs.p_WC, pairs.n_WC, physics.p_WCm)
    if "q_volume" in config.metrics:
        out["q_volume"] = grasp_quality_volume(G)
    if "min_singular" in config.metrics:
        out["min_singular"] = min_singular_value(G)
    if "ferrari_canny" in config.metrics:
        out["ferrari_canny"] = ferrari_canny(
            pairs.p_WC,
            pairs.n_WC,
            physics.p_WCm,
            mu=physics.mu,
            num_cone_edges=config.ferrari_canny_cone_edges,
        )
    if "robust_margin" in config.metrics:
        margin = np.zeros(n)
        ok = np.flatnonzero(pairs.stable)
        if ok.size:
            margin[ok] = robust_margin(pairs.p_WC[ok], pairs.n_WC[ok], obj, physics=physics)
        out["robust_margin"] = margin
    if "da2_force_closure" in config.metrics:
        # DA2 takes moments about the mesh's surface centroid (see stability/da2.py).
        out["da2_force_closure"] = da2_force_closure(
            pairs.p_WC, pairs.n_WC, obj.mesh.centroid
        ).stable
    return out


def _tick(timings: dict[str, float], stage: str, since: float) -> float:
    now = time.perf_counter()
    timings[stage] = timings.get(stage, 0.0) + now - since
    return now


def _len(rows: dict | None) -> int:
    return 0 if rows is None else len(rows["key"])


def _truncate(rows: dict | None, limit: int) -> dict | None:
    return None if rows is None else {k: v[:limit] for k, v in rows.items()}


def _merge_sorted(parts: list[dict | None]) -> dict:
    parts = [p for p in parts if p is not None]
    rows = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    order = np.lexsort((rows["index"][:, 1], rows["index"][:, 0]))
    return {k: v[order] for k, v in rows.items()}
