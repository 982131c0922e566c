"""``ReportConfig``: what ``drake-grasp report`` measures per object and what it draws.

Configuration as data, like ``LiftConfig``: a dataclass with its defaults here, loadable from YAML
with Drake's ``yaml_load_typed`` (``ReportConfig.from_yaml``; its ``lift:`` entry is a
``LiftConfig``). The measurement fields take their defaults from
``drake_grasp.evaluation.MeasurementConfig``, which measures.
"""

# No "from __future__ import annotations": Drake's yaml_load_typed reads the field types.

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_grasp.evaluation.measurements import LiftConfig, MeasurementConfig

_MEASURED = MeasurementConfig()


@dataclass
class ReportConfig:
    """How much the report measures per object, and what it draws.

    Attributes:
        sim_pairs, table_pairs, table_sim_pairs, seed, workers, lift: the measurements (see
            ``drake_grasp.evaluation.MeasurementConfig``, whose defaults these are). A
            generated-grasps file's pairs are scored for FCE and GCR on up to ``table_pairs``
            and lifted on up to ``sim_pairs`` (``drake_grasp.reporting.generated_files``).
        picture_pairs: pairs of each label (stable, unstable) drawn in an object's picture.
        html_pairs: lifted pairs recorded as Meshcat HTML for the whole report.
        gallery_objects: most objects in the gallery picture.
    """

    sim_pairs: int = _MEASURED.sim_pairs
    table_pairs: int = _MEASURED.table_pairs
    table_sim_pairs: int = _MEASURED.table_sim_pairs
    picture_pairs: int = 2
    html_pairs: int = 2
    gallery_objects: int = 12
    seed: int = _MEASURED.seed
    workers: int | None = _MEASURED.workers
    lift: LiftConfig = field(default_factory=LiftConfig)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raises ValueError naming a count that is not a non-negative integer."""
        for name in ("picture_pairs", "html_pairs", "gallery_objects"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
                raise ValueError(f"ReportConfig.{name} must be a non-negative integer: {value!r}")
        try:
            self.measurement()
        except ValueError as error:
            raise ValueError(f"ReportConfig.{error}") from None

    def measurement(self) -> MeasurementConfig:
        """The measurement settings."""
        return MeasurementConfig(
            sim_pairs=self.sim_pairs,
            table_pairs=self.table_pairs,
            table_sim_pairs=self.table_sim_pairs,
            seed=self.seed,
            workers=self.workers,
            lift=self.lift,
        )

    def measurement_key(self) -> dict:
        """The settings an object's measurements depend on (not workers, pictures or HTML)."""
        return self.measurement().key()

    @staticmethod
    def from_yaml(path: str | Path) -> "ReportConfig":
        """Loads a config from a YAML file; fields not given keep their defaults.

        Raises:
            ValueError: a field of the file is not a valid value (naming it).
        """
        from pydrake.common.yaml import yaml_load_typed

        config = yaml_load_typed(schema=ReportConfig, filename=str(path), defaults=ReportConfig())
        config.validate()
        return config
