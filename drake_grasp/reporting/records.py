"""The values the report's plots and tables are made from: labelled pairs pooled over objects.

A ``PairRecords`` holds one row per analysed pair of a data set (ours): its force-closure label
and residual, its quality metrics and, where the pair was lifted in simulation, the outcome.
``CategoryCounts`` holds how many candidate pairs of each category were labelled and passed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# Quality metrics a data set file stores (grasps/qualities/...), higher is better for each.
QUALITY_NAMES = ("q_volume", "min_singular", "ferrari_canny", "robust_margin")


@dataclass
class PairRecords:
    """Labelled dual-arm pairs pooled over the objects of a data set, one row per pair.

    Attributes:
        object_name: (N,) object name of each pair (e.g. "bucket_s0").
        category: (N,) the object's library category (or "mesh").
        fc_stable: (N,) bool: the stored force-closure label (passes the SOCP test).
        residual: (N,) SOCP residual: norm of the unbalanced wrench (N and N·m rows together; the
            data set's ``loss_values``).
        qualities: name -> (N,) metric (QUALITY_NAMES; units as in ``drake_grasp.stability``:
            q_volume and min_singular of the grasp matrix G, ferrari_canny epsilon, robust
            margin in N).
        sim_success: (N,) float: 1.0 held in the lift simulation, 0.0 failed, NaN not simulated.
        threshold: the force-closure residual threshold the labels used.
        preset: the force-closure preset of the labels ("physical" or "dg16m").
    """

    object_name: np.ndarray
    category: np.ndarray
    fc_stable: np.ndarray
    residual: np.ndarray
    qualities: dict[str, np.ndarray] = field(default_factory=dict)
    sim_success: np.ndarray | None = None
    threshold: float = 1e-5
    preset: str = "physical"

    def __post_init__(self) -> None:
        n = len(self.fc_stable)
        if self.sim_success is None:
            self.sim_success = np.full(n, np.nan)
        columns = {
            "object_name": self.object_name,
            "category": self.category,
            "residual": self.residual,
            "sim_success": self.sim_success,
            **{f"qualities[{k!r}]": v for k, v in self.qualities.items()},
        }
        for name, column in columns.items():
            if len(column) != n:
                raise ValueError(f"PairRecords.{name} has {len(column)} rows, fc_stable has {n}")

    def __len__(self) -> int:
        return len(self.fc_stable)

    @property
    def simulated(self) -> np.ndarray:
        """(N,) bool: the pair was lifted in simulation."""
        return np.isfinite(self.sim_success)

    def subset(self, mask: np.ndarray) -> PairRecords:
        """The rows selected by a boolean mask or an index array."""
        return PairRecords(
            object_name=self.object_name[mask],
            category=self.category[mask],
            fc_stable=self.fc_stable[mask],
            residual=self.residual[mask],
            qualities={k: v[mask] for k, v in self.qualities.items()},
            sim_success=self.sim_success[mask],
            threshold=self.threshold,
            preset=self.preset,
        )

    @staticmethod
    def from_dataset(
        data, *, object_name: str, sim_success: np.ndarray | None = None
    ) -> PairRecords:
        """The kept pairs of one of our data set files (a ``GraspDataset``).

        Args:
            data: the file's contents (``drake_grasp.dataset.read_grasp_file``).
            object_name: the rows' object name.
            sim_success: (N,) lift outcomes (1.0, 0.0, NaN not simulated); by default the
                file's ``grasps/qualities/sim_success`` where it has one, else all NaN.

        Raises:
            ValueError: the file is not one of ours (no labels' preset, residuals or qualities).
        """
        from drake_grasp.stability.presets import get_preset

        if data.format != "drake_grasp" or data.loss_values is None:
            raise ValueError(f"'{data.path}' is a {data.format} file, not a drake-grasp data set")
        preset = data.config.get("build", {}).get("labels", {}).get("preset", "physical")
        n = len(data)
        if sim_success is None and "sim_success" in data.qualities:
            sim_success = data.qualities["sim_success"]
        return PairRecords(
            object_name=np.full(n, object_name, dtype=object).astype(str),
            category=np.full(n, data.category or "mesh", dtype=object).astype(str),
            fc_stable=np.asarray(data.labels, bool),
            residual=np.asarray(data.loss_values, float),
            qualities={
                q: np.asarray(v, float) for q, v in data.qualities.items() if q in QUALITY_NAMES
            },
            sim_success=None if sim_success is None else np.asarray(sim_success, float),
            threshold=get_preset(preset).threshold,
            preset=preset,
        )

    @staticmethod
    def concatenate(parts: list[PairRecords]) -> PairRecords:
        """The rows of several records (same preset and threshold) one after the other."""
        if not parts:
            raise ValueError("PairRecords.concatenate needs at least one part")
        names = set.intersection(*(set(p.qualities) for p in parts))
        return PairRecords(
            object_name=np.concatenate([p.object_name for p in parts]),
            category=np.concatenate([p.category for p in parts]),
            fc_stable=np.concatenate([p.fc_stable for p in parts]),
            residual=np.concatenate([p.residual for p in parts]),
            qualities={k: np.concatenate([p.qualities[k] for p in parts]) for k in sorted(names)},
            sim_success=np.concatenate([p.sim_success for p in parts]),
            threshold=parts[0].threshold,
            preset=parts[0].preset,
        )


@dataclass(frozen=True)
class CategoryCounts:
    """How many candidate pairs of one object category were labelled and how many passed.

    Attributes:
        category: library category.
        objects: objects of the category in the data set.
        labelled: candidate pairs labelled by the force-closure test (all of them, not only the
            ones a file keeps).
        passing: pairs among them that passed.
    """

    category: str
    objects: int
    labelled: int
    passing: int

    @property
    def fraction(self) -> float:
        """passing / labelled; NaN when nothing was labelled."""
        return self.passing / self.labelled if self.labelled else float("nan")
